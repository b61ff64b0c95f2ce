"""Predicted landmarks against human-placed ones: each scan fitted with one group of its landmarks left out.

    python tools/landmark_accuracy.py [--reference HEAD ...] [--scans DIR] [--json OUT]

For every scan with human landmarks (the rvcg humface and dummyhead scans: ex, en, prn, ch placed by hand; the
MeshMonk SIMPOP template: en, prn, ch), each landmark group (en_r+en_l, ex_r+ex_l, prn, ch_r+ch_l) is left out
in turn, the scan is fitted with ``headshop fit`` from the others, and the fitted head's landmarks of that group
are compared with the human ones (Euclidean distance, mm). Run it with the old and the new reference to see what
a change of the landmark rules or of the reference does (docs/landmarks.md).
"""
from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data" / "scans"
GROUPS = {"en": ("en_r", "en_l"), "ex": ("ex_r", "ex_l"), "prn": ("prn",), "ch": ("ch_r", "ch_l")}
SIMPOP_NAMES = ("en_r", "en_l", "prn", "ch_r", "ch_l")     # TemplateLandmarks.csv rows (its README)


def scans(shared: Path) -> list[tuple[str, Path, dict]]:
    """(name, mesh, {landmark: (3,) mm}) of every scan with human landmarks."""
    out = []
    for name in ("humface", "dummyhead"):
        with open(shared / "rvcg" / f"{name}_landmarks.csv", newline="") as fh:
            rows = list(csv.DictReader(fh))
        out.append((name, shared / "rvcg" / f"{name}.obj",
                    {r["name"]: np.array([float(r[k]) for k in "xyz"]) for r in rows}))
    pts = np.loadtxt(shared / "meshmonk-simpop" / "TemplateLandmarks.csv", delimiter=",")
    out.append(("simpop-template", shared / "meshmonk-simpop" / "Template.ply", dict(zip(SIMPOP_NAMES, pts))))
    return out


def fit_landmarks(scan: Path, given: dict, reference: Path, work: Path) -> dict:
    """The fitted head's skin landmarks (scan frame, mm) from a fit given ``given``."""
    lm_in, lm_out, head = work / "given.csv", work / "fitted.csv", work / "fit.head"
    with open(lm_in, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["name", "layer", "x", "y", "z"])
        for n, p in given.items():
            w.writerow([n, "skin", *(f"{c:.6f}" for c in p)])
    subprocess.run([sys.executable, "-m", "workbench.cli", "fit", str(scan), "--landmarks", str(lm_in),
                    "--reference", str(reference), "-o", str(head), "--export-landmarks", str(lm_out),
                    "--units", "mm", "--accept-low-confidence", "--quiet"], check=True, cwd=ROOT,
                   capture_output=True)
    with open(lm_out, newline="") as fh:
        return {r["name"]: np.array([float(r[k]) for k in "xyz"]) for r in csv.DictReader(fh)
                if r["layer"] == "skin"}


def errors(reference: Path, shared: Path) -> list[dict]:
    rows = []
    for name, mesh, human in scans(shared):
        for members in GROUPS.values():
            if not all(m in human for m in members):
                continue
            given = {n: p for n, p in human.items() if n not in members}
            with tempfile.TemporaryDirectory() as tmp:
                fitted = fit_landmarks(mesh, given, reference, Path(tmp))
            for m in members:
                rows.append({"scan": name, "landmark": m, "given": sorted(given),
                             "error_mm": float(np.linalg.norm(fitted[m] - human[m]))})
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reference", type=Path, action="append",
                    help="head(s) to fit (default: the bundled female reference); repeat to compare")
    ap.add_argument("--scans", type=Path, default=SHARED)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    refs = args.reference or [ROOT / "resources" / "reference" / "reference_f.head"]
    table = {str(r): errors(r, args.scans) for r in refs}
    keys = [(row["scan"], row["landmark"]) for row in next(iter(table.values()))]
    print("| scan | landmark | " + " | ".join(Path(r).parent.name + "/" + Path(r).name for r in refs) + " |")
    print("|---|---|" + "---|" * len(refs))
    for i, (scan, lm) in enumerate(keys):
        print(f"| {scan} | {lm} | " + " | ".join(f"{table[str(r)][i]['error_mm']:.1f}" for r in refs) + " |")
    for r in refs:
        e = np.array([row["error_mm"] for row in table[str(r)]])
        print(f"{r}: mean {e.mean():.2f} mm, median {np.median(e):.2f} mm, max {e.max():.2f} mm over {len(e)}")
    if args.json:
        args.json.write_text(json.dumps(table, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
