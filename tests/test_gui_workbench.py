"""The workbench in a real window under Xvfb (pytest-xvfb): landmarking, fit, aging, undo, save, reopen."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pytestqt")
pytestmark = pytest.mark.gui

from PySide6.QtCore import QPoint, Qt, QTimer  # noqa: E402


@pytest.fixture(autouse=True)
def _config_dir(tmp_path, monkeypatch):
    """Recent files and autosaves of the tests go to a temporary folder, not the user's."""
    monkeypatch.setenv("HEADSHOP_CONFIG_DIR", str(tmp_path / "config"))
    monkeypatch.setenv("HEADSHOP_NONINTERACTIVE", "1")   # no modal question may wait for a user


@pytest.fixture()
def window(qtbot):
    from workbench.gui.main_window import MainWindow

    w = MainWindow()
    qtbot.addWidget(w)
    w.resize(1500, 950)
    w.show()
    qtbot.waitExposed(w)
    yield w
    w.messages.unattended = True
    w.close()


def _image_array(widget) -> np.ndarray:
    from PySide6.QtGui import QImage

    img = widget.grab().toImage().convertToFormat(QImage.Format.Format_RGB888)
    ptr = img.constBits()
    arr = np.frombuffer(ptr, dtype=np.uint8, count=img.sizeInBytes()).copy()   # copy while the image lives
    return arr.reshape(img.height(), img.bytesPerLine())[:, : img.width() * 3].reshape(img.height(), img.width(), 3)


def _skin_pixels(arr: np.ndarray) -> float:
    """Fraction of pixels with a warm skin tone (r > g > b clearly), which the background never has."""
    r, g, b = (arr[..., k].astype(int) for k in range(3))
    return float(((r > 120) & (r - b > 40) & (r > g)).mean())


def _heartbeat(qtbot, until, timeout_ms: int):
    """Run the event loop until ``until()``, with a 10 ms heartbeat timer on the GUI thread (its late ticks are
    the loop's gaps); returns the Heartbeat for ``largest(start, end)``."""
    from workbench.gui.heartbeat import Heartbeat

    beat = Heartbeat().start()
    try:
        qtbot.waitUntil(until, timeout=timeout_ms)
    finally:
        beat.stop()
    return beat


# Wall-clock bounds. The goal is 100 ms everywhere, and the GUI thread's own work in any gap is held to it. While a
# fit runs the window only relays progress, and while a simulation runs a frame is a copy of the child's vertices and
# normals and one plain-shaded software render of the skin, eyes, teeth and tongue plus Qt's composition of the window
# in one loop pass: 80-92 ms at load 1.7-3.2 on 2 cores (docs/performance.md), held to 120 ms for margin. Drawing a head
# (the fit's preview, the accepted head) leaves one software-rendered frame of the whole scene plus the composition in
# one loop pass: 80-115 ms on a quiet 2-core llvmpipe machine, up to ~210 ms when it is lightly shared, so those hold
# 250 ms in wall time (before these cures the preview took 0.7-1.5 s and accepting the fit 1.3 s).
WALL_LIMIT_S = {"fit running": 0.10, "fit result shown": 0.25, "fit accepted": 0.25, "simulating": 0.12}


def _assert_responsive(gap, what: str) -> None:
    """The window's own work never holds the event loop for 100 ms (GUI-thread CPU in any gap), and no gap lasts
    longer than its wall bound unless other work oversubscribes the machine (then the figure is printed only).
    The wall bound counts the gap less the time the GUI thread was runnable but waited for a CPU that another
    process (the job, the test runner, Xvfb) had: on 2 cores that wait alone once made a 44 ms-CPU gap 143 ms."""
    from workbench.gui.heartbeat import machine_overloaded

    print("\n" + gap.describe(what))
    assert gap.ticks > 20, f"{what}: the heartbeat hardly ran ({gap.ticks} ticks)"
    assert gap.max_cpu_s < 0.1, f"{what}: the GUI thread worked {gap.max_cpu_s * 1000:.0f} ms in one go"
    if not machine_overloaded():
        limit = WALL_LIMIT_S[what]
        assert gap.max_held_s < limit, (f"{what}: the window held the event loop for {gap.max_held_s * 1000:.0f} ms "
                                        f"(> {limit:.2f} s; largest gap {gap.wall_s * 1000:.0f} ms)")


