"""Workbench responsiveness: the GUI thread's largest event-loop gap while a fit runs, while its result is drawn,
while it is accepted and while a simulation runs, and what fills each long gap (timed slots, renders, scene
builds, garbage collections, sampled stacks of the GUI thread).

    xvfb-run -a -s "-screen 0 1600x1000x24" .venv/bin/python benchmarks/bench_gui_responsiveness.py \
        [--runs 3] [--what fit,sim] [--trace]

``workbench.gui.heartbeat.Heartbeat`` (a 10 ms timer) gives each gap with the GUI thread's CPU in it; a watchdog
thread samples the GUI thread's Python stack while no tick has come for 30 ms. Baseline in the same run: an idle
window. To compare with another version of the workbench, export it (``git archive REV workbench tools``) to a
folder and run with ``HEADSHOP_BENCH_ROOT=FOLDER HEADSHOP_RESOURCES=$PWD/resources`` (copy heartbeat.py in).
"""
from __future__ import annotations

import argparse
import collections
import functools
import gc
import os
import sys
import tempfile
import threading
import time
import traceback
from pathlib import Path

import numpy as np
from PySide6.QtCore import QEventLoop, QTimer
from PySide6.QtWidgets import QApplication

# Another version of the workbench to measure (an exported folder, see above) goes first on sys.path; by default
# the installed package is measured, with tools/ of this checkout.
OTHER_ROOT = os.environ.get("HEADSHOP_BENCH_ROOT")
if OTHER_ROOT:
    sys.path.insert(0, OTHER_ROOT)
ROOT = Path(OTHER_ROOT) if OTHER_ROOT else Path(__file__).resolve().parents[1]
os.environ.setdefault("HEADSHOP_NONINTERACTIVE", "1")


class Trace:
    """Timed calls of chosen methods on the GUI thread, GC pauses, and stack samples during stalls."""

    def __init__(self):
        self.calls: list = []          # (name, start, end)
        self.samples: list = []        # (time, stack text)
        from workbench.gui.heartbeat import Heartbeat

        self.beat = Heartbeat()
        self.ticks = self.beat.wall
        self._main = threading.get_ident()
        self._stop = threading.Event()
        self._gc_start = None
        gc.callbacks.append(self._gc)

    def _gc(self, phase, info):
        if threading.get_ident() != self._main:
            return
        if phase == "start":
            self._gc_start = time.perf_counter()
        elif self._gc_start is not None:
            self.calls.append((f"gc gen{info['generation']}", self._gc_start, time.perf_counter()))

    def wrap(self, obj, attr: str, name: str | None = None) -> None:
        fn = getattr(obj, attr, None)
        if fn is None:                # an older version of the workbench (A/B runs)
            return
        label = name or f"{getattr(obj, '__name__', type(obj).__name__)}.{attr}"

        @functools.wraps(fn)
        def timed(*a, **k):
            if threading.get_ident() != self._main:
                return fn(*a, **k)
            t = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                self.calls.append((label, t, time.perf_counter()))
        setattr(obj, attr, timed)

    def start_sampler(self) -> None:
        def run():
            while not self._stop.is_set():
                time.sleep(0.005)
                last = self.ticks[-1] if self.ticks else None
                now = time.perf_counter()
                if last is not None and now - last > 0.03:
                    frame = sys._current_frames().get(self._main)
                    if frame is not None:
                        stack = traceback.extract_stack(frame)[-7:]
                        self.samples.append((now, " < ".join(f"{Path(f.filename).name}:{f.lineno} {f.name}"
                                                             for f in reversed(stack))))
        threading.Thread(target=run, daemon=True).start()

    def stop(self) -> None:
        self._stop.set()

    def gaps(self, t0: float, t1: float, top: int = 6) -> list:
        all_ticks, all_cpu = np.array(self.ticks), np.array(self.beat.cpu)
        first = max(0, int(np.searchsorted(all_ticks, t0)) - 1)     # the gap that spans t0 counts too
        last = int(np.searchsorted(all_ticks, t1, side="right"))
        ticks, cpu = all_ticks[first:last], all_cpu[first:last]
        if len(ticks) < 2:
            return []
        d = np.diff(ticks)
        order = np.argsort(d)[::-1][:top]
        out = []
        for i in order:
            a, b = ticks[i], ticks[i + 1]
            inside = [(f"CPU {1000 * (cpu[i + 1] - cpu[i]):.0f} ms;", 0.0)]
            inside += [(n, 1000 * (e - s)) for n, s, e in self.calls if s < b and e > a and e - s > 0.004]
            stacks = collections.Counter(s for t, s in self.samples if a <= t <= b + 0.005)
            out.append((1000 * d[i], a - t0, inside, stacks.most_common(3)))
        return out


