"""Work spread over event-loop turns, one piece per turn, so the window answers input between them."""
from __future__ import annotations

from collections import deque
from collections.abc import Callable

from PySide6.QtCore import QObject, QTimer

from workbench.gui.viewer import TURN_MS


class TurnQueue(QObject):
    """A queue the panels share: ``later(fn)`` runs ``fn`` in a later turn, one queued function per turn, in order."""

    def __init__(self, parent=None):
        super().__init__(parent)
        self._queue: deque[Callable[[], None]] = deque()
        self._timer = QTimer(self, singleShot=True, interval=TURN_MS, timeout=self._run_one)

    def later(self, fn: Callable[[], None]) -> None:
        self._queue.append(fn)
        if not self._timer.isActive():
            self._timer.start()

    def _run_one(self) -> None:
        if not self._queue:
            return
        fn = self._queue.popleft()
        try:
            fn()
        finally:                       # the next one waits a whole turn after this one has finished
            if self._queue:
                self._timer.start()