def _display_point(window, world) -> QPoint:
    """Widget pixel of a world point in the 3D view (VTK display y runs upwards)."""
    ren = window.viewer.plotter.renderer
    ren.SetWorldPoint(*world, 1.0)
    ren.WorldToDisplay()
    x, y, _ = ren.GetDisplayPoint()
    h = window.viewer.widget.height()
    return QPoint(int(round(x)), int(round(h - 1 - y)))


def test_window_opens_on_the_reference_head_and_renders_it(window, qtbot, tmp_path):
    window.files.open_reference()
    qtbot.wait(300)
    arr = _image_array(window.viewer.widget)
    assert _skin_pixels(arr) > 0.05, "the 3D view shows no skin: a black or empty view"
    shot = window.save_screenshot(tmp_path / "window.png")
    assert shot.stat().st_size > 20_000
    assert window.viewer.scene is not None and "skin" in window.viewer.scene.actors
    assert "Reference head" in window.messages.label.text()


def test_views_and_toggles_change_the_picture(window, qtbot):
    window.files.open_reference()
    qtbot.wait(200)
    front = _image_array(window.viewer.widget)
    window.viewer.view("profile_right")
    qtbot.wait(200)
    profile = _image_array(window.viewer.widget)
    assert np.abs(front.astype(int) - profile.astype(int)).mean() > 3
    window.toggle_actions["skin"].setChecked(False)
    qtbot.wait(200)
    assert _skin_pixels(_image_array(window.viewer.widget)) < 0.5 * _skin_pixels(profile)
    window.toggle_actions["skin"].setChecked(True)


@pytest.fixture(scope="module")
def synthetic_scan(tmp_path_factory):
    """A scan with known truth: the reference skin warped smoothly, cropped to the face, in centimetres."""
    from workbench.core.geometry.mesh import Mesh
    from workbench.core.geometry.warp import ThinPlateSpline
    from workbench.core.io.meshio import write_mesh
    from workbench.core.reference.heads import load_reference

    head = load_reference("f")
    rng = np.random.default_rng(7)
    lms = head.skin_landmark_positions()
    names = sorted(lms)
    src = np.array([lms[n] for n in names])
    warp = ThinPlateSpline(src, src * 1.04 + rng.normal(0, 1.5, src.shape))
    v = warp.transform(head.skin.vertices)
    keep = (head.skin.vertices[:, 2] > np.percentile(head.skin.vertices[:, 2], 35))   # the face half only
    faces = head.skin.faces[keep[head.skin.faces].all(axis=1)]
    used = np.unique(faces)
    remap = -np.ones(len(v), int)
    remap[used] = np.arange(len(used))
    scan = Mesh(v[used] / 10.0, remap[faces])        # centimetres, as a scanner might write
    path = tmp_path_factory.mktemp("scan") / "synthetic_face.ply"
    write_mesh(scan, path)
    truth = {n: warp.transform(lms[n][None])[0] / 10.0 for n in names}
    return path, truth


