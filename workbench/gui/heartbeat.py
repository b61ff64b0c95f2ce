"""Measure the GUI thread's responsiveness: a 10 ms timer whose late ticks are the event loop's gaps.

Each tick records the wall clock, the GUI thread's own CPU time and (Linux) the time the thread spent runnable
but waiting for a CPU (/proc/thread-self/schedstat): a long wall gap with little CPU in it is the machine's other
work (or the software rasteriser's threads) delaying the window, a long gap full of GUI thread CPU is the window's
own code blocking it. Wall time less that run-queue wait is how long the loop was held by the window itself
(its CPU, and its waits on locks, pipes and the X server), whatever else the machine runs.
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass

import numpy as np
from PySide6.QtCore import QObject, Qt, QTimer


@dataclass
class Gap:
    wall_s: float          # the largest time between two ticks
    cpu_s: float           # CPU the GUI thread used during that gap
    max_cpu_s: float       # the largest CPU time in any gap
    at_s: float            # when the largest gap began, seconds after the first tick measured
    ticks: int
    load: float            # 1-minute load average when measured
    queued_s: float = 0.0  # of wall_s, time the GUI thread was runnable but waited for a CPU (other processes')
    max_held_s: float = 0.0  # the largest wall time less run-queue wait in any gap: the window's own hold

    def describe(self, what: str) -> str:
        return (f"{what}: largest event-loop gap {1000 * self.wall_s:.0f} ms ({1000 * self.cpu_s:.0f} ms of GUI thread "
                f"CPU in it, at +{self.at_s:.2f} s; most GUI thread CPU in any gap {1000 * self.max_cpu_s:.0f} ms), "
                f"{1000 * self.queued_s:.0f} ms waiting for a CPU; largest hold by the window itself "
                f"{1000 * self.max_held_s:.0f} ms; {self.ticks} ticks, "
                f"load average {self.load:.2f} on {os.cpu_count()} cores")


class Heartbeat(QObject):
    def __init__(self, interval_ms: int = 10, parent=None):
        super().__init__(parent)
        self.wall: list = []
        self.cpu: list = []
        self.queued: list = []
        self._timer = QTimer(self, interval=interval_ms, timeout=self._tick)
        self._timer.setTimerType(Qt.PreciseTimer)

    def _tick(self) -> None:
        self.wall.append(time.perf_counter())
        self.cpu.append(time.thread_time())
        self.queued.append(_run_queue_wait())

    def start(self) -> Heartbeat:
        self._tick()
        self._timer.start()
        return self

    def stop(self) -> None:
        self._timer.stop()
        self._tick()

    def largest(self, start: float | None = None, end: float | None = None) -> Gap:
        """The largest gap between ``start`` and ``end`` (perf_counter; the gap spanning ``start`` counts)."""
        wall, cpu, queued = np.asarray(self.wall), np.asarray(self.cpu), np.asarray(self.queued)
        first = max(0, int(np.searchsorted(wall, start)) - 1) if start is not None else 0
        last = int(np.searchsorted(wall, end, side="right")) if end is not None else len(wall)
        wall, cpu, queued = wall[first:last], cpu[first:last], queued[first:last]
        if len(wall) < 2:
            inf = float("inf")
            return Gap(inf, inf, inf, 0.0, len(wall), os.getloadavg()[0], 0.0, inf)
        gaps, used, waited = np.diff(wall), np.diff(cpu), np.diff(queued)
        i = int(np.argmax(gaps))
        return Gap(float(gaps[i]), float(used[i]), float(used.max()), float(wall[i] - wall[0]), len(wall),
                   os.getloadavg()[0], float(waited[i]), float((gaps - waited).max()))


def _run_queue_wait() -> float:
    """Seconds this thread has spent runnable but not running (Linux schedstat); 0 where not available."""
    try:
        with open("/proc/thread-self/schedstat") as f:
            return int(f.read().split()[1]) * 1e-9
    except (OSError, ValueError, IndexError):
        return 0.0


def machine_overloaded() -> bool:
    """More runnable work than 1.5 times the cores (the window and its job process alone make about one per
    core): other jobs share the machine, and wall-clock gaps then measure the machine, not the window."""
    return os.getloadavg()[0] > 1.5 * (os.cpu_count() or 1)
