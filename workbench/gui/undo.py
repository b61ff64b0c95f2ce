"""QUndoStack integration: every document command becomes one undoable step."""
from __future__ import annotations

from PySide6.QtGui import QUndoCommand


class CaseUndoCommand(QUndoCommand):
    """Wraps a workbench.document command; redo() is do(), so pushing it applies it once."""

    def __init__(self, window, command):
        super().__init__(command.text)
        self.window = window
        self.command = command
        self.failed: Exception | None = None

    def redo(self) -> None:
        try:
            self.command.do(self.window.case)
        except Exception as exc:  # refused edits (locked landmark, bad value) must not enter the stack as done
            self.failed = exc
            self.setObsolete(True)

    def undo(self) -> None:
        self.command.undo(self.window.case)