def test_landmark_clicks_prediction_fit_age_undo_save_reopen(window, qtbot, tmp_path, synthetic_scan):
    path, truth = synthetic_scan
    assert window.files.open(path)
    qtbot.wait(300)
    assert window.case.scan_mesh is not None and window.case.scan is not None
    unit = window.case.scan_mesh.extent().max()
    assert 120 < unit < 400, f"scan read as {unit:.0f} mm across: the cm scan was not converted to mm"
    # The scan was written in cm: the truth in mm is ten times it (a ratio of the mesh's extent to the landmarks'
    # spread, used before, was 5 % off and put the nose tip 6 mm from its click).
    truth_mm = {n: p * 10.0 for n, p in truth.items()}
    window.viewer.view("front")
    qtbot.wait(300)
    for name in ("prn", "en_r", "en_l"):
        window.landmark_panel.select(name)
        qtbot.mouseClick(window.viewer.widget, Qt.LeftButton, pos=_display_point(window, truth_mm[name]))
        qtbot.waitUntil(lambda n=name: n in window.case.landmarks, timeout=3000)
        placed = window.case.landmarks[name]
        assert placed.status == "placed"
        assert np.linalg.norm(placed.position - truth_mm[name]) < 6.0, f"{name} placed far from the click"
    # From three placed landmarks the others are predicted by the warp, in a job process (the window stays free).
    qtbot.waitUntil(lambda: len(window.case.landmarks) >= 53 and not window.landmarking.predicting(), timeout=60_000)
    predicted = [lm for lm in window.case.landmarks.values() if lm.status in ("predicted", "mid-air")]
    assert len(predicted) >= 50
    err = [np.linalg.norm(lm.position - truth_mm[lm.name]) for lm in predicted if lm.status == "predicted"]
    assert np.median(err) < 10.0
    window.landmarking.accept_predicted()
    # The fit runs in the worker: the progress bar moves and the event loop stays responsive.
    seen = []
    panel = window.refinement_panel
    panel.progress.valueChanged.connect(seen.append)
    panel.iterations.setValue(2)
    panel.start_fit()
    # Measured while the fit runs, and apart from it while its result is drawn (the fitted head's preview).
    from workbench.gui.heartbeat import Heartbeat

    beat = Heartbeat().start()
    try:
        qtbot.waitUntil(lambda: panel.result is not None or not panel.cancel_button.isEnabled(), timeout=180_000)
        assert panel.result is not None, f"the fit did not finish: {panel.message.text()}"
        qtbot.waitUntil(lambda: panel.preview_done, timeout=20_000)
        qtbot.wait(200)        # the last overlay's render and its blit
    finally:
        beat.stop()
    assert any(0 < v < 100 for v in seen), "the progress bar never showed intermediate progress"
    # A fit run on the GUI thread stalls the window for seconds and fails here, as does a preview built at once.
    _assert_responsive(beat.largest(end=panel.finished_at), "fit running")
    _assert_responsive(beat.largest(start=panel.finished_at), "fit result shown")
    assert {"scalars", "feature_mesh"} <= set(window.viewer.scene.actors)
    assert window.viewer.scene.is_visible("scalars") and not window.viewer.scene.is_visible("skin")
    # Accepting the fit draws the fitted head as the case's head: also without stalling the window.
    beat = Heartbeat().start()
    try:
        QTimer.singleShot(0, panel.accept)
        qtbot.waitUntil(lambda: window.case.fitted is not None and not window.viewer.building, timeout=20_000)
        qtbot.wait(200)
    finally:
        beat.stop()
    _assert_responsive(beat.largest(), "fit accepted")
    assert window.viewer.scene.is_visible("skin") and "scalars" not in window.viewer.scene.actors
    fitted = window.case.head
    assert fitted is not None and window.case.fitted is fitted
    # Age the fitted head to 5 years in the worker and apply it.
    aging = window.aging_panel
    aging.target.setValue(5)
    aging.compute([5.0])
    qtbot.waitUntil(lambda: 5.0 in aging.previews, timeout=60_000)
    assert "teeth: 20 primary, 8 unerupted" in aging.message.text()       # a 5-year-old's dentition
    aging.apply()
    aged = window.case.head
    assert aged is not fitted and aged.age == pytest.approx(5.0)
    assert aged.metadata["dentition_age"] == pytest.approx(5.0)
    assert np.ptp(aged.skin.vertices[:, 1]) < np.ptp(fitted.skin.vertices[:, 1])
    # Undo and redo through the window's stack.
    window.undo_stack.undo()
    assert window.case.head is fitted
    window.undo_stack.redo()
    assert window.case.head is aged
    # Save, reopen in a fresh window, compare.
    out = tmp_path / "case.hcase"
    assert window.files.save_to(out)
    assert not window.case.dirty
    from workbench.gui.main_window import MainWindow

    other = MainWindow()
    qtbot.addWidget(other)
    assert other.files.open(out)
    np.testing.assert_allclose(other.case.head.skin.vertices, aged.skin.vertices, atol=1e-9)
    assert set(other.case.landmarks) == set(window.case.landmarks)
    assert other.case.head.age == pytest.approx(5.0)
    other.messages.unattended = True
    other.close()


