"""QUndoStack integration: every document command becomes one undoable step."""
from __future__ import annotations

from PySide6.QtGui import QUndoCommand, QUndoStack

from workbench.document.case import Case
from workbench.document.commands import ApplyOutcome, Command, Outcome
from workbench.document.events import Event
from workbench.document.session import Session
from workbench.gui.messages import StatusMessages


class CaseUndoCommand(QUndoCommand):
    """Wraps a workbench.document command on one case; redo() is do(), so pushing it applies it once."""

    def __init__(self, case: Case, command: Command):
        super().__init__(command.text)
        self.case = case
        self.command = command
        self.failed: Exception | None = None

    def redo(self) -> None:
        try:
            self.command.do(self.case)
        except Exception as exc:  # refused edits (locked landmark, bad value) must not enter the stack as done
            self.failed = exc
            self.setObsolete(True)

    def undo(self) -> None:
        self.command.undo(self.case)


class CaseEditor:
    """Edits of the open case through the window's undo stack (emptied when another case is opened); a refused
    edit is shown in the window, not raised."""

    def __init__(self, session: Session, undo_stack: QUndoStack, messages: StatusMessages):
        self.session = session
        self.undo_stack = undo_stack
        self.messages = messages
        session.events.connect(self._on_event)

    def _on_event(self, event: Event) -> None:
        if event.kind == "loaded":
            self.undo_stack.clear()

    def push(self, command: Command) -> bool:
        wrapper = CaseUndoCommand(self.session.case, command)
        self.undo_stack.push(wrapper)
        if wrapper.failed is not None:
            self.messages.show_error("That edit was refused", wrapper.failed)
            return False
        return True

    def apply_outcome(self, outcome: Outcome, make_current: bool | None = None) -> bool:
        return self.push(ApplyOutcome(outcome, make_current=make_current))
