"""The dense correspondence stage alone, on the start the rest of the fit gives it (quick to iterate on).

    .venv/bin/python benchmarks/bench_dense.py [--refresh] [--only NAME ...] [--set CONST=VALUE ...]
                                               [--against OTHER_dense.py] [--repeat N]

The fit up to the dense stage (pose, landmarks, initial warp, refinement: ``fit_head(..., dense=False)``) is run
once per scan and cached in ``$TMPDIR/headshop-dense-cache/`` (``--refresh`` recomputes it: do so after a change
before the dense stage). Then ``dense.dense_fit`` runs on that start exactly as ``fit_head`` calls it, and the
same columns as ``bench_fit.py`` are printed (its ``evaluate``): median, p95, frac, dense-stage wall/CPU s,
flip, self-x, nodata, rough, plus the vertices backed off. ``--set`` overrides a module constant of ``dense``
(e.g. ``--set STIFFNESS=3,1,0.3,0.1,0.03``); ``--against`` runs another version of dense.py (e.g. from
``git show REV:workbench/core/fitting/dense.py``) right after ours on each scan, so both are timed under the
same load; ``--repeat`` keeps the fastest of N runs. Scans as in bench_fit.py: Lee Perry-Smith (automatic,
unit unstated), rvcg humface (automatic and with its 7 landmarks), rvcg dummyhead (automatic), the synthetic
scan with 14 landmarks, and automatic in metres and a random pose.
"""
from __future__ import annotations

import argparse
import csv
import pickle
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
from bench_fit import RVCG7, SCANS, evaluate, timed

from workbench.core.fitting import dense, fit_head
from workbench.core.fitting.predict import reference_landmarks
from workbench.core.fitting.surface import Surface
from workbench.core.geometry.mesh import Mesh
from workbench.core.io.meshio import read_mesh
from workbench.core.reference.heads import load_reference

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))   # tests/fitting_synth.py
from fitting_synth import GIVEN, face_scan, random_pose, smooth_warp, truth_landmarks  # noqa: E402

CACHE = Path(tempfile.gettempdir()) / "headshop-dense-cache"


def cases(ref):
    """(name, scan, landmarks or None, scale_known) as bench_fit.py runs them."""
    out = []
    if SCANS.is_dir():
        for name, rel, lm in (("lps", "lee-perry-smith/LeePerrySmith_decoded.obj", None),
                              ("humface", "rvcg/humface.obj", None), ("humface+7", "rvcg/humface.obj", "7"),
                              ("dummyhead", "rvcg/dummyhead.obj", None)):
            out.append((name, lambda rel=rel, lm=lm: _real(rel, lm)))
    out.append(("synthetic", lambda: _synthetic(ref)))
    out.append(("synth-auto", lambda: _synthetic(ref, posed=True)))
    return out


def _real(rel, lm):
    scan, rep = read_mesh(SCANS / rel)
    landmarks = None
    if lm == "7":
        rows = list(csv.DictReader(open(SCANS / rel.replace(".obj", "_landmarks.csv"))))
        landmarks = {n: np.array([float(r[a]) for a in "xyz"]) * rep.scale_to_mm for n, r in zip(RVCG7, rows)}
    return scan, landmarks, not rep.arbitrary


def _synthetic(ref, posed=False):
    truth_pos, skin = truth_landmarks(ref, smooth_warp(ref, seed=0))
    scan = face_scan(skin, seed=0)
    if posed:   # automatic, in metres, random pose (as bench_fit.py)
        return random_pose(scan, seed=2, scale=0.001)[0], None, False
    return scan, {n: truth_pos[n] for n in GIVEN}, True


