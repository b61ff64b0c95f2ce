"""Screenshots of every workbench panel for docs/ and the README (run under Xvfb).

    xvfb-run -a -s "-screen 0 1600x1000x24" .venv/bin/python tools/gui_screenshots.py [OUT_DIR]

The scan is synthetic (made from the bundled reference head: warped, cropped to the face), so the pictures carry
no third-party data.
"""
from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np
from PySide6.QtWidgets import QApplication

ROOT = Path(__file__).resolve().parents[1]


def synthetic_scan(folder: Path) -> Path:
    from workbench.core.geometry.mesh import Mesh
    from workbench.core.geometry.warp import ThinPlateSpline
    from workbench.core.io.meshio import write_mesh
    from workbench.core.reference.heads import load_reference

    head = load_reference("f")
    lms = head.skin_landmark_positions()
    src = np.array([lms[n] for n in sorted(lms)])
    warp = ThinPlateSpline(src, src * 1.03 + np.random.default_rng(3).normal(0, 1.2, src.shape))
    v = warp.transform(head.skin.vertices)
    keep = head.skin.vertices[:, 2] > np.percentile(head.skin.vertices[:, 2], 35)
    faces = head.skin.faces[keep[head.skin.faces].all(axis=1)]
    used = np.unique(faces)
    remap = -np.ones(len(v), int)
    remap[used] = np.arange(len(used))
    path = folder / "synthetic_face.ply"
    write_mesh(Mesh(v[used], remap[faces]), path)
    return path, {n: warp.transform(lms[n][None])[0] for n in lms}


def settle(app, ms: int = 600) -> None:
    import time

    end = time.time() + ms / 1000
    while time.time() < end:
        app.processEvents()
        time.sleep(0.02)


def main(out: Path) -> None:
    from workbench.gui.main_window import MainWindow

    out.mkdir(parents=True, exist_ok=True)
    app = QApplication.instance() or QApplication(sys.argv[:1])
    w = MainWindow()
    w.resize(1600, 1000)
    w.show()
    settle(app)
    w.files.open_reference()
    w.viewer.view("three_quarter")
    w.raise_panel("norms")
    w.norms_panel.plot_measurement("zy-zy")
    settle(app)
    w.save_screenshot(out / "gui-anthropometry.png")
    w.raise_panel("simulation")
    w.simulation_panel.apply_expression("smile")
    settle(app, 2500)
    w.save_screenshot(out / "gui-simulation.png")
    w.simulation_panel.stop()
    w.raise_panel("aging")
    w.aging_panel.compute([5.0])
    while not w.aging_panel.previews:
        settle(app, 200)
    w.aging_panel.mode.setCurrentIndex(1)
    w.viewer.view("front")
    settle(app)
    w.save_screenshot(out / "gui-aging.png")
    w.aging_panel.restore_view()
    w.raise_panel("surgery")
    w.surgery_panel.moves["mandible_advance"].setValue(6.0)
    w.surgery_panel.moves["genioplasty_advance"].setValue(3.0)
    w.surgery_panel.compute()
    while w.surgery_panel.preview is None and w.surgery_panel.handle.is_running():
        settle(app, 200)
    settle(app)
    w.save_screenshot(out / "gui-surgery.png")
    w.surgery_panel.restore_view()
    with tempfile.TemporaryDirectory() as tmp:
        w.messages.unattended = True
        path, truth = synthetic_scan(Path(tmp))
        w.files.open(path)
        w.messages.unattended = False
        settle(app)
        w.viewer.view("front")
        w.raise_panel("landmarks")
        ref = w.refinement_panel
        for name in ("prn", "en_r", "en_l"):      # three clicks' worth: the rest is predicted by the warp
            w.landmark_panel.select(name)
            w.landmark_panel.place(name, truth[name])
        w.landmark_panel.select("ex_r")
        settle(app)
        w.save_screenshot(out / "gui-landmarking.png")
        w.raise_panel("refinement")
        ref.start_fit()
        while ref.handle is not None and ref.handle.is_running():
            settle(app, 200)
        while ref.result is not None and not ref.preview_done:   # the preview is drawn over a few frames
            settle(app, 100)
        settle(app)
        w.save_screenshot(out / "gui-refinement.png")
    w.messages.unattended = True
    w.close()
    print(f"screenshots written to {out}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs" / "images")