def test_simulation_runs_in_a_thread_without_blocking_the_window(window, qtbot):
    window.files.open_reference()
    panel = window.simulation_panel
    window.raise_panel("simulation")
    rest = window.case.head.skin.vertices.copy()
    panel.apply_expression("smile")
    assert panel.loop is not None
    # The first frames measure the renderer (a slow software renderer switches to plain shading while animating).
    qtbot.waitUntil(lambda: panel.frames >= 8, timeout=60_000)
    start = panel.frames
    beat = _heartbeat(qtbot, lambda: panel.frames > start + 20, 30_000)
    # A simulation stepped on the GUI thread, or frames queued faster than drawn, stalls the window and fails here.
    _assert_responsive(beat.largest(), "simulating")
    moved = np.linalg.norm(window.viewer.scene.head.skin.vertices - rest, axis=1)
    assert moved.max() > 1.0, "the smile did not move the skin in the view"
    panel.stop()
    assert panel.thread is None


def test_unreadable_files_are_reported_and_the_case_is_kept(window, qtbot, tmp_path):
    window.files.open_reference()
    before = window.case
    bad = tmp_path / "broken.ply"
    bad.write_bytes(b"ply\nformat ascii 1.0\nelement vertex 3\nend_header\n1 2\n")
    assert not window.files.open(bad)
    assert window.case is before
    assert "broken.ply" in window.messages.last_error[0]
    newer = tmp_path / "newer.hcase"
    import json
    import zipfile

    with zipfile.ZipFile(newer, "w") as zf:
        zf.writestr("manifest.json", json.dumps({"format": "headshop-case", "version": 999}))
    assert not window.files.open(newer)
    assert "newer" in window.messages.last_error[1]
    assert window.case is before


def test_norm_table_editor_refuses_a_negative_sd_naming_the_row(window, qtbot):
    window.files.open_reference()
    panel = window.norms_panel
    assert panel.validate()
    col = panel.model.columns.index("sd_mm")
    panel.model.setData(panel.model.index(3, col), "-1.5")
    assert not panel.validate()
    assert "line 5" in panel.validation.text() or "-1.5" in panel.validation.text()
    panel._load_selected()
    assert panel.validate()
    assert panel.measurements.rowCount() > 10, "the case's measurements with z-scores are missing"


def test_prediction_runs_as_a_job_and_follows_the_last_placement(window, qtbot, synthetic_scan):
    from workbench.document.operations import predict_case_landmarks

    path, truth = synthetic_scan
    assert window.files.open(path)
    scale = window.case.scan_mesh.extent().max() / (np.ptp(np.array(list(truth.values())), axis=0).max())
    for name in ("prn", "en_r", "en_l", "ch_r", "ch_l"):      # placed faster than the predictions run
        assert window.landmark_panel.place(name, truth[name] * scale)
        if name == "en_l":
            assert window.landmarking.predicting()                          # the third placement started a job …
    assert "pg" not in window.case.landmarks                    # … and the window did not wait for it
    qtbot.waitUntil(lambda: "pg" in window.case.landmarks and not window.landmarking.predicting(), timeout=60_000)
    placed = {n: lm.position for n, lm in window.case.landmarks.items() if lm.status == "placed"}
    assert sorted(placed) == ["ch_l", "ch_r", "en_l", "en_r", "prn"]
    want = predict_case_landmarks(window.case, window.case.scan_mesh, placed)
    for n in ("pg", "ex_r", "sn", "al_l"):                     # predicted from all five, not from the first three
        np.testing.assert_allclose(window.case.landmarks[n].position, want[n].position, atol=1e-6)


def _open_and_place_three(window, synthetic_scan):
    """Open the synthetic scan and place prn, en_r and en_l (the third starts a prediction job).
    Returns the scan's path and a function that places one more landmark at its true position."""
    path, truth = synthetic_scan
    assert window.files.open(path)
    scale = window.case.scan_mesh.extent().max() / (np.ptp(np.array(list(truth.values())), axis=0).max())

    def place(name):
        return window.landmark_panel.place(name, truth[name] * scale)

    for name in ("prn", "en_r", "en_l"):
        assert place(name)
    return path, place


def test_prediction_of_a_case_replaced_meanwhile_is_dropped(window, qtbot, synthetic_scan):
    # the result of a prediction that was running when another case was opened belongs to the old case: it must
    # neither land in the new one nor ask for a prediction there (which would report "0 landmark(s) placed")
    path, place = _open_and_place_three(window, synthetic_scan)
    assert window.landmarking.predicting() and place("ch_r")
    assert window.landmarking.asked_again                             # the old case asked again meanwhile
    old, window.messages.last_error = window.case, None
    assert window.files.open(path) and window.case is not old
    qtbot.waitUntil(lambda: not window.landmarking.pending, timeout=60_000)
    qtbot.wait(200)
    assert len(window.case.landmarks) == 0, dict(window.case.landmarks)
    assert window.messages.last_error is None, window.messages.last_error
    assert not any(lm.status == "predicted" for lm in old.landmarks.values())


