"""Run long core operations (fit, aging, automatic landmarks) in a child process driven by a QThread."""
from __future__ import annotations

import multiprocessing
import queue as queue_mod

from PySide6.QtCore import QObject, QThread, Signal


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
