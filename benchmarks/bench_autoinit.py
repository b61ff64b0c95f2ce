"""Automatic initialisation (no landmarks): landmark errors against known truth, and time, per scan and pose.

    .venv/bin/python benchmarks/bench_autoinit.py [--poses 4] [--no-fit]

Per scan (rvcg humface and dummyhead with their 7 landmark files: ex r/l, en r/l, prn, ch r/l; a synthetic scan
made from the reference head, truth known) and per pose (as stored in mm, then random rotations and shifts in
mm, cm and m with the unit unknown to the search), the distance (mm, the scan's own size) of each proposed
landmark from the truth, and the wall time of the pose search + landmark proposal. Baseline in the same run:
the previous automatic pose (batched ICP, 4 affine refinements ranked by face evidence, landmarks through the
affine and snapped), which is still what ``align_scan`` does without ``reference_landmarks``. Lee Perry-Smith
(no truth) reports its scores only. Finally one whole automatic ``fit_head`` of a ~120k-triangle scan.
"""
from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from workbench.core.fitting import fit as fitmod
from workbench.core.fitting.align import align_scan
from workbench.core.fitting.predict import SNAP_MM, reference_landmarks, snap
from workbench.core.fitting.regions import propose_landmarks
from workbench.core.fitting.surface import Surface
from workbench.core.geometry import similarity as sim
from workbench.core.geometry.mesh import Mesh
from workbench.core.io.meshio import read_mesh
from workbench.core.reference.heads import load_reference

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))   # tests/fitting_synth.py
from fitting_synth import face_scan, smooth_warp, truth_landmarks  # noqa: E402

SCANS = Path(__file__).resolve().parents[2] / "shared" / "data" / "scans"
RVCG7 = ["ex_r", "en_r", "en_l", "ex_l", "prn", "ch_r", "ch_l"]
UNITS = {"mm": 1.0, "cm": 0.1, "m": 0.001}


class Method:
    """The new initialisation or the previous one (baseline), both through the same reference and evidence."""

    def __init__(self, ref, new: bool):
        self.ref, self.new = ref, new
        self.surface = Surface(ref.skin)
        self.mask = fitmod.face_mask(ref)
        self.names, self.pos, self.normals = reference_landmarks(ref)
        self.face = np.array([n.split("_")[0] in fitmod.FACE_LANDMARKS for n in self.names])

    def __call__(self, scan: Mesh, unit_known: bool):
        surf = Surface(fitmod._check_scan(scan), orient=True)

        def evidence(affine):
            inv = np.linalg.inv(affine)
            moved, moved_n = fitmod._through(inv, self.pos[self.face], self.normals[self.face])
            return float(snap(moved, moved_n, surf, SNAP_MM * sim.scale_of(inv))[1].mean())

        lms = dict(zip(self.names, self.pos)) if self.new else None
        a = align_scan(surf, self.surface, self.mask, unit_mm=1.0 if unit_known else None, landmarks=evidence,
                       reference_landmarks=lms)
        snap_mm = SNAP_MM / a.scale
        if self.new:
            pos, ok, _, conf = propose_landmarks(a, a.affine, self.names, self.pos, self.normals, surf, snap_mm)
        else:
            moved, moved_n = fitmod._through(np.linalg.inv(a.affine), self.pos, self.normals)
            pos, ok, _, conf = snap(moved, moved_n, surf, snap_mm)
        return dict(zip(self.names, pos)), dict(zip(self.names, conf)), a


def poses(count: int, seed: int = 0):
    """(label, 4×4 scan → posed scan, unit name): as stored, then random rotations in mm, cm, m."""
    yield "as stored, mm", np.eye(4), "mm", True
    names = list(UNITS)
    for k in range(count):
        unit = names[k % 3]
        m = np.eye(4)
        m[:3, :3] = Rotation.random(random_state=seed + k).as_matrix() * UNITS[unit]
        m[:3, 3] = np.random.default_rng(seed + k).normal(0, 300, 3) * UNITS[unit]
        yield f"random {k + 1}, {unit}", m, unit, False


def cases(ref):
    """(name, scan mesh in mm, truth name → (3,) mm or None, unit stated)."""
    for stem in ("humface", "dummyhead"):
        path = SCANS / "rvcg" / f"{stem}.obj"
        if path.exists():
            scan, _ = read_mesh(path)
            rows = list(csv.DictReader(open(path.with_name(f"{stem}_landmarks.csv"))))
            truth = {n: np.array([float(r[a]) for a in "xyz"]) for n, r in zip(RVCG7, rows)}
            yield f"rvcg {stem}", scan, truth, True
    truth, skin = truth_landmarks(ref, smooth_warp(ref, seed=3))
    yield "synthetic", face_scan(skin, seed=3), {n: truth[n] for n in RVCG7}, True
    lps = SCANS / "lee-perry-smith" / "LeePerrySmith_decoded.obj"
    if lps.exists():                                   # units unstated: the size is always searched
        yield "lee-perry-smith", read_mesh(lps)[0], None, False


