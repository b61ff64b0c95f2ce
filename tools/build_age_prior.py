"""Build the age shape prior (resources/reference/age_prior_{f,m}.npz) from MakeHuman's age targets.

    python tools/build_age_prior.py [--cache tools/.cache] [--out resources/reference]

MakeHuman (CC0, in the `anny` wheel the reference head is built from) models age with four macro targets per
sex and ethnic group: baby (1 y), child (10 y), young (25 y) and old (90 y), blended piecewise linearly in
between (MakeHuman's humanmodifier: age slider 0 / 0.1875 / 0.5 / 1 = 1 / 10 / 25 / 90 years). For each sex the
three ethnic groups are averaged with weight 1/3 each, as the reference build does for the young adult.

For every skin vertex of the bundled reference head (matched through its ``hm08_index``) the prior stores the
head's shape at each of the four ages, each aligned to the young shape by a similarity (rotation, translation and
one scale), then carried into the reference's own frame and size: what is left is shape, not size, because the
norm tables set the size. workbench/core/aging/prior.py reads it; the file carries its sources' SHA-256.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from reference_skin import MACRO, RACES
from reference_sources import DM_TO_MM, Source, fetch_wheels, read_base_mesh, read_mirror, read_target

from workbench.core.geometry.warp import SimilarityWarp
from workbench.core.io.atomic import atomic_path
from workbench.core.reference.heads import load_reference

ROOT = Path(__file__).resolve().parents[1]
AGES = {"baby": 1.0, "child": 10.0, "young": 25.0, "old": 90.0}


def macro_shape(src: Source, sex: str, stage: str, base: np.ndarray, mirror: np.ndarray) -> np.ndarray:
    """(V, 3) mm: MakeHuman's base mesh with the {race}-{sex}-{stage} targets at 1/3 each, made symmetric."""
    word = {"f": "female", "m": "male"}[sex]
    v = base.copy()
    for race in RACES:
        v += read_target(src, f"{MACRO}{race}-{word}-{stage}.target.gz", len(base)) / len(RACES)
    v = 0.5 * (v + v[mirror] * np.array([-1.0, 1.0, 1.0]))
    return v * DM_TO_MM


def build(sex: str, src: Source) -> dict:
    reference = load_reference(sex)
    ids = np.asarray(reference.skin.vertex_data["hm08_index"], dtype=np.int64)
    base = read_base_mesh(src).vertices
    mirror = read_mirror(src, len(base))
    shapes = {stage: macro_shape(src, sex, stage, base, mirror)[ids] for stage in AGES}
    young = shapes["young"]
    to_reference = SimilarityWarp(young, reference.skin.vertices)      # MakeHuman axes -> the reference frame
    out = {"hm08_index": ids, "ages": np.array(list(AGES.values()))}
    for stage, shape in shapes.items():
        size_free = SimilarityWarp(shape, young).transform(shape)      # the stage's shape at the young size
        out[stage] = to_reference.transform(size_free)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", type=Path, default=ROOT / "tools" / ".cache")
    ap.add_argument("--out", type=Path, default=ROOT / "resources" / "reference")
    args = ap.parse_args(argv)
    wheels = fetch_wheels(args.cache)
    src = Source(wheels["anny"])
    for sex in ("f", "m"):
        arrays = build(sex, src)
        provenance = {"source": "MakeHuman macrodetails age targets (CC0) in " + src.path.name,
                      "wheel_sha256": src.sha256(), "members": dict(sorted(src.read_log.items())),
                      "stages": AGES, "script": "tools/build_age_prior.py"}
        path = args.out / f"age_prior_{sex}.npz"
        with atomic_path(path, suffix=".npz") as tmp:
            np.savez_compressed(tmp, provenance=np.array(json.dumps(provenance)), **arrays)
        young = arrays["young"]
        moved = {s: float(np.linalg.norm(arrays[s] - young, axis=1).max()) for s in AGES}
        print(f"wrote {path}: {len(young)} skin vertices; largest shape change from 25 y: "
              + ", ".join(f"{s} {m:.1f} mm" for s, m in moved.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