def start_of(ref, name, make, refresh=False) -> dict:
    """What fit_head hands the dense stage (working frame), cached."""
    path = CACHE / f"{name}.pkl"
    if path.is_file() and not refresh:
        return pickle.loads(path.read_bytes())
    scan, landmarks, scale_known = make()
    r = fit_head(scan, ref, landmarks=landmarks, scale_known=scale_known, dense=False)
    names, _, _ = reference_landmarks(ref)
    given = [n for n in names if landmarks and n in landmarks]
    fixed = np.array([names.index(n) for n in given], int)
    st = {"skin": r.head.skin.vertices / r.working_to_final, "scan_v": r.working_scan.vertices,
          "scan_f": r.working_scan.faces, "initial": r.initial_skin, "unit": r.working_to_final,
          "fixed": fixed, "pin_t": r.landmarks.positions[fixed]}
    CACHE.mkdir(exist_ok=True)
    path.write_bytes(pickle.dumps(st))
    return st


def load_variant(path: str):
    """Another version of dense.py (e.g. ``git show HEAD:workbench/core/fitting/dense.py > /tmp/old.py``), to time
    and compare against in the same run."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("workbench.core.fitting._dense_variant", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod                       # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


def run(ref, name, st, module=dense, label="", repeat=1) -> dict:
    scan = Mesh(st["scan_v"], st["scan_f"])
    surface = Surface(scan)
    skin = ref.skin.with_vertices(st["skin"])
    pins = (ref.skin_landmarks.points.subset(st["fixed"]), st["pin_t"])
    runs = [timed(lambda: module.dense_fit(skin, surface, reference=ref.skin, pins=pins)) for _ in range(repeat)]
    r, wall, cpu = runs[0][0], min(w for _, w, _ in runs), min(c for _, _, c in runs)
    res = SimpleNamespace(working_to_final=st["unit"], working_scan=scan, initial_skin=st["initial"])
    s2 = Surface(scan)
    pts, faces = s2.sample(20000, seed=5)
    s = evaluate(ref, res, r.vertices, (pts, s2.normals[faces]))
    print(f"{name + label:14s} {s['median_mm']:7.3f} {s['p95_mm']:7.3f} {s['fraction']:5.2f} {wall:6.2f} {cpu:6.2f} "
          f"{s['flipped']:4d} {s['self_x']:6d} {s['nodata_max_mm']:7.2f} {s['nodata_rough_mm']:6.2f} "
          f"{int(r.backed_off.sum()):5d}", flush=True)
    return {"summary": s, "wall": wall, "result": r}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--refresh", action="store_true", help="recompute the cached starts")
    ap.add_argument("--only", nargs="*", default=None,
                    help="case names (lps humface humface+7 dummyhead synthetic synth-auto)")
    ap.add_argument("--set", nargs="*", default=[], help="CONST=VALUE overrides of dense's module constants")
    ap.add_argument("--against", default=None, help="another dense.py, run after ours on each scan ('/old')")
    ap.add_argument("--repeat", type=int, default=1, help="runs per scan (times: the fastest)")
    args = ap.parse_args()
    for kv in args.set:
        k, v = kv.split("=", 1)
        val = tuple(float(x) for x in v.split(",")) if "," in v else float(v)
        old = getattr(dense, k)
        if isinstance(old, tuple) and not isinstance(val, tuple):
            val = (val,)
        if isinstance(old, int) or (isinstance(old, tuple) and all(isinstance(o, int) for o in old)):
            val = tuple(int(x) for x in val) if isinstance(val, tuple) else int(val)
        setattr(dense, k, val)
        print(f"dense.{k} = {val!r}")
    other = load_variant(args.against) if args.against else None
    ref = load_reference()
    print(f"{'scan':14s} {'median':>7s} {'p95':>7s} {'frac':>5s} {'wall':>6s} {'cpu':>6s} {'flip':>4s} "
          f"{'self-x':>6s} {'nodata':>7s} {'rough':>6s} {'off':>5s}")
    for name, make in cases(ref):
        if args.only and name not in args.only:
            continue
        st = start_of(ref, name, make, args.refresh)
        run(ref, name, st, repeat=args.repeat)
        if other is not None:
            run(ref, name, st, other, "/old", args.repeat)


if __name__ == "__main__":
    t = time.perf_counter()
    main()
    print(f"total {time.perf_counter() - t:.1f} s")
