"""Calibrate the fit's self-check (core/fitting/confidence.py) on fits that are known right or wrong.

    .venv/bin/python benchmarks/calibrate_confidence.py [--faces 30] [--poses 2] [--out cal.jsonl]

Cases: the MeshMonk SIMPOP face masks (../shared/data/scans/meshmonk-simpop) upright and in random poses, fitted
automatically; truth = the landmarks of a fit to the template with its five landmarks, carried to each face by
vertex numbering (closest template triangle and barycentric coordinates). The real scans (Lee Perry-Smith, rvcg
humface and dummyhead; truth: the rvcg landmark files), synthetic scans from the reference (truth: the warp) and
crops of both (under the nose, at the brows, one side). One JSON line per fit: the case, right/wrong (median
error of the face landmarks on the scan > 5 mm is wrong), refused or not, and every check's value and score.
"""
from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

import numpy as np

from workbench.core.errors import InputError
from workbench.core.fitting import fit_head
from workbench.core.fitting.confidence import is_face_landmark
from workbench.core.fitting.surface import Surface
from workbench.core.geometry.mesh import Mesh
from workbench.core.io.meshio import read_mesh
from workbench.core.reference.heads import load_reference

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))   # tests/fitting_synth.py
from fitting_synth import crop, face_crops, face_scan, random_pose, smooth_warp, truth_landmarks  # noqa: E402

SCANS = Path(__file__).resolve().parents[2] / "shared" / "data" / "scans"
SIMPOP = SCANS / "meshmonk-simpop"
TEMPLATE_NAMES = ("en_r", "en_l", "prn", "ch_r", "ch_l")
WRONG_MM = 5.0
SAVE: Path | None = None


def in_scan(result, names):
    pos = result.head.skin_landmark_positions()
    s = result.head.standard_to_scan
    return {n: pos[n] @ s[:3, :3].T + s[:3, 3] for n in names}


def record(out, case: str, scan: Mesh, ref, truth: dict, *, scale_known=True, landmarks=None):
    t0 = time.perf_counter()
    row = {"case": case}
    try:
        result = fit_head(scan, ref, landmarks=landmarks, scale_known=scale_known)
    except InputError as exc:
        row.update(refused=True, reason=str(exc)[:200], seconds=time.perf_counter() - t0)
        print(json.dumps(row), file=out, flush=True)
        print(case, "refused", str(exc)[:90])
        return None
    fitted = in_scan(result, truth)
    scale = np.cbrt(abs(np.linalg.det(result.head.standard_to_scan[:3, :3])))
    err = {n: float(np.linalg.norm(fitted[n] - truth[n]) / scale) for n in truth}
    med = float(np.median(list(err.values()))) if err else float("nan")
    c = result.confidence
    row.update(refused=False, median_err=med, max_err=float(max(err.values(), default=np.nan)),
               wrong=bool(med > WRONG_MM) if err else None,
               score=c.score, coverage=c.coverage, mid_air=len(c.mid_air), seconds=time.perf_counter() - t0,
               checks={k.name: [k.value, k.score] for k in c.checks})
    print(json.dumps(row), file=out, flush=True)
    if SAVE is not None:        # the fitted head's skin and the scan, to try other checks without refitting
        h = result.head
        np.savez_compressed(SAVE / (case.replace("/", "__") + ".npz"), skin=h.skin.vertices,
                            scan_v=result.scan_standard.vertices, scan_f=result.scan_standard.faces,
                            status=np.array([h.landmark_status[n] for n in ref.skin_landmarks.names]),
                            landmarks=np.array([h.skin_landmark_positions()[n] for n in ref.skin_landmarks.names]),
                            truth_err=med)
    print(f"{case:32s} err {med:6.1f} conf {c.score:.2f} " + " ".join(f"{k.name}={k.value:.3g}" for k in c.checks))
    return result


