"""The surgery panel in a real window under Xvfb: set a move, preview (the solve in a job process), apply as an
undoable step in the audit log, undo."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pytestqt")
pytestmark = pytest.mark.gui

import test_gui_workbench as workbench_tests  # noqa: E402
from PySide6.QtCore import Qt  # noqa: E402

# The window under Xvfb and the test config folder, as the workbench's own tests have them (pytest fixtures).
window = workbench_tests.window
_config_dir = workbench_tests._config_dir
_image_array = workbench_tests._image_array


def _row(table, name: str) -> list[str]:
    for r in range(table.rowCount()):
        if table.item(r, 0).text() == name:
            return [table.item(r, c).text() for c in range(table.columnCount())]
    raise AssertionError(f"{name} is not in the table")


def test_surgery_panel_previews_applies_and_undoes_a_mandibular_advance(window, qtbot):
    from workbench.document.audit import head_sha256

    window.files.open_reference()
    window.raise_panel("surgery")
    qtbot.waitUntil(lambda: window.viewer.scene is not None and not window.viewer.building, timeout=60000)
    panel = window.surgery_panel
    case = window.session.case
    before = head_sha256(case.head)
    chin_before = case.head.skin_landmark_positions()["pg"].copy()
    assert panel.moves["mandible_advance"].maximum() == 10.0 and panel.moves["mandible_advance"].minimum() == -9.0
    assert panel.moves["mandible_rotate"].suffix() == " °"
    panel.moves["mandible_advance"].setValue(6.0)
    qtbot.mouseClick(panel.preview_button, Qt.LeftButton)
    assert not panel.preview_button.isEnabled() and panel.cancel_button.isEnabled()   # running in the job process
    qtbot.waitUntil(lambda: panel.preview is not None, timeout=240000)
    assert head_sha256(case.head) == before and len(case.audit) == 1               # a preview changes nothing
    # the chin came forward with the mandible (soft to hard about 1.0), in the table and on the view
    dx, dy, dz, moved = (float(t) for t in _row(panel.landmark_table, "pg (skin)")[1:])
    assert 5.4 < dz < 6.6 and abs(dx) < 0.5 and moved >= dz
    assert float(_row(panel.landmark_table, "pogonion (skull)")[3]) == pytest.approx(6.0, abs=0.2)
    assert panel.measurement_table.rowCount() > 0
    scene = window.viewer.scene
    assert "scalars" in scene.actors and "skin change (mm)" in window.viewer.plotter.scalar_bars
    np.testing.assert_allclose(scene.head.skin_landmark_positions()["pg"][2], chin_before[2] + dz, atol=0.06)
    qtbot.wait(300)
    pixels = _image_array(window.viewer.widget)
    assert pixels.mean() > 40 and pixels.std() > 20, "the 3D view is black or empty"

    outcome = panel.preview
    qtbot.mouseClick(panel.apply_button, Qt.LeftButton)
    assert head_sha256(case.head) == head_sha256(outcome.head) != before
    assert panel.preview is None and not panel.apply_button.isEnabled()      # applied: nothing left to apply
    entry = case.audit.entries[-1]
    assert entry.operation == "surgery" and entry.parameters["mandible_advance"] == 6.0
    assert entry.inputs["head"] == before and entry.outputs["head"] == head_sha256(case.head)
    assert window.undo_stack.undoText() == "surgery"
    qtbot.waitUntil(lambda: not window.viewer.building, timeout=60000)

    window.undo_stack.undo()
    assert head_sha256(case.head) == before
    assert case.audit.entries[-1].operation == "undo" and case.audit.entries[-1].undoes == entry.id
    assert [e.operation for e in case.audit.effective()] == ["new case"]
    window.undo_stack.redo()
    assert case.audit.effective()[-1].operation == "surgery"