def instrument(trace: Trace) -> None:
    from pyvista.plotting.plotter import BasePlotter
    from pyvistaqt.rwi import QVTKRenderWindowInteractor

    from workbench.gui import viewer, workers
    from workbench.gui.panels import refinement, simulation
    from workbench.render import scene

    trace.wrap(BasePlotter, "render", "Plotter.render")
    trace.wrap(QVTKRenderWindowInteractor, "paintGL", "paintGL")
    trace.wrap(workers.JobSignals, "__init__", "JobSignals.__init__")
    trace.wrap(viewer.HeadViewer, "show_head")
    trace.wrap(viewer.HeadViewer, "set_points")
    trace.wrap(viewer.HeadViewer, "set_mesh")
    trace.wrap(scene.HeadScene, "__init__", "HeadScene.__init__")
    trace.wrap(scene.HeadScene, "set_skin_vertices")
    trace.wrap(scene.HeadScene, "set_scalars")
    trace.wrap(scene.HeadScene, "set_shading")
    trace.wrap(refinement.RefinementPanel, "_on_progress")
    trace.wrap(refinement.RefinementPanel, "_on_finished")
    trace.wrap(refinement.RefinementPanel, "show_iteration")
    trace.wrap(simulation.SimulationPanel, "_on_frame")
    trace.wrap(workers, "quiet_garbage_collector")
    trace.wrap(viewer.HeadViewer, "render_now")


def wait(app, trace, seconds: float = 0.0, until=None, timeout: float = 300.0) -> None:
    """Run the real event loop (as app.exec would) in 20 ms slices until ``until()`` or the time is up."""
    end = time.perf_counter() + (timeout if until else seconds)
    while time.perf_counter() < end:
        loop = QEventLoop()
        QTimer.singleShot(20, loop.quit)
        loop.exec()
        if until is not None and until():
            return


def run_fit(app, w, trace, scan, truth) -> tuple:
    w.files.open(scan)
    wait(app, trace, 0.5)
    w.landmark_panel.auto_predict.setChecked(True)
    for name in ("prn", "en_r", "en_l"):
        w.landmark_panel.place(name, truth[name])
    w.landmarking.accept_predicted()
    wait(app, trace, 0.5)
    panel = w.refinement_panel
    panel.iterations.setValue(2)
    panel.finished_at = None
    t0 = time.perf_counter()
    panel.start_fit()
    wait(app, trace, until=lambda: panel.result is not None or not panel.cancel_button.isEnabled())
    arrived = panel.finished_at or time.perf_counter()
    wait(app, trace, 1.0)                      # the preview of the fitted head is drawn in this second
    shown = time.perf_counter()
    if panel.result is not None:               # accept: the fitted head becomes the case's head
        QTimer.singleShot(0, panel.accept)
        wait(app, trace, 0.1)
        wait(app, trace, until=lambda: not getattr(w.viewer, "building", False), timeout=30)
        wait(app, trace, 0.3)
    return t0, arrived, shown, time.perf_counter()


