"""Partial faces fitted automatically: SIMPOP masks and the real scans cut under the nose, at the upper lip, at the
brows, to one side and at the midline, each in random poses.

    .venv/bin/python benchmarks/bench_partial.py [--faces 10] [--poses 2] [--kinds under_nose,brows,...]
        [--first 1] [--skip simpop,real]

Crops are made here, in code, from the shared scans (``crops`` below; nothing is copied into the project). The
SIMPOP masks are upright in their own frame (y up, z forward, x the subject's left), so a crop is a plane through
the truth landmarks of that face: the landmarks of the reference fitted to MeshMonk's template with its five
landmarks made symmetric, carried by vertex numbering (bench_correspondence.Truth). The rvcg scans' truth is
their human-placed landmarks (ex, en, prn, ch); their crop planes come from a five-landmark fit of the whole scan.
Lee Perry-Smith's whole head (unit unstated, so fitted with a free scale; cut under the nose it is a head CT's
field of view) has no landmark file: its truth and crop planes are its own automatic fit (a consistency check).

Each crop is turned by ``tests/fitting_synth.random_pose`` (seeds 0…poses-1) and fitted by ``fit_head`` without
landmarks (unit stated, mm; Lee Perry-Smith's free). Errors: distance of each truth landmark *with data* (its
truth point lies on the crop) from the fit's, mapped back by the inverse pose. *Right*: accepted and median error
under 5 mm; *refused*: a project error or a self-check that did not pass; else *wrong but accepted*. A fit is also
checked to call the truth landmarks without data mid-air.
"""
from __future__ import annotations

import argparse
import csv
import os
import sys
import time
from pathlib import Path

import numpy as np

from workbench.core.errors import InputError
from workbench.core.fitting import fit_head
from workbench.core.fitting.surface import Surface
from workbench.core.geometry import similarity as sim
from workbench.core.geometry.mesh import Mesh
from workbench.core.io.meshio import read_mesh
from workbench.core.reference.heads import load_reference

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from bench_correspondence import FIVE, RIGHT_MM, SCANS, SIMPOP, Truth  # noqa: E402
from fitting_synth import crop, random_pose, symmetrised_five  # noqa: E402

KINDS = ("under_nose", "upper_lip", "brows", "one_side", "half")
ON_CROP_MM = 1.0          # a truth landmark this close to the crop has data


def crops(lm: dict) -> dict:
    """name → ``keep`` for :func:`fitting_synth.crop` on an upright face (``lm``: name → (3,) in its frame).

    under_nose: 3 mm under subnasale (a head CT's field of view); upper_lip: through the upper lip's vermilion,
    halfway between labrale superius and stomion (no mouth fissure); brows: 12 mm above the eye corners (no
    forehead); one_side: the subject's left half and 12 mm past the midline; half: 3 mm past the midline."""
    sn, ls, sto, mid = lm["sn"][1], lm["ls"][1], lm["sto"][1], lm["prn"][0]
    brow = max(lm[n][1] for n in ("ex_r", "ex_l", "en_r", "en_l")) + 12.0
    return {"under_nose": lambda c: c[:, 1] > sn - 3.0,
            "upper_lip": lambda c: c[:, 1] > 0.5 * (ls + sto),
            "brows": lambda c: c[:, 1] < brow,
            "one_side": lambda c: c[:, 0] > mid - 12.0,
            "half": lambda c: c[:, 0] > mid - 3.0}


class Tally:
    """right / refused / wrong-but-accepted of one crop kind; errors at the truth landmarks with data."""

    def __init__(self, label: str):
        self.label, self.right, self.refused, self.wrong = label, 0, 0, 0
        self.errors: list = []
        self.coverage: list = []
        self.mid_air_missed = 0            # truth landmarks without data that the fit did not call mid-air
        self.reasons: list = []

    def add(self, result, message: str, err: np.ndarray | None) -> str:
        if message:
            self.refused += 1
            self.reasons.append(message)
            was = "" if err is None else f" (median {np.median(err):.1f} mm)"
            return f"refused{was}: {message[:160]}"
        assert err is not None
        self.coverage.append(result.confidence.coverage)
        if np.median(err) < RIGHT_MM:
            self.right += 1
            self.errors.append(err)
            return f"right (median {np.median(err):.2f} mm, coverage {result.confidence.coverage:.0%})"
        self.wrong += 1
        return f"WRONG (median {np.median(err):.0f} mm)"

    def row(self) -> str:
        e = np.concatenate(self.errors) if self.errors else np.array([np.nan])
        cov = np.median(self.coverage) if self.coverage else np.nan
        return (f"| {self.label} | {self.right} | {self.refused} | {self.wrong} | {np.median(e):.2f} | "
                f"{np.percentile(e, 90):.2f} | {100 * cov:.0f} % | {self.mid_air_missed} |")


