"""Run long core operations (fit, aging, automatic landmarks) in a child process driven by a QThread."""
from __future__ import annotations

import multiprocessing
import queue as queue_mod
import time
from collections.abc import Callable

from PySide6.QtCore import QObject, QThread, Signal

# Each progress update repaints part of the window, and every repaint composites the whole window (OpenGL view).
PROGRESS_INTERVAL_S = 0.1
# Job processes run at this niceness: the window's process wins the CPU whenever it needs it.
CHILD_NICENESS = 10


def quiet_garbage_collector() -> None:
    """Move the long-lived objects out of the collector's reach: a full collection over the whole heap (Qt,
    VTK, numpy objects) takes 100-450 ms and would stall the window while a job runs. No collection first:
    that would be the very stall (the little garbage frozen with the rest is the price)."""
    import gc

    gc.freeze()


def job_context():
    """The multiprocessing context for job processes: a fork server where there is one (the window's big
    process never forks, which would hold the GIL and stall the window for a few hundred ms; the server is a
    small Qt-free process with the job modules already imported), else spawn."""
    try:
        ctx = multiprocessing.get_context("forkserver")
    except ValueError:
        return multiprocessing.get_context("spawn")
    ctx.set_forkserver_preload(["workbench.gui.jobs", "numpy", "scipy.sparse"])
    return ctx


def prepare_job_processes() -> None:
    """Start the fork server now (when the window opens) rather than with the first job."""
    if job_context().get_start_method() == "forkserver":
        from multiprocessing import forkserver

        forkserver.ensure_running()


def one_numeric_thread():
    """Numerical libraries of the window's process use one thread (the other core is the job processes' and the
    software renderer's); returns the limiter, whose ``restore_original_limits()`` undoes it."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        return None
    return threadpool_limits(1)


def start_child(process, niceness: int = CHILD_NICENESS) -> None:
    """Start a job process and lower its priority at once, from the parent: the child's own start-up (imports,
    unpickling its arguments) then never competes with the window either."""
    import os

    process.start()
    if hasattr(os, "setpriority"):
        try:
            os.setpriority(os.PRIO_PROCESS, process.pid, niceness)
        except OSError:   # gone already, or not permitted: it only runs at normal priority
            pass


class JobSignals(QObject):
    """Lives in the GUI thread; a job thread emits through it, so every slot runs queued in the GUI thread."""

    progress = Signal(float, str)
    finished = Signal(object)
    failed = Signal(str)
    cancelled = Signal()


class ProcessJob(QThread):
    """Runs ``target`` (a module-level function, e.g. ``operations.run_fit_preview``) in a child process (never
    forked from this one: safe beside Qt's threads). This thread only waits on the child's queue, so the GUI
    thread keeps the GIL and stays responsive however heavy the numerics."""

    def __init__(self, target: Callable, signals: JobSignals, parent=None, **kwargs):
        super().__init__(parent)
        self.target, self.signals, self.kwargs = target, signals, kwargs
        self.context = job_context()
        self.cancel_event = self.context.Event()

    def run(self) -> None:
        from workbench.gui.jobs import run_job

        q = self.context.Queue()
        child = self.context.Process(target=run_job, args=(self.target, self.kwargs, q, self.cancel_event),
                                     daemon=True)
        try:
            start_child(child)
            pending, last = None, 0.0       # progress is shown at most every PROGRESS_INTERVAL_S, the newest first
            while True:
                wait = 0.25 if pending is None else max(0.0, last + PROGRESS_INTERVAL_S - time.perf_counter())
                try:
                    msg = q.get(timeout=wait)
                except queue_mod.Empty:
                    if pending is not None:
                        self.signals.progress.emit(*pending)
                        pending, last = None, time.perf_counter()
                    elif not child.is_alive():
                        self.signals.failed.emit(f"the worker process stopped unexpectedly (exit code "
                                                 f"{child.exitcode}).")
                        return
                    continue
                kind = msg[0]
                if kind == "progress":
                    pending = (msg[1], msg[2])
                    if time.perf_counter() - last >= PROGRESS_INTERVAL_S:
                        self.signals.progress.emit(*pending)
                        pending, last = None, time.perf_counter()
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

    def __init__(self, target: Callable, parent=None, **kwargs):
        self.worker = JobSignals(parent)
        self.thread = ProcessJob(target, self.worker, parent, **kwargs)

    def start(self) -> ProcessWorkerHandle:
        quiet_garbage_collector()
        self.thread.start()
        return self

    def cancel(self) -> None:
        self.thread.cancel_event.set()

    def is_running(self) -> bool:
        return self.thread.isRunning()

    def wait(self, ms: int = 30000) -> bool:
        return self.thread.wait(ms)
