"""The open case of a workbench (no Qt): one list of listeners that follows whichever case is open."""
from __future__ import annotations

from workbench.document.case import Case
from workbench.document.events import Event, EventEmitter


class Session:
    """Holds the open case. ``events`` carries every event of that case, and ``loaded`` when another case is
    opened, so a view connects once and never hears from a case that has been closed."""

    def __init__(self, case: Case | None = None):
        self._case = case if case is not None else Case()
        self.events = EventEmitter()
        self._case.events.connect(self._relay)

    @property
    def case(self) -> Case:
        return self._case

    def open(self, case: Case) -> None:
        """Make ``case`` the open case; listeners hear ``loaded`` once it is in place."""
        self._case.events.disconnect(self._relay)
        self._case = case
        case.events.connect(self._relay)
        self.events.emit("loaded", title=case.title)

    def _relay(self, event: Event) -> None:
        self.events.emit(event.kind, **event.detail)