def test_closing_the_window_waits_for_a_running_prediction(window, qtbot, synthetic_scan):
    _open_and_place_three(window, synthetic_scan)
    handle = window.landmarking._predict_handle
    assert handle is not None and handle.is_running()
    window.messages.unattended = True
    window.close()
    assert not handle.is_running()          # its thread ended with the window, not after it


def test_landmark_undo_redo_and_lock(window, qtbot, synthetic_scan):
    path, _truth = synthetic_scan
    assert window.files.open(path)
    p = window.case.scan_mesh.vertices[100]
    window.landmark_panel.auto_predict.setChecked(False)
    assert window.landmark_panel.place("prn", p)
    first = window.case.landmarks["prn"].position.copy()
    assert window.landmark_panel.place("prn", window.case.scan_mesh.vertices[200])
    window.undo_stack.undo()
    np.testing.assert_allclose(window.case.landmarks["prn"].position, first)
    window.undo_stack.redo()
    assert not np.allclose(window.case.landmarks["prn"].position, first)
    window.landmarking.toggle_lock("prn")
    assert window.case.landmarks["prn"].locked
    moved_to = window.case.landmarks["prn"].position.copy()
    window.messages.unattended = True   # no modal box in the test
    assert not window.landmark_panel.place("prn", window.case.scan_mesh.vertices[300])
    np.testing.assert_allclose(window.case.landmarks["prn"].position, moved_to)


def test_automatic_initialisation_proposes_landmarks_near_the_truth(window, qtbot, synthetic_scan):
    path, truth = synthetic_scan
    assert window.files.open(path)
    scale = window.case.scan_mesh.extent().max() / (np.ptp(np.array(list(truth.values())), axis=0).max())
    window.landmarking.auto_initialise()
    qtbot.waitUntil(lambda: len(window.case.landmarks) >= 40, timeout=120_000)
    on_scan = [lm for lm in window.case.landmarks.values() if lm.status == "predicted"]
    err = [np.linalg.norm(lm.position - truth[lm.name] * scale) for lm in on_scan]
    assert len(on_scan) >= 30
    assert np.median(err) < 8.0, f"automatic landmarks are {np.median(err):.1f} mm from the truth (median)"
    window.undo_stack.undo()
    assert len(window.case.landmarks) == 0


@pytest.fixture()
def older_male_head_file(tmp_path):
    """A head file as `headshop fit` or `headshop age` writes one: the male reference, recorded as 40 years old."""
    from workbench.core.io.headfile import save_head
    from workbench.core.reference.heads import load_reference

    head = load_reference("m")
    head.metadata.update(age=40.0)
    return save_head(head, tmp_path / "humface.head")


def _shows_the_subject(window, sex: str, age: float) -> None:
    assert window.aging_panel.sex.currentData() == sex
    assert window.aging_panel.current_age.value() == pytest.approx(age)
    assert (window.case.sex, window.case.age) == (sex, age)


def test_a_head_file_opens_drawn_with_its_own_sex_and_age(window, qtbot, older_male_head_file):
    assert window.files.open(older_male_head_file), window.messages.last_error
    qtbot.wait(300)
    assert _skin_pixels(_image_array(window.viewer.widget)) > 0.05, "the 3D view does not show the head"
    assert window.viewer.scene is not None and window.viewer.scene.head.sex == "m"
    _shows_the_subject(window, "m", 40.0)
    assert window.messages.label.text() == "Opened humface.head (male, 40 years)"
    assert window.norms_panel.measurements.rowCount() > 10, "the head's measurements are missing"


@pytest.mark.parametrize("spec, sex", [("reference", "f"), ("reference:m", "m")])
def test_the_reference_opens_by_name(window, qtbot, spec, sex):
    window.messages.last_error = None
    assert window.files.open(spec), window.messages.last_error
    qtbot.wait(200)
    assert _skin_pixels(_image_array(window.viewer.widget)) > 0.05
    _shows_the_subject(window, sex, 25.0)
    assert window.messages.last_error is None