def run(method, scan, m, unit_known, truth):
    posed = Mesh(sim.apply(m, scan.vertices), scan.faces)
    t0, c0 = time.perf_counter(), time.process_time()
    pos, conf, a = method(posed, unit_known)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    if truth is None:
        return None, (wall, cpu), a, conf
    back = np.linalg.inv(m)
    err = np.array([np.linalg.norm(sim.apply(back, pos[n][None])[0] - truth[n]) for n in RVCG7])
    return err, (wall, cpu), a, conf


def picture(method, path: Path, size: int = 560) -> Path:
    """Front and side views of each scan moved into the standard frame by its automatic pose: the proposed
    face landmarks as spheres coloured by confidence (red 0 → green 1), the truth as small black dots."""
    import imageio.v3 as iio
    import pyvista as pv

    from workbench.render.pictures import offscreen_plotter, snapshot
    from workbench.render.scene import polydata
    from workbench.render.views import frame_camera

    rows = []
    for name, scan, truth, stated in cases(method.ref):
        if name == "synthetic":
            continue
        pos, conf, a = method(scan, stated)
        m = a.scan_to_std
        shown = [n for n in method.names if n.split("_")[0] in fitmod.FACE_LANDMARKS]
        p = sim.apply(m, np.array([pos[n] for n in shown]))
        c = np.array([conf[n] for n in shown])
        colours = np.column_stack([1 - c, c, np.zeros_like(c)])
        panels = []
        for view in ("front", "right", "three-quarter"):
            plotter = offscreen_plotter((size, size))
            plotter.add_mesh(polydata(sim.apply(m, scan.vertices), scan.faces), color="tan", smooth_shading=True)
            plotter.add_mesh(pv.PolyData(p), scalars=colours, rgb=True, point_size=14,
                             render_points_as_spheres=True)
            if truth is not None:
                plotter.add_mesh(pv.PolyData(sim.apply(m, np.array(list(truth.values())))), color="black",
                                 point_size=7, render_points_as_spheres=True)
            frame_camera(plotter, p, view, margin=1.5)
            panels.append(snapshot(plotter))
            plotter.close()
        rows.append(np.hstack(panels))
    iio.imwrite(path, np.vstack(rows))
    return path


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--poses", type=int, default=4, help="random poses per scan besides the stored one")
    ap.add_argument("--no-fit", action="store_true", help="skip the whole automatic fit of the dense scan")
    ap.add_argument("--picture", type=Path, help="only render the automatic landmarks on the real scans (PNG)")
    args = ap.parse_args()
    ref = load_reference()
    new, old = Method(ref, True), Method(ref, False)
    if args.picture:
        print(picture(new, args.picture))
        return
    print("landmark error (mm) against truth:", " ".join(f"{n:>5s}" for n in RVCG7), "  max  wall s  CPU s")
    summary: dict = {}
    for name, scan, truth, stated in cases(ref):
        for label, m, _unit, known in poses(args.poses):
            for tag, method in (("new", new), ("previous", old)):
                err, (wall, cpu), a, conf = run(method, scan, m, known and stated, truth)
                summary.setdefault((name, tag), []).append((err, wall, cpu))
                head = f"{name:16s} {label:18s} {tag:8s}"
                if err is None:
                    print(f"{head} (no truth) evidence {a.face_evidence:.2f}, profile {a.profile_mm:.2f} mm, "
                          f"pose median {a.median_mm:.2f} (final {a.final_median_mm:.2f}) mm {wall:6.2f} {cpu:6.2f}")
                else:
                    extra = ("  conf " + " ".join(f"{conf[n]:.2f}" for n in RVCG7)) if tag == "new" else ""
                    print(f"{head} " + " ".join(f"{e:5.1f}" for e in err)
                          + f" {err.max():5.1f} {wall:7.2f} {cpu:6.2f}{extra}")
    print("\nsummary over poses: median / max landmark error (mm) at eyes (ex, en), nose (prn), mouth (ch); "
          "median wall s, CPU s")
    for (name, tag), rows in summary.items():
        walls, cpus = np.median([r[1] for r in rows]), np.median([r[2] for r in rows])
        if rows[0][0] is None:
            print(f"{name:16s} {tag:8s} (no truth) {walls:6.2f} {cpus:6.2f}")
            continue
        e = np.array([r[0] for r in rows])
        parts = {"eyes": e[:, :4], "nose": e[:, 4], "mouth": e[:, 5:]}
        print(f"{name:16s} {tag:8s} " + "  ".join(f"{k} {np.median(v):4.1f}/{v.max():4.1f}" for k, v in parts.items())
              + f"  {walls:6.2f} {cpus:6.2f}")
    if not args.no_fit:
        truth, skin = truth_landmarks(ref, smooth_warp(ref, seed=3))
        dense = face_scan(skin, seed=3, subdivide=2)
        turn = np.eye(4)
        turn[:3, :3] = Rotation.random(random_state=7).as_matrix()
        posed = Mesh(sim.apply(turn, dense.vertices), dense.faces)          # mm, turned

        t0, c0 = time.perf_counter(), time.process_time()
        result = fitmod.fit_head(posed, ref)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        stages = ", ".join(f"{k} {v:.2f}" for k, v in result.timings.items())
        print(f"\nwhole automatic fit_head of a {dense.n_faces}-triangle scan: {wall:.2f} s wall, {cpu:.2f} s CPU "
              f"(wall s per stage: {stages})")


if __name__ == "__main__":
    main()
