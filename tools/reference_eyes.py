"""Seat the reference eyeballs in their calibrated lids (the last step of tools/build_reference_head.py).

The calibration carries each eyeball by the similarity of its lid ring, but it widens the palpebral fissures'
ends more than the ring, so lid skin hid the eyeball at the fissure's margins and ends. Each eyeball is then moved
forward, out or in, and resized about its centre (it stays a sphere, never larger than MakeHuman's) to the seat,
on a grid, that shows the most eye in the opening seen from the front, with no eyeball over the lids (seen from
the front, and by the aging's own check from below and above) and the pupil no more hidden than before.

Build 1.6: the lower lid beside each lateral canthus lay inside the calibration's sphere, outside the frontal rays'
outline, so the eyeball showed through it as a grey notch. The seat may now reach through the outer lid skin by at
most MAX_WRAP_MM, and ``wrap_lids`` then pushes the lids out along the eyeball's radius, with a smooth falloff, until
every outer lid vertex clears the eyeball by SKIN_MARGIN_MM: the lids rest on the globe, as they do. Bones, teeth
and the skin elsewhere are not touched; landmarks on the moved lids move with them (pu and the rules that read
pu's x were placed on the calibration's seat, up to OUTWARD_MM from the seated centre).
"""
from __future__ import annotations

import itertools

import numpy as np
import trimesh
from matplotlib.path import Path as PolygonPath

from workbench.core.aging.eyes import LID_SLACK, through_lids
from workbench.core.geometry.mesh import Mesh
from workbench.core.geometry.raycast import RayScene

# Candidate moves of the eyeball forward. At most 2 mm: seated 3.75 mm forward the female showed the most eye
# (2.5 % of the opening hidden) but left the aging no room: at 3 y its grown eyes, set back the most the aging
# allows (a quarter radius), still showed through the lids (87 rays against 54 warped: test_aging_eyes).
FORWARD_MM = np.arange(-2.0, 2.01, 0.25)
OUTWARD_MM = np.arange(-2.0, 2.01, 0.5)      # and towards the lateral canthus (the ends widened the most) or away
RADIUS_MM = np.arange(0.0, -3.01, -0.25)      # candidate changes of its radius: never larger (already ~28-30 mm)
LID_MARGIN_MM = 0.3                          # over the lids the skin stays at least this far in front of the eye
CANTHUS_MARGIN_MM = 0.5                      # beyond each canthus too (the eyeball showed there through the skin)
SKIN_MARGIN_MM = 0.3                         # every outer lid vertex at least this far outside the eyeball
MAX_WRAP_MM = 1.5                            # the seat may reach this far through the outer lid; the lids then wrap
WRAP_PASSES = 3
WRAP_FALLOFF_MM = 1.5                        # the push's Gaussian reach around each lid vertex that must move
OUTER_FACING = 0.0                           # cosine: a skin normal facing away from the eye centre is outer lid
RAY_STEP_MM = 0.25
OPENING_SHRINK = 0.85                        # the opening en-ps-ex-pi shrunk about its middle: lid edges left out


def _rays(lm: dict, side: str):
    """(xy of frontal rays, inside the opening, over the lids) for one eye from its lid landmarks."""
    corners = np.array([lm[f"{n}_{side}"] for n in ("en", "ps", "ex", "pi")])[:, :2]
    lo, hi = corners.min(0), corners.max(0)
    reach = 0.6 * (hi[1] - lo[1])
    xs = np.arange(lo[0] - 4.0, hi[0] + 4.0, RAY_STEP_MM)
    ys = np.arange(lo[1] - reach, hi[1] + reach, RAY_STEP_MM)
    xy = np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)
    middle = corners.mean(0)
    opening = PolygonPath(middle + OPENING_SHRINK * (corners - middle)).contains_points(xy)
    lids = (xy[:, 1] > hi[1] + LID_MARGIN_MM) | (xy[:, 1] < lo[1] - LID_MARGIN_MM) \
        | (xy[:, 0] > hi[0] + CANTHUS_MARGIN_MM) | (xy[:, 0] < lo[0] - CANTHUS_MARGIN_MM)   # and beyond the canthi
    return xy, opening, lids