def fit_crop(part: Mesh, names: list, truth: np.ndarray, reference, seed: int, tally: Tally, *,
             scale_known: bool = True) -> str:
    """Fit ``part`` (upright) in random pose ``seed``; errors at the truth landmarks (N, 3) lying on it."""
    has = Surface(part).closest(truth)[2] <= ON_CROP_MM
    posed, m = random_pose(part, seed=seed)
    t, c = time.perf_counter(), time.process_time()
    r, msg = None, ""
    try:
        r = fit_head(posed, reference, scale_known=scale_known)
        msg = "" if r.confidence.passed else r.confidence.message()
    except InputError as e:
        msg = str(e)
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    err = None
    if r is not None:
        std = r.head.skin_landmark_positions()
        got = sim.apply(np.linalg.inv(m) @ r.head.standard_to_scan, np.array([std[n] for n in names]))
        every = np.linalg.norm(got - truth, axis=1)
        err = every[has]
        if not msg:
            status = r.head.landmark_status
            missed = [f"{n} {e:.1f} mm" for n, h, e in zip(names, has, every) if not h and status.get(n) != "mid-air"]
            tally.mid_air_missed += len(missed)
    note = f"; without data but not called mid-air: {', '.join(missed)}" if r is not None and not msg and missed else ""
    return tally.add(r, msg, err) + f"; {has.sum()} of {len(names)} with data, {wall:.1f} s wall, {cpu:.1f} s CPU" \
        + note


def simpop(reference, faces: range, poses: int, kinds: list, tallies: dict) -> None:
    template, _ = read_mesh(SIMPOP / "Template.ply")
    five = symmetrised_five(template, np.loadtxt(SIMPOP / "TemplateLandmarks.csv", delimiter=","))
    truth = Truth(reference, template, five)
    for i in faces:
        face, _ = read_mesh(SIMPOP / f"SIMPOP_{i:02d}.ply")
        pts = truth.on(face)
        keep = crops(dict(zip(truth.names, pts)))
        for kind in kinds:
            for seed in range(poses):
                verdict = fit_crop(crop(face, keep[kind]), truth.names, pts, reference, seed,
                                   tallies.setdefault(f"SIMPOP, {kind}", Tally(f"SIMPOP, {kind}")))
                print(f"SIMPOP_{i:02d} {kind} pose {seed}: {verdict}", flush=True)


def real(reference, poses: int, kinds: list, tallies: dict) -> None:
    """The rvcg scans (truth: their human-placed landmarks; crop planes from a fit with five of them) and Lee
    Perry-Smith's head (unit unstated; truth and crop planes: its own automatic fit, so a consistency check)."""
    cases = [(SCANS / "rvcg" / f"{stem}.obj", SCANS / "rvcg" / f"{stem}_landmarks.csv")
             for stem in ("humface", "dummyhead")]
    cases.append((SCANS / "lee-perry-smith" / "LeePerrySmith_decoded.obj", None))
    for path, lm_csv in cases:
        if not path.exists():
            continue
        scan, rep = read_mesh(path, units="auto")
        known = not rep.arbitrary
        if lm_csv is not None:
            true = {r["name"]: np.array([float(r[a]) for a in "xyz"]) * rep.scale_to_mm
                    for r in csv.DictReader(open(lm_csv))}
            full = fit_head(scan, reference, landmarks={n: true[n] for n in FIVE}, scale_known=known)
        else:
            full = fit_head(scan, reference, scale_known=known)
            std = full.head.skin_landmark_positions()
            on = [n for n, st in full.head.landmark_status.items() if st in ("placed", "refined")]
            true = {n: sim.apply(full.head.standard_to_scan, np.asarray(std[n])[None])[0] for n in on}
        up = np.linalg.inv(full.head.standard_to_scan)            # the scan's frame → the fit's upright one
        keep = crops(full.head.skin_landmark_positions())
        names = list(true)
        for kind in kinds:
            part = crop(scan, lambda c, k=keep[kind]: k(sim.apply(up, c)))
            label = f"real scans, {kind}"
            for seed in range(poses):
                verdict = fit_crop(part, names, np.array([true[n] for n in names]), reference, seed,
                                   tallies.setdefault(label, Tally(label)), scale_known=known)
                print(f"{path.stem} {kind} pose {seed}: {verdict}", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--faces", type=int, default=10, help="the last SIMPOP face")
    ap.add_argument("--first", type=int, default=1)
    ap.add_argument("--poses", type=int, default=2)
    ap.add_argument("--kinds", default=",".join(KINDS))
    ap.add_argument("--skip", default="", help="comma list of parts to skip: simpop, real")
    args = ap.parse_args()
    if not SIMPOP.exists():
        print(f"no data at {SIMPOP}: nothing to measure")
        return
    kinds = [k for k in args.kinds.split(",") if k]
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}, "
          f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}")
    reference = load_reference()
    skip = set(args.skip.split(","))
    tallies: dict = {}
    if "simpop" not in skip:
        simpop(reference, range(args.first, args.faces + 1), args.poses, kinds, tallies)
    if "real" not in skip:
        real(reference, args.poses, kinds, tallies)
    print(f"\nPartial faces, automatic ({time.strftime('%H:%M UTC', time.gmtime())}, load "
          f"{os.getloadavg()[0]:.1f}); errors (mm) at the truth landmarks with data, over the right fits; right = "
          f"accepted, median < {RIGHT_MM:.0f} mm")
    print("| crop | right | refused | wrong, accepted | median mm | p90 mm | coverage (median) | "
          "no-data landmarks not mid-air |")
    print("|---|---|---|---|---|---|---|---|")
    for t in tallies.values():
        print(t.row())
    for t in tallies.values():
        for msg in sorted(set(m[:200] for m in t.reasons))[:2]:
            print(f"{t.label} refusal: {msg}")


if __name__ == "__main__":
    main()
