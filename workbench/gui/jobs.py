"""The child-process side of long GUI operations (Qt-free, so the child imports no Qt).

Numerical libraries (LAPACK through scipy, open3d) hold Python's GIL in long calls; run in a thread they would
freeze the window for hundreds of milliseconds. A child process cannot.
"""
from __future__ import annotations

import traceback
from collections.abc import Callable


def _leave_a_core_for_the_window() -> None:
    """Numerical threads use all cores but one, so the GUI thread always finds a free core."""
    import os

    cores = str(max(1, (os.cpu_count() or 2) - 1))
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
        os.environ[var] = cores     # read by open3d and numba when they load, after this point
    try:
        from threadpoolctl import threadpool_limits

        threadpool_limits(int(cores))   # numpy's BLAS is already loaded (the arguments brought it)
    except ImportError:
        pass


def run_job(fn: Callable, kwargs: dict, queue, cancel_event) -> None:
    """Call ``fn`` (a module-level function: it travels by name) with progress/cancel wired to the parent; post
    the outcome on ``queue``."""
    from workbench.core.errors import Cancelled, HeadShopError

    _leave_a_core_for_the_window()    # (the parent has lowered this process's priority: see workers.start_child)

    def progress(fraction: float, message: str = "") -> None:
        queue.put(("progress", float(fraction), str(message)))

    try:
        result = fn(progress=progress, cancel=cancel_event.is_set, **kwargs)
    except Cancelled:
        queue.put(("cancelled",))
    except HeadShopError as exc:
        queue.put(("failed", str(exc)))
    except Exception as exc:  # reported in the window with its traceback, never fatal
        queue.put(("failed", f"{type(exc).__name__}: {exc}\n\n{traceback.format_exc(limit=6)}"))
    else:
        queue.put(("done", result))


def view_frame(normals_of, vertices, view=None):
    """Skin ``vertices`` in the frame the window shows the head in (``view``: 4x4 matrix or None) and their unit
    area-weighted normals (``normals_of``: a core.mesh.VertexNormals of the skin), both float32: the window then
    only copies them into the arrays VTK draws."""
    import numpy as np

    if view is not None:
        vertices = vertices @ view[:3, :3].T + view[:3, 3]
    normals = normals_of(vertices)
    return np.ascontiguousarray(vertices, dtype=np.float32), np.ascontiguousarray(normals, dtype=np.float32)


def run_simulation(head, frame_s: float, controls, frames, drawn, stop, view=None) -> None:
    """Real-time simulation loop of the simulation panel, in a child process.

    ``controls`` brings (contractions, jaw) from the window; a frame goes out on ``frames`` only when the
    window has drawn the previous one (``drawn``), so a slow renderer drops frames instead of queueing them.
    A frame is (vertices, normals, simulated time): see ``view_frame``.
    """
    import queue
    import time

    from workbench.core.geometry.mesh import VertexNormals
    from workbench.document import operations

    try:
        normals_of = VertexNormals(head.skin.faces, head.skin.n_vertices)
        sim = operations.make_simulator(head)
        frames.put(("ready", len(head.muscles)))
        sim_time = 0.0
        while not stop.is_set():
            start = time.perf_counter()
            latest = None
            while True:
                try:
                    latest = controls.get_nowait()
                except queue.Empty:
                    break
            if latest is not None:
                operations.set_simulation_controls(sim, *latest)
            sim_time += operations.advance_simulation(sim, frame_s)
            if drawn.is_set():
                drawn.clear()
                frames.put(("frame", *view_frame(normals_of, sim.skin, view), sim_time))
            rest = frame_s - (time.perf_counter() - start)
            if rest > 0:
                time.sleep(rest)
    except Exception as exc:  # reported in the window, never fatal
        frames.put(("failed", f"{type(exc).__name__}: {exc}"))