def _outer_lid(skin: Mesh, centre: np.ndarray, radius: float) -> np.ndarray:
    """Skin vertices of the lids' outer face near one eyeball: in front of its centre, within 4 mm of its sphere,
    with normals facing away from the centre (the conjunctival face and the socket lining face towards it)."""
    rel = skin.vertices - centre
    dist = np.linalg.norm(rel, axis=1)
    normals = trimesh.Trimesh(skin.vertices, skin.faces, process=False).vertex_normals
    facing = np.einsum("ij,ij->i", normals, rel) > OUTER_FACING * dist
    return skin.vertices[(rel[:, 2] > 0.0) & (dist < radius + 4.0) & facing]


def pierced_mm(lid: np.ndarray, eye: RayScene, base: np.ndarray, centre: np.ndarray, scale: float = 1.0) -> float:
    """How deep (mm) the eyeball reaches through the outer lid skin ``lid`` (negative: the closest clearance). The
    eyeball is ``eye`` (about ``base``) scaled by ``scale`` and moved to ``centre``; its reach towards each lid vertex
    is read by a ray from its centre, so the cornea's bulge counts."""
    rel = lid - centre
    dist = np.linalg.norm(rel, axis=1)
    reach, _ = eye.cast(np.broadcast_to(base, lid.shape), rel / dist[:, None])
    ok = np.isfinite(reach)
    return float((scale * reach[ok] - dist[ok]).max()) if ok.any() else -np.inf


def seat(skin: Mesh, eyes: Mesh, centres: np.ndarray, lm: dict):
    """(eyes, centres, record): the eyeballs moved and resized to their best seat (module docstring); the right
    eye's seat is searched, the left takes its mirror image (the head is symmetric)."""
    side = eyes.vertex_data["side"]
    faces = eyes.faces[np.all(side[eyes.faces] == 0, axis=1)]
    c = centres[0]
    radius = float(np.median(np.linalg.norm(eyes.vertices[side == 0] - c, axis=1)))
    xy, opening, lids = _rays(lm, "r")
    origins = np.column_stack([np.vstack([xy, c[:2]]), np.full(len(xy) + 1, 500.0)])   # the last: the pupil
    down = np.broadcast_to([0.0, 0.0, -1.0], origins.shape)
    skin_scene = RayScene(skin)
    t_skin, _ = skin_scene.cast(origins, down)
    lid = _outer_lid(skin, c, radius)
    base_eye = RayScene(Mesh(eyes.vertices, faces, "eye_r"))

    def trial(out: float, forward: float, dr: float):
        """(share of the opening the skin hides, eyeball over the lids from the front, pupil seen, rays through
        the lids from the front, below and above: aging.eyes.through_lids)."""
        centre = c + [-out, 0.0, forward]
        eye = RayScene(Mesh(centre + (eyes.vertices - c) * (1.0 + dr / radius), faces, "eye_r"))
        t_eye, _ = eye.cast(origins, down)
        shown = t_eye < t_skin
        over = bool((t_eye[:-1][lids] < t_skin[:-1][lids] + LID_MARGIN_MM).any())
        hidden = round(1.0 - float(shown[:-1][opening].mean()), 4)
        return hidden, over, bool(shown[-1]), through_lids(skin_scene, eye, centre, radius + dr)

    before, _, pupil_seen, lid_rays = trial(0.0, 0.0, 0.0)             # the calibration's seat
    best = None
    for out, forward, dr in itertools.product(OUTWARD_MM, FORWARD_MM, RADIUS_MM):
        if pierced_mm(lid, base_eye, c, c + [-out, 0.0, forward], 1.0 + dr / radius) > MAX_WRAP_MM - SKIN_MARGIN_MM:
            continue
        hidden, over, seen, through = trial(out, forward, dr)
        if over or (pupil_seen and not seen) or through > lid_rays + LID_SLACK:
            continue
        key = (hidden, abs(out) + abs(forward) - dr)                    # the most eye, then the least change
        if best is None or key < best[0]:
            best = (key, out, forward, dr)
    if best is None:
        raise RuntimeError("no seat of the eyeball keeps it behind the lids with its pupil in view")
    before_pierced = pierced_mm(lid, base_eye, c, c)
    (hidden, _), out, forward, dr = best
    scale = 1.0 + dr / radius
    moved = centres + np.array([[-out, 0.0, forward], [out, 0.0, forward]])
    v = eyes.vertices.copy()
    for k in (0, 1):
        sel = side == k
        v[sel] = moved[k] + (eyes.vertices[sel] - centres[k]) * scale
    record = {"outward_mm": float(out), "forward_mm": float(forward), "radius_mm": [radius, radius + float(dr)],
              "opening_hidden_by_skin": [before, hidden],
              "lid_pierced_mm": [round(before_pierced, 3),
                                 round(pierced_mm(lid, base_eye, c, c + [-out, 0.0, forward], scale), 3)]}
    return eyes.with_vertices(v), moved, record