def run_sim(app, w, trace) -> tuple:
    w.files.open_reference()
    wait(app, trace, 0.5)
    panel = w.simulation_panel
    w.raise_panel("simulation")
    panel.apply_expression("smile")
    wait(app, trace, until=lambda: panel.frames >= 8, timeout=60)
    t0 = time.perf_counter()
    start = panel.frames
    wait(app, trace, until=lambda: panel.frames > start + 40, timeout=60)
    t1 = time.perf_counter()
    frames = panel.frames - start
    scene = w.viewer.scene
    print(f"  shading while animating: {scene.shading if scene is not None else None}; "
          f"{panel.message.text()[:90]}")
    panel.stop()
    return t0, t1, frames


def largest(trace, a, b) -> float:
    return 1000 * trace.beat.largest(a, b).wall_s


def report(title, trace, a, b, show: bool) -> None:
    renders = [1000 * (e - s) for n, s, e in trace.calls if n == "HeadViewer.render_now" and a <= s <= b]
    median = f"{np.median(renders):.0f}" if renders else "-"
    gap = trace.beat.largest(a, b)
    print(f"  {gap.describe(title)}; {len(renders)} renders, median {median} ms")
    if not show:
        return
    for ms, at, inside, stacks in trace.gaps(a, b):
        print(f"    gap {ms:6.1f} ms at +{at:.2f} s: " + ", ".join(f"{n} {d:.0f}" for n, d in inside[:8]))
        for s, c in stacks:
            print(f"        {c}x {s[:230]}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--what", default="fit,sim")
    ap.add_argument("--trace", action="store_true", help="print what fills the longest gaps")
    args = ap.parse_args()
    from workbench.gui.main_window import MainWindow

    sys.path.insert(0, str(ROOT / "tools"))   # gui_screenshots.py, a script beside the others (no package)
    from gui_screenshots import synthetic_scan

    import workbench

    print(f"workbench from {Path(workbench.__file__).parent}")
    app = QApplication.instance() or QApplication(sys.argv[:1])
    trace = Trace()
    instrument(trace)
    trace.beat.start()
    trace.start_sampler()
    w = MainWindow()
    w.resize(1500, 950)
    w.show()
    w.files.open_reference()
    wait(app, trace, 1.0)
    a = time.perf_counter()
    wait(app, trace, 2.0)
    print(f"load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f}; cores {os.cpu_count()}")
    report("idle window (baseline)", trace, a, time.perf_counter(), False)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        scan, truth = synthetic_scan(Path(tmp))
        for run in range(args.runs):
            if "fit" in args.what:
                t0, arrived, t1, t2 = run_fit(app, w, trace, scan, truth)
                during, after = largest(trace, t0, arrived), largest(trace, arrived, t1)
                rows.append(("fit", run, during, after, largest(trace, t1, t2), os.getloadavg()[0]))
                print(f"run {run} fit ({arrived - t0:.1f} s: {w.refinement_panel.message.text()[:60]}), "
                      f"load {os.getloadavg()[0]:.2f}")
                report("during the fit", trace, t0, arrived, args.trace)
                report("result shown", trace, arrived, t1, args.trace)
                report("fit accepted", trace, t1, t2, args.trace)
            if "sim" in args.what:
                t0, t1, frames = run_sim(app, w, trace)
                rows.append(("sim", run, largest(trace, t0, t1), float("nan"), float("nan"), os.getloadavg()[0]))
                print(f"run {run} simulation ({frames} frames in {t1 - t0:.1f} s, "
                      f"{frames / (t1 - t0):.1f} fps), load {os.getloadavg()[0]:.2f}")
                report("simulating", trace, t0, t1, args.trace)
    trace.stop()
    print("\n| operation | run | largest gap during (ms) | as the result is shown (ms) | as it is accepted (ms) "
          "| load |")
    print("|---|---|---|---|---|---|")
    def cell(v: float) -> str:
        return "" if np.isnan(v) else f"{v:.0f}"

    for what, run, during, after, accepted, load in rows:
        print(f"| {what} | {run} | {during:.0f} | {cell(after)} | {cell(accepted)} | {load:.2f} |")
    w.messages.unattended = True
    w.close()


if __name__ == "__main__":
    main()
