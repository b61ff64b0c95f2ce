"""Deform the whole anatomical structure with a landmark warp (paper §5.2)."""
from __future__ import annotations

import numpy as np

from workbench.core.errors import WarpError
from workbench.core.geometry.warp import SimilarityWarp, ThinPlateSpline
from workbench.core.model.muscles import rebuild_muscles
from workbench.core.model.parts import PARTS

_STEP = 0.5  # mm: finite-difference step for the warp's local Jacobian


def warp_jacobians(warp, points: np.ndarray) -> np.ndarray:
    """(n, 3, 3) central-difference Jacobians of ``warp`` at ``points``, in one vectorised call."""
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    offsets = np.vstack([np.eye(3) * _STEP, -np.eye(3) * _STEP])            # (6, 3)
    probes = (pts[:, None, :] + offsets[None]).reshape(-1, 3)
    moved = warp.transform(probes).reshape(len(pts), 6, 3)
    return ((moved[:, :3] - moved[:, 3:]) / (2 * _STEP)).transpose(0, 2, 1)  # J[:, i, j] = ∂fᵢ/∂xⱼ


def rigid_part_transform(warp, vertices: np.ndarray) -> SimilarityWarp:
    """The similarity that best follows ``warp`` over a part that must stay rigid (an eyeball)."""
    sample = vertices[:: max(1, len(vertices) // 200)]
    return SimilarityWarp(sample, warp.transform(sample))


def _check_scale(head, thickness_scale: dict | None) -> dict:
    scale = dict(thickness_scale or {})
    unknown = sorted(set(scale) - set(head.pairs))
    if unknown:
        raise WarpError(f"thickness scale given for {', '.join(unknown)}, which are not paired skull landmarks; "
                        f"paired ones are {', '.join(sorted(head.pairs))}.")
    bad = [k for k, v in scale.items() if not (np.isfinite(float(v)) and float(v) > 0)]
    if bad:
        raise WarpError(f"thickness scale must be a positive number; got {', '.join(f'{k}={scale[k]}' for k in bad)}.")
    return scale


def skull_targets(head, warp, thickness_scale: dict | None = None):
    """New skull landmark positions: new skin landmark minus the carried, rescaled skin→skull offset."""
    skin = head.skin_landmark_positions()
    skull = head.skull_landmark_positions()
    names = [b for b in head.skull_landmarks.names if b in head.pairs and head.pairs[b] in skin]
    if len(names) < 4:
        raise WarpError(f"only {len(names)} skull landmarks are paired with skin landmarks; 4 are needed to "
                        "move the skull. The head's landmark pairing is damaged.")
    scale = _check_scale(head, thickness_scale)  # relative to the current depths, so repeated warps do not compound
    s_old = np.array([skin[head.pairs[b]] for b in names])
    b_old = np.array([skull[b] for b in names])
    s_new = warp.transform(s_old)
    jac = warp_jacobians(warp, s_old)
    offsets = np.einsum("nij,nj->ni", jac, b_old - s_old)               # offset follows the local deformation
    factors = np.array([float(scale.get(b, 1.0)) for b in names])[:, None]
    return names, b_old, s_new + factors * offsets


def _bone_warp(b_old: np.ndarray, b_new: np.ndarray, names: list):
    """The warp that carries the bones: a TPS through the moved skull landmarks (affine where they are)."""
    return ThinPlateSpline(b_old, b_new, names=names)


def warp_head(head, warp, thickness_scale: dict | None = None):
    """A new head: skin warped, skull re-fitted to the carried tissue depths, muscles rebuilt, organs moved.

    Skin vertices move by ``warp`` directly. The skull landmarks go to the new skin landmarks minus the
    skin→skull offsets transported by the warp's local Jacobian (times ``thickness_scale[bone]``); a TPS
    through them carries cranium, mandible, teeth, tongue and the jaw hinge. Each eye follows the similarity
    that best matches the warp over it, so it stays a sphere. Landmarks and muscle grids are surface points
    and follow their meshes; muscle shapes are rebuilt from the new space under the skin.
    """
    out = head.copy()
    skin = warp.transform(head.skin.vertices)
    if not np.isfinite(skin).all():
        raise WarpError("the warp sends skin vertices to NaN or infinity; check the landmarks it was fitted to.")
    out.skin = head.skin.with_vertices(skin)
    names, b_old, b_new = skull_targets(head, warp, thickness_scale)
    # The skull follows its own landmarks, so tissue depth changes land on the bone, not the skin.
    bone_warp = _bone_warp(b_old, b_new, names)
    for part in (p for p in PARTS if p not in ("skin", "eyes")):    # the skin and eyes follow their own rules
        mesh = head.part(part)
        setattr(out, part, mesh.with_vertices(bone_warp.transform(mesh.vertices)))
    out.jaw_hinge = bone_warp.transform(head.jaw_hinge)
    # Eyes stay spheres: each follows the similarity that best matches the skin warp around it.
    labels = head.eyes.vertex_data.get("side")
    eyes = head.eyes.vertices.copy()
    centres = []
    for k, centre in enumerate(head.eye_centres):
        sel = (labels == k) if labels is not None else np.ones(len(eyes), bool)
        sim = rigid_part_transform(warp, head.eyes.vertices[sel])
        eyes[sel] = sim.transform(head.eyes.vertices[sel])
        centres.append(sim.transform(centre[None])[0])
    out.eyes = head.eyes.with_vertices(eyes)
    out.eye_centres = np.array(centres)
    for k, v in (thickness_scale or {}).items():  # cumulative factor, for the record
        out.thickness_scale[k] = float(out.thickness_scale.get(k, 1.0)) * float(v)
    _rebuild_muscles(out)
    return out


def _rebuild_muscles(head) -> None:
    """Muscle shapes follow the new skin and skull (workbench.core.model.muscles); a head without muscles skips it."""
    if not head.muscles:
        return
    rebuild_muscles(head)