def wrap_lids(skin: Mesh, eyes: Mesh, centres: np.ndarray, lm: dict):
    """(skin, landmarks, largest push mm): the lids pushed out along each seated eyeball's radius so that every
    outer lid vertex clears it by SKIN_MARGIN_MM. Each vertex that must move carries its neighbours by a Gaussian
    of the distance (WRAP_FALLOFF_MM), taking the largest push that reaches it, so the lid moves as a whole, its
    inner face too; landmark positions near the lids take the same push."""
    from scipy.spatial import cKDTree

    v = skin.vertices.copy()
    names = list(lm)
    points = np.array([lm[n] for n in names], dtype=float)
    largest = 0.0
    side = eyes.vertex_data["side"]
    for k, centre in enumerate(centres):
        eye = RayScene(Mesh(eyes.vertices, eyes.faces[np.all(side[eyes.faces] == k, axis=1)], "eye"))
        radius = float(np.max(np.linalg.norm(eyes.vertices[side == k] - centre, axis=1)))
        for _ in range(WRAP_PASSES):             # a pushed lid turns new vertices outwards: look again
            lid = _outer_lid(Mesh(v, skin.faces, "skin"), centre, radius)
            rel = lid - centre
            dist = np.linalg.norm(rel, axis=1)
            reach, _ = eye.cast(np.broadcast_to(centre, lid.shape), rel / dist[:, None])
            need = np.where(np.isfinite(reach), reach + SKIN_MARGIN_MM - dist, 0.0)
            movers, need = lid[need > 0.0], need[need > 0.0]
            if not len(movers):
                break
            largest = max(largest, float(need.max()))
            for pts in (v, points):
                pairs = cKDTree(movers).sparse_distance_matrix(cKDTree(pts), 3.0 * WRAP_FALLOFF_MM,
                                                               output_type="ndarray")
                push = np.zeros(len(pts))
                np.maximum.at(push, pairs["j"], need[pairs["i"]] * np.exp(-0.5 * (pairs["v"] / WRAP_FALLOFF_MM) ** 2))
                rel = pts - centre
                pts += push[:, None] * rel / np.linalg.norm(rel, axis=1)[:, None]
    return skin.with_vertices(v), dict(zip(names, points)), largest


EYE_NAMES = ("en", "ex", "ps", "pi", "pu")


def replace_eye_landmarks(skin: Mesh, eyes: Mesh, centres: np.ndarray, lm: dict) -> dict:
    """The landmarks with the eye rules (en, ex, ps, pi, pu; core/reference/landmark_rules.eye_landmarks) placed
    again on the seated eyeballs and wrapped lids, right side and its mirror image; the rest as they were (build
    1.6: the calibration placed them on its own seat, where the eyeball through the lower lid led the crease walk
    to ex 4.4 mm below the commissure)."""
    from workbench.core.geometry.mesh import closest_points
    from workbench.core.reference.landmark_rules import Probe, eye_landmarks

    side = eyes.vertex_data["side"]
    eye_r = Mesh(eyes.vertices, eyes.faces[np.all(side[eyes.faces] == 0, axis=1)], "eye_r")
    snap = lambda p: closest_points(skin, np.asarray(p)[None])[2][0]      # noqa: E731
    right = eye_landmarks(Probe(skin), eye_r, centres[0], snap)
    out = dict(lm)
    for name in EYE_NAMES:
        out[f"{name}_r"] = right[name]
        out[f"{name}_l"] = snap(right[name] * [-1.0, 1.0, 1.0])
    return out