def template_truth(ref):
    """Template landmarks (face, on the mask) as triangle + barycentric on the template."""
    tpl, _ = read_mesh(SIMPOP / "Template.ply", units="mm")
    rows = np.loadtxt(SIMPOP / "TemplateLandmarks.csv", delimiter=",")
    fit = fit_head(tpl, ref, landmarks=dict(zip(TEMPLATE_NAMES, rows)))
    pos = in_scan(fit, [n for n in fit.head.skin_landmark_positions() if is_face_landmark(n)])
    surf = Surface(tpl)
    names = list(pos)
    _, tri, dist = surf.closest(np.array([pos[n] for n in names]))
    pts = np.array([pos[n] for n in names])
    bary = surf.barycentric(tri, pts)
    keep = dist < 1.0
    return tpl, [(n, t, b) for n, t, b, k in zip(names, tri, bary, keep) if k]


def carried(face: Mesh, tpl_lm) -> dict:
    return {n: (face.vertices[face.faces[t]] * b[:, None]).sum(0) for n, t, b in tpl_lm}


def posed(mesh, truth, seed):
    m2, m = random_pose(mesh, seed=seed)
    return m2, {n: p @ m[:3, :3].T + m[:3, 3] for n, p in truth.items()}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--faces", type=int, default=30)
    ap.add_argument("--first", type=int, default=1, help="the first SIMPOP face (1-30)")
    ap.add_argument("--poses", type=int, default=2)
    ap.add_argument("--skip", default="", help="comma list of groups to skip: simpop,upright,real,synthetic")
    ap.add_argument("--out", default="calibration.jsonl")
    ap.add_argument("--save", help="folder for one .npz per fit (fitted skin, landmarks, scan)")
    args = ap.parse_args()
    global SAVE
    SAVE = Path(args.save) if args.save else None
    skip = set(args.skip.split(","))
    ref = load_reference("f")
    with open(args.out, "a") as out:
        if "synthetic" not in skip:
            for seed in range(3):
                truth, skin = truth_landmarks(ref, smooth_warp(ref, seed=seed))
                scan = face_scan(skin, seed=seed)
                face = {n: p for n, p in truth.items() if is_face_landmark(n)}
                s2, t2 = posed(scan, face, 100 + seed)
                record(out, f"synthetic{seed}/pose", s2, ref, t2)
                for name, keep in face_crops(truth).items():
                    c = crop(scan, keep)
                    on = Surface(c).closest(np.array(list(face.values())))[2] < 1.0
                    record(out, f"synthetic{seed}/{name}", c, ref, {n: p for (n, p), o in zip(face.items(), on) if o})
        if "real" not in skip:
            for rel in ("rvcg/humface.obj", "rvcg/dummyhead.obj", "lee-perry-smith/LeePerrySmith_decoded.obj"):
                path = SCANS / rel
                scan, rep = read_mesh(path, units="auto")
                csv_path = path.with_name(path.stem + "_landmarks.csv")
                truth = {}
                if csv_path.is_file():
                    truth = {r["name"]: np.array([float(r[a]) for a in "xyz"]) * rep.scale_to_mm
                             for r in csv.DictReader(open(csv_path))}
                res = record(out, f"{path.stem}/auto", scan, ref, truth, scale_known=not rep.arbitrary)
                if res is None:
                    continue
                std = {n: p for n, p in res.head.skin_landmark_positions().items()}
                for name, keep in face_crops(std, res.head.standard_to_scan).items():
                    c = crop(scan, keep)
                    on = Surface(c).closest(np.array(list(truth.values())))[2] < 1.0 if truth else []
                    record(out, f"{path.stem}/{name}", c, ref,
                           {n: p for (n, p), o in zip(truth.items(), on) if o}, scale_known=not rep.arbitrary)
        tpl, tpl_lm = template_truth(ref)
        for k in range(args.first, args.first + args.faces):
            face, _ = read_mesh(SIMPOP / f"SIMPOP_{k:02d}.ply", units="mm")
            truth = carried(face, tpl_lm)
            if "upright" not in skip:
                record(out, f"SIMPOP_{k:02d}/upright", face, ref, truth)
            if "simpop" not in skip:
                for p in range(args.poses):
                    s2, t2 = posed(face, truth, 1000 * k + p)
                    record(out, f"SIMPOP_{k:02d}/pose{p}", s2, ref, t2)


if __name__ == "__main__":
    main()
