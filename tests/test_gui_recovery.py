"""Every case survives a crash (issue 16 item 6): at start-up the workbench offers the unsaved work an earlier
session left, untitled cases included, and opens the newest when asked."""
from __future__ import annotations

import os

import pytest

pytest.importorskip("pytestqt")
pytestmark = pytest.mark.gui


@pytest.fixture(autouse=True)
def _config_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("HEADSHOP_CONFIG_DIR", str(tmp_path / "config"))
    monkeypatch.setenv("HEADSHOP_NONINTERACTIVE", "1")


def _crashed_untitled_case(examiner: str):
    """An untitled case's autosave as a session that was killed leaves it (another process id)."""
    from workbench.core.reference.heads import load_reference
    from workbench.document.autosave import SIDE
    from workbench.document.case import Case
    from workbench.document.casefile import write_case
    from workbench.document.recent import config_dir

    case = Case.from_head(load_reference("m"), "reference:m")
    case.info.examiner = examiner
    side = config_dir() / "autosave" / f"untitled-{os.getpid() + 1}.hcase{SIDE}"
    side.parent.mkdir(parents=True, exist_ok=True)
    write_case(case, side)
    return side


def test_an_untitled_case_left_by_a_crash_is_offered_and_recovered(qtbot, monkeypatch):
    from workbench.gui.main_window import MainWindow

    side = _crashed_untitled_case("Dr. Crash")
    w = MainWindow()
    qtbot.addWidget(w)
    w.show()
    assert w.files.recoverable() == [side]
    asked = []
    monkeypatch.setattr(w.messages, "ask", lambda title, text: asked.append(text) or True)
    assert w.files.offer_recovery()
    assert "1 case(s) have unsaved work" in asked[0]
    assert w.session.case.info.examiner == "Dr. Crash" and w.session.case.dirty
    assert not side.exists()                          # its work now lives in this session's own autosave
    assert w.files.recoverable() == []
    w.messages.unattended = True
    w.close()


def test_declining_keeps_the_autosave_for_later(qtbot, monkeypatch):
    from workbench.gui.main_window import MainWindow

    side = _crashed_untitled_case("Dr. Later")
    w = MainWindow()
    qtbot.addWidget(w)
    monkeypatch.setattr(w.messages, "ask", lambda title, text: False)
    assert not w.files.offer_recovery()
    assert side.exists() and w.session.case.info.examiner != "Dr. Later"
    w.messages.unattended = True
    w.close()