def test_file_open_takes_scans_heads_and_cases(window, qtbot, monkeypatch, tmp_path, synthetic_scan,
                                              older_male_head_file):
    from PySide6.QtWidgets import QFileDialog

    scan, _truth = synthetic_scan
    open_action = next(a for a in window.menuBar().actions()[0].menu().actions() if a.text() == "Open…")
    asked = []

    def choose(path):
        def dialog(parent, title, folder, filters):
            asked.append(filters)
            return str(path), filters.split(";;")[0]
        monkeypatch.setattr(QFileDialog, "getOpenFileName", dialog)
        open_action.trigger()
        qtbot.wait(100)

    choose(scan)
    assert window.case.scan is not None and window.case.scan_mesh is not None
    assert window.messages.label.text().startswith("Opened synthetic_face.ply — unit cm assumed")
    choose(older_male_head_file)
    _shows_the_subject(window, "m", 40.0)
    assert window.case.scan is None and window.viewer.scene is not None
    assert window.files.save_to(tmp_path / "case.hcase")
    window.files.open("reference")
    choose(tmp_path / "case.hcase")
    assert window.case.path == tmp_path / "case.hcase"
    _shows_the_subject(window, "m", 40.0)
    first = asked[0].split(";;")[0]
    assert all(f"*{s}" in first for s in (".hcase", ".head", ".ply", ".obj", ".stl")), first


@pytest.mark.parametrize("spec", ["humface.head", "reference:m"])
def test_headshop_gui_opens_a_head_file_or_the_reference_in_the_window(tmp_path, older_male_head_file, spec):
    import os
    import subprocess
    import sys

    from PySide6.QtGui import QImage

    shot = tmp_path / "window.png"
    target = str(older_male_head_file) if spec.endswith(".head") else spec
    env = {**os.environ, "HEADSHOP_NONINTERACTIVE": "1"}
    run = subprocess.run([sys.executable, "-m", "workbench.cli", "gui", target, "--screenshot", str(shot), "--exit",
                          "--delay", "1500"], env=env, capture_output=True, text=True, timeout=180)
    assert run.returncode == 0, run.stderr[-2000:]
    assert "no reader" not in run.stderr and "no such file" not in run.stderr, run.stderr
    image = QImage(str(shot)).convertToFormat(QImage.Format.Format_RGB888)
    arr = np.frombuffer(image.constBits(), dtype=np.uint8, count=image.sizeInBytes()).copy()
    arr = arr.reshape(image.height(), image.bytesPerLine())[:, : image.width() * 3].reshape(image.height(),
                                                                                          image.width(), 3)
    middle = arr[:, arr.shape[1] // 3: 2 * arr.shape[1] // 3]
    assert _skin_pixels(middle) > 0.05, "the 3D view in the middle of the window shows no head"


def test_the_turn_queue_runs_one_function_per_event_loop_turn_in_order(qtbot):
    from workbench.gui.turns import TurnQueue

    turns, ran = TurnQueue(), []
    turns.later(lambda: ran.append(("first", list(ran))))
    turns.later(lambda: ran.append(("second", list(ran))))
    assert ran == []                                          # nothing runs in the caller's turn
    qtbot.waitUntil(lambda: len(ran) == 2, timeout=2000)
    assert ran == [("first", []), ("second", [("first", [])])]


def test_an_automatic_initialisation_for_a_case_replaced_meanwhile_is_dropped(window, qtbot, synthetic_scan):
    path, _truth = synthetic_scan
    assert window.files.open(path)
    old = window.case
    proposed = {"prn": (old.scan_mesh.vertices[10], "predicted", 0.9),
                "sn": (old.scan_mesh.vertices[20], "mid-air", 0.3)}
    assert window.files.open(path) and window.case is not old
    window.landmarking._auto_finished(old, proposed)           # the old case's job reports after the new case opened
    assert len(window.case.landmarks) == 0 and len(old.landmarks) == 0
    window.landmarking._auto_finished(window.case, proposed)
    assert {n: lm.status for n, lm in window.case.landmarks.items()} == {"prn": "predicted", "sn": "mid-air"}
    assert "least confident: sn (0.30), prn (0.90)" in window.messages.label.text()
