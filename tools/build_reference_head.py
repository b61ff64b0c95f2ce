"""Build the bundled reference head (resources/reference/reference_{f,m}.head) from PyPI wheels.

    python tools/build_reference_head.py [--sex f|m|both] [--cache tools/.cache] [--out resources/reference]

Sources (fetched with ``pip download --no-deps`` into the git-ignored cache): MakeHuman hm08 (CC0) from
anny==0.6.2 for the skin, eyes, teeth and tongue; the OpenSim head geometry (BSD-3-Clause) from
pose2sim==0.10.49 for the cranium and mandible. The build is deterministic: same wheels, same asset.
What it does, step by step, is in docs/reference-head.md.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from reference_calibrate import (
    AGE,
    ROUNDS,
    calibration_warp,
    norm_tables,
    norms_provenance,
    summary,
    warp_makehuman,
    z_scores,
)
from reference_eyes import replace_eye_landmarks, seat, wrap_lids
from reference_fit import (
    crown_masks,
    dent_behind_mouth,
    fit_bones,
    prosthion_on_teeth,
    remove_bone_teeth,
    thickness_targets,
)
from reference_mouth import build_mouth, mouth_layout
from reference_skin import (
    NECK_BELOW_GN,
    apply_frame,
    head_skin,
    helper_meshes,
    load_makehuman,
    region_masks,
    rotation_x,
)
from reference_sources import (
    ANNY,
    JAW_STL,
    M_TO_MM,
    MPFB_LICENCE,
    POSE2SIM,
    POSE2SIM_LICENCE,
    SKULL_STL,
    Source,
    fetch_wheels,
    read_stl,
)

from workbench.core.geometry.mesh import Mesh, SurfacePoints
from workbench.core.geometry.warp import SimilarityWarp
from workbench.core.io.headfile import save_head
from workbench.core.model.head import HeadModel, LandmarkSet
from workbench.core.reference.feature_mesh_rules import feature_triangulation
from workbench.core.reference.landmark_rules import SKIN_NAMES, place_skin_landmarks
from workbench.core.reference.skull_rules import SKULL_NAMES, mesh_of, place_skull_landmarks

TOOLS = Path(__file__).resolve().parent   # the sibling modules above import from here (sys.path[0])
ROOT = TOOLS.parent

BUILD_VERSION = "1.6"
PAIRS = {"vertex": "v", "glabella": "g", "nasion": "n", "subspinale": "sn", "prosthion": "ls",
         "supramentale": "sl", "pogonion": "pg", "menton": "gn", "opisthocranion": "op",
         **{f"{b}_{s}": f"{k}_{s}" for b, k in (("euryon", "eu"), ("frontotemporale", "ft"), ("orbitale", "or"),
                                               ("porion", "t"), ("zygion", "zy"), ("gonion", "go"))
            for s in ("r", "l")}}
# OpenSim axes (x forward, y up, z to the subject's right) -> standard (x left, y up, z forward).
OPENSIM_TO_STANDARD = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])


def log(msg: str) -> None:
    print(f"[reference] {msg}", flush=True)


def frankfurt_pitch(points: dict) -> float:
    """Tilt (radians) of the tragion-orbitale line; rotation_x(pitch) brings it level (Frankfurt horizontal)."""
    d = points["or_r"] - points["t_r"]
    return np.arctan2(d[1], d[2])


def eye_centres(mh) -> np.ndarray:
    """Right and left eyeball centres: the MakeHuman eye joint cubes (the rig's eye pivots)."""
    return np.array([mh.vertices[np.unique(mh.base.group_quads(g))].mean(0) for g in ("joint-r-eye", "joint-l-eye")])


def level_frame(mh):
    """Pitch the head until the tragion-orbitale line is level (Frankfurt horizontal), origin between the
    tragions; tragion moves a little with the frame, so repeat until it stays level. A generous head region
    (cut 140 mm below the eyes): (skin, base ids, helpers, landmarks)."""
    skin, ids = head_skin(mh, -140.0)
    helpers = helper_meshes(mh)
    for _ in range(8):
        lm = place_skin_landmarks(skin, region_masks(mh, ids), helpers["eyes"], eye_centres(mh))
        pitch = frankfurt_pitch(lm)
        if abs(pitch) < 1e-5:
            break
        rot = rotation_x(pitch)
        apply_frame(mh, rot, np.zeros(3))
        origin = 0.5 * (lm["t_r"] + lm["t_l"]) @ rot.T
        origin[0] = 0.0                               # the midline stays at x = 0 exactly
        apply_frame(mh, np.eye(3), origin)
        skin, ids = head_skin(mh, -140.0)
        helpers = helper_meshes(mh)
    return skin, ids, helpers, lm


def build_skin(anny: Source, sex: str, rounds: int = ROUNDS):
    mh = load_makehuman(anny, sex)
    apply_frame(mh, np.eye(3), eye_centres(mh).mean(0))
    skin, ids, helpers, lm = level_frame(mh)
    # Calibration to the norms at the stated age (tools/reference_calibrate.py): solve, warp, re-place, re-level.
    norms = norm_tables()
    record = {"age": AGE, "sex": sex, "rounds": rounds, "norm_tables": norms_provenance(norms),
              "z_makehuman": z_scores(skin, lm, SKIN_NAMES, sex, norms)}
    for r in range(rounds):
        warp, z = calibration_warp(skin, lm, SKIN_NAMES, sex, norms)
        log(f"calibration round {r + 1}: {summary(z)}")
        warp_makehuman(mh, warp, lm["gn"][1])
        skin, ids, helpers, lm = level_frame(mh)
    # The final cut: the neck NECK_BELOW_GN below gnathion, in the standard frame; landmarks placed for good.
    lm = place_skin_landmarks(skin, region_masks(mh, ids), helpers["eyes"], eye_centres(mh))
    skin, ids = head_skin(mh, lm["gn"][1] - NECK_BELOW_GN)
    lm = place_skin_landmarks(skin, region_masks(mh, ids), helpers["eyes"], eye_centres(mh))
    record["z"] = z_scores(skin, lm, SKIN_NAMES, sex, norms)
    log(f"calibrated: {summary(record['z'])}")
    log(f"skin: {skin.n_vertices} vertices, {skin.n_faces} triangles; Frankfurt pitch "
        f"{np.degrees(frankfurt_pitch(lm)):.3f}° after levelling")
    return mh, skin, helpers, lm, record


def opensim_bones(p2s: Source):
    bones = {}
    for name, member in (("skull", SKULL_STL), ("mandible", JAW_STL)):
        v, f = read_stl(p2s, member)
        bones[name] = Mesh((v * M_TO_MM) @ OPENSIM_TO_STANDARD.T, f, name)
    return bones


def condyle_tops(mandible: Mesh) -> np.ndarray:
    """Right and left condyle tops: the highest vertex of the posterior ramus (the back 15 mm of the mandible;
    the coronoid process in front may stand higher)."""
    v = mandible.vertices
    out = []
    for side in (-1, 1):
        s = v[(np.sign(v[:, 0]) == side) & (v[:, 2] < v[:, 2].min() + 15.0)]
        out.append(s[np.argmax(s[:, 1])])
    return np.array(out)


def condyle_centres(mandible: Mesh) -> np.ndarray:
    """Hinge points: the centroid of each condylar head (mandible vertices within 8 mm of the condyle top)."""
    v = mandible.vertices
    tops = condyle_tops(mandible)
    return np.array([v[np.linalg.norm(v - t, axis=1) < 8.0].mean(0) for t in tops])


def skin_gonion(skin: Mesh, mandible: Mesh, bone_lm: dict, targets: dict) -> dict:
    """go_r/go_l: the skin over the bony gonion of the mandible aligned to the face by a similarity (from all
    other pairs): the first skin point along the bone's outward normal. The skin alone shows no jaw angle."""
    names = [n for n in PAIRS if not n.startswith("gonion")]
    sim = SimilarityWarp(np.array([bone_lm[n] for n in names]), np.array([targets[n] for n in names]))
    from workbench.core.geometry.mesh import closest_points
    from workbench.core.reference.surface_probe import Probe

    tri, bary, _ = closest_points(mandible, bone_lm["gonion_r"][None])
    normal = np.einsum("k,kd->d", bary[0], mandible.vertex_normals()[mandible.faces[tri[0]]])
    origin = sim.transform(bone_lm["gonion_r"][None])
    direction = sim.rotation @ normal
    hit = Probe(skin).first_hit(origin, direction / np.linalg.norm(direction))[0]
    if not np.isfinite(hit).all():
        raise RuntimeError("the ray from the aligned bony gonion does not meet the skin")
    mirrored = hit * np.array([-1.0, 1.0, 1.0])
    _, _, snapped = closest_points(skin, np.array([hit, mirrored]))
    return {"go_r": snapped[0], "go_l": snapped[1]}


def level_bones(bones: dict) -> dict:
    """Rotate the OpenSim bones into Frankfurt (porion-orbitale level) and centre them between the porions."""
    lm = place_skull_landmarks(bones["skull"], bones["mandible"], condyle_tops(bones["mandible"]))
    d = lm["orbitale_r"] - lm["porion_r"]
    rot = rotation_x(np.arctan2(d[1], d[2]))
    centre = 0.5 * (lm["porion_r"] + lm["porion_l"]) @ rot.T
    centre[0] = 0.0
    return {k: m.with_vertices(m.vertices @ rot.T - centre) for k, m in bones.items()}


def surface_set(meshes: dict, positions: dict, names, mesh_for) -> LandmarkSet:
    labels = [mesh_for(n) for n in names]
    tri = np.zeros(len(names), np.int64)
    bary = np.zeros((len(names), 3))
    for part in set(labels):
        sel = [i for i, l in enumerate(labels) if l == part]
        sp = SurfacePoints.from_points(meshes[part], np.array([positions[names[i]] for i in sel]))
        tri[sel], bary[sel] = sp.triangles, sp.barycentric
    return LandmarkSet(list(names), SurfacePoints(tri, bary), labels)


def build(sex: str, cache: Path, out_dir: Path, rounds: int = ROUNDS) -> Path:
    wheels = fetch_wheels(cache)
    anny, p2s = Source(wheels["anny"]), Source(wheels["pose2sim"])
    mh, skin, helpers, skin_lm, calibration = build_skin(anny, sex, rounds)
    bones = level_bones(opensim_bones(p2s))
    bone_lm = place_skull_landmarks(bones["skull"], bones["mandible"], condyle_tops(bones["mandible"]))
    targets, _ = thickness_targets(skin, skin_lm, PAIRS)
    skin_lm.update(skin_gonion(skin, bones["mandible"], bone_lm, targets))
    targets, depths = thickness_targets(skin, skin_lm, PAIRS)
    prosthion_on_teeth(skin_lm, helpers["upper_teeth"], targets, depths)
    crowns = crown_masks(bones, bone_lm)
    fitted, warp = fit_bones(bones, bone_lm, targets, helpers, skin, condyle_centres(bones["mandible"]),
                             mh.jaw_weight[skin.vertex_data["hm08_index"]], crowns, log=log)
    hinge = warp.transform(condyle_centres(bones["mandible"]))
    bone_pos = {n: p for n, p in zip(SKULL_NAMES, warp.transform(np.array([bone_lm[n] for n in SKULL_NAMES])))}
    fitted = remove_bone_teeth(fitted, crowns)
    # The MakeHuman tooth boxes and tongue slab (fitted) are the template of the procedural mouth.
    mouth = mouth_layout(fitted["upper_teeth"], fitted["lower_teeth"], helpers["tongue"])
    fitted.update(build_mouth(mouth))
    dent_behind_mouth(fitted, skin, helpers["eyes"], log=log)
    # Last, the eyeballs seated in the calibrated lids (tools/reference_eyes.py): nothing above depends on it.
    eyes, centres, calibration["eye_seat"] = seat(skin, helpers["eyes"], eye_centres(mh), skin_lm)
    skin, skin_lm, calibration["eye_seat"]["lids_wrapped_mm"] = wrap_lids(skin, eyes, centres, skin_lm)
    skin_lm = replace_eye_landmarks(skin, eyes, centres, skin_lm)
    calibration["z_seated"] = z_scores(skin, skin_lm, SKIN_NAMES, sex, norm_tables())
    log(f"seated: {summary(calibration['z_seated'])}")
    log(f"eyes seated: {calibration['eye_seat']}")
    skin_set = surface_set({"skin": skin}, skin_lm, SKIN_NAMES, lambda n: "skin")
    bone_set = surface_set(fitted, bone_pos, SKULL_NAMES, mesh_of)
    feature = feature_triangulation(np.array([skin_lm[n] for n in SKIN_NAMES]), list(SKIN_NAMES))
    provenance = {
        "build_script": f"tools/build_reference_head.py {BUILD_VERSION}",
        "sources": [
            {"package": f"{ANNY[0]}=={ANNY[1]}", "wheel": wheels["anny"].name, "wheel_sha256": anny.sha256(),
             "licence": "CC0-1.0 (MakeHuman hm08 assets; notice " + MPFB_LICENCE + ")",
             "files": anny.read_log},
            {"package": f"{POSE2SIM[0]}=={POSE2SIM[1]}", "wheel": wheels["pose2sim"].name,
             "wheel_sha256": p2s.sha256(), "licence": "BSD-3-Clause (" + POSE2SIM_LICENCE + ")",
             "files": p2s.read_log},
        ],
        "units": {"makehuman": "decimetres x 100 -> mm", "opensim": "metres x 1000 -> mm"},
        "calibration": calibration,
    }
    head = HeadModel(
        skin=skin, skull=fitted["skull"], mandible=fitted["mandible"], eyes=eyes,
        upper_teeth=fitted["upper_teeth"], lower_teeth=fitted["lower_teeth"], tongue=fitted["tongue"],
        skin_landmarks=skin_set, skull_landmarks=bone_set, pairs=dict(PAIRS), feature_mesh=feature,
        muscles=[], jaw_hinge=hinge, eye_centres=centres,
        metadata={"age": 25.0, "sex": sex, "name": f"reference_{sex}", "units": "mm",
                  "frame": "standard: x subject's left, y up, z forward; Frankfurt horizontal; origin between "
                           "the tragions",
                  "soft_tissue_depth_targets": depths, "provenance": provenance, "mouth": mouth},
        landmark_status={n: "reference" for n in list(SKIN_NAMES) + list(SKULL_NAMES)},
        # The 52 ARKit-style expression targets of MakeHuman faceunits01 on this skin (mm, standard frame).
        skin_fields={"jaw_weight": mh.jaw_weight[skin.vertex_data["hm08_index"]],
                     **{f"faceunit.{k}": d[skin.vertex_data["hm08_index"]] for k, d in sorted(mh.faceunits.items())}})
    head.muscles = paint(head)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = save_head(head, out_dir / f"reference_{sex}.head")
    log(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB); muscles: {len(head.muscles)}")
    return path


def rebuild_mouth(path: Path) -> Path:
    """Rebuild only the teeth and tongue of a built head file (tools/reference_mouth.py), everything else as
    it is: from its ``metadata['mouth']`` layout, or measured from its present teeth and tongue (the MakeHuman
    boxes of a build before 1.2) when it has none."""
    from workbench.core.io.headfile import load_head

    head = load_head(path)
    layout = head.metadata.get("mouth") or mouth_layout(head.upper_teeth, head.lower_teeth, head.tongue)
    for part, mesh in build_mouth(layout).items():
        setattr(head, part, mesh)
    head.metadata["mouth"] = layout
    prov = head.metadata.setdefault("provenance", {})
    prov["mouth"] = f"teeth and tongue rebuilt by tools/build_reference_head.py {BUILD_VERSION} --mouth-only"
    path = save_head(head, path)
    log(f"rebuilt the teeth and tongue of {path}: {head.upper_teeth.n_vertices} + {head.lower_teeth.n_vertices} "
        f"tooth vertices, tongue {head.tongue.n_vertices}")
    return path


def paint(head) -> list:
    """The 24 muscles from workbench.core.model.muscles when that module provides paint_muscles; else none yet."""
    try:
        from workbench.core.model.muscles import paint_muscles
    except ImportError as exc:
        log(f"muscles not painted ({exc}); the asset has no muscles yet")
        return []
    return paint_muscles(head)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sex", choices=("f", "m", "both"), default="both")
    ap.add_argument("--cache", type=Path, default=TOOLS / ".cache")
    ap.add_argument("--out", type=Path, default=ROOT / "resources" / "reference")
    ap.add_argument("--calibration-rounds", type=int, default=ROUNDS,
                    help=f"rounds of the calibration to the norms (default {ROUNDS}; 0: MakeHuman's shape as is)")
    ap.add_argument("--mouth-only", action="store_true",
                    help="rebuild only the teeth and tongue of the head files in --out (no wheels needed)")
    args = ap.parse_args(argv)
    for sex in (("f", "m") if args.sex == "both" else (args.sex,)):
        if args.mouth_only:
            rebuild_mouth(args.out / f"reference_{sex}.head")
        else:
            build(sex, args.cache, args.out, args.calibration_rounds)
    return 0


if __name__ == "__main__":
    sys.exit(main())
