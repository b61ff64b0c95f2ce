"""Run long core operations (fit, aging with samples, simulation) in a QThread with progress and Cancel."""
from __future__ import annotations

import traceback

from PySide6.QtCore import QObject, QThread, Signal, Slot

from workbench.core.errors import Cancelled


class Worker(QObject):
    """Calls ``fn(progress=..., cancel=..., **kwargs)`` in a worker thread; results come back as signals."""

    progress = Signal(float, str)
    finished = Signal(object)
    failed = Signal(str)
    cancelled = Signal()

    def __init__(self, fn, **kwargs):
        super().__init__()
        self._fn = fn
        self._kwargs = kwargs
        self._cancel = False

    def request_cancel(self) -> None:
        self._cancel = True

    def is_cancelled(self) -> bool:
        return self._cancel

    @Slot()
    def run(self) -> None:
        try:
            result = self._fn(progress=self._report, cancel=self.is_cancelled, **self._kwargs)
        except Cancelled:
            self.cancelled.emit()
        except Exception as exc:  # a failing worker must never take the window down
            detail = traceback.format_exc(limit=4)
            self.failed.emit(f"{exc}\n\n{detail}" if not str(exc) else str(exc))
        else:
            self.finished.emit(result)

    def _report(self, fraction: float, message: str = "") -> None:
        self.progress.emit(float(fraction), str(message))


class WorkerHandle:
    """Owns a QThread and its Worker; keeps both alive until the thread ends."""

    def __init__(self, fn, parent=None, **kwargs):
        self.thread = QThread(parent)
        self.worker = Worker(fn, **kwargs)
        self.worker.moveToThread(self.thread)
        self.thread.started.connect(self.worker.run)
        for sig in (self.worker.finished, self.worker.failed, self.worker.cancelled):
            sig.connect(self.thread.quit)
        self.thread.finished.connect(self.worker.deleteLater)

    def start(self) -> "WorkerHandle":
        self.thread.start()
        return self

    def cancel(self) -> None:
        self.worker.request_cancel()

    def is_running(self) -> bool:
        return self.thread.isRunning()

    def wait(self, ms: int = 30000) -> bool:
        return self.thread.wait(ms)
