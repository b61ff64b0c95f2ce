"""Run long core operations (fit, aging with samples, simulation) in a QThread with progress and Cancel."""
from __future__ import annotations

import multiprocessing
import queue as queue_mod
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


def quiet_garbage_collector() -> None:
    """Move the long-lived objects out of the collector's reach: a full collection over the whole heap
    (Qt, VTK, numpy objects) takes 100+ ms and would stall the window while a job runs."""
    import gc

    gc.collect()
    gc.freeze()


class JobSignals(QObject):
    """Lives in the GUI thread; a job thread emits through it, so every slot runs queued in the GUI thread."""

    progress = Signal(float, str)
    finished = Signal(object)
    failed = Signal(str)
    cancelled = Signal()


class ProcessJob(QThread):
    """Runs ``module:function`` in a child process (spawned: safe beside Qt's threads). This thread only waits
    on the child's queue, so the GUI thread keeps the GIL and stays responsive however heavy the numerics."""

    def __init__(self, target: str, signals: JobSignals, parent=None, **kwargs):
        super().__init__(parent)
        self.target, self.signals, self.kwargs = target, signals, kwargs
        self.context = multiprocessing.get_context("spawn")
        self.cancel_event = self.context.Event()

    def run(self) -> None:
        from .jobs import run_job

        q = self.context.Queue()
        child = self.context.Process(target=run_job, args=(self.target, self.kwargs, q, self.cancel_event),
                                     daemon=True)
        try:
            child.start()
            while True:
                try:
                    msg = q.get(timeout=0.25)
                except queue_mod.Empty:
                    if not child.is_alive():
                        self.signals.failed.emit(f"the worker process stopped unexpectedly (exit code "
                                                 f"{child.exitcode}).")
                        return
                    continue
                kind = msg[0]
                if kind == "progress":
                    self.signals.progress.emit(msg[1], msg[2])
                elif kind == "done":
                    self.signals.finished.emit(msg[1])
                    return
                elif kind == "cancelled":
                    self.signals.cancelled.emit()
                    return
                else:
                    self.signals.failed.emit(msg[1])
                    return
        except Exception as exc:  # e.g. a result that cannot be sent back
            self.signals.failed.emit(f"{type(exc).__name__}: {exc}")
        finally:
            if child.pid is not None:
                child.join(timeout=5)
                if child.is_alive():
                    child.terminate()


class ProcessWorkerHandle:
    """The panels' handle on a ProcessJob: ``worker`` carries the signals, as for WorkerHandle."""

    def __init__(self, target: str, parent=None, **kwargs):
        self.worker = JobSignals(parent)
        self.thread = ProcessJob(target, self.worker, parent, **kwargs)

    def start(self) -> "ProcessWorkerHandle":
        quiet_garbage_collector()
        self.thread.start()
        return self

    def cancel(self) -> None:
        self.thread.cancel_event.set()

    def is_running(self) -> bool:
        return self.thread.isRunning()

    def wait(self, ms: int = 30000) -> bool:
        return self.thread.wait(ms)
