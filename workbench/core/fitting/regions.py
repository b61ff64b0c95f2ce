"""Local fits of the face's regions (eyes, nose, mouth) after the global pose, and the first landmark set.

A global similarity cannot follow a face whose eyes sit higher or whose mouth is narrower than the reference's:
each region's reference skin patch is shifted (point-to-plane ICP, translation only, trimmed) onto the scan,
and its landmarks move with it. The nose and mouth stay on the symmetry plane (x = 0); how far the two eye
shifts are from mirror images of each other lowers the confidence of both eyes (they are not forced to be
mirror images: MIRROR_WEIGHT = 0 measured best on asymmetric synthetic faces and equal on the rvcg scans).
Pronasale (the most forward point) and the mouth corners (the pits where the lips meet) are then found on the
scan near their proposals; the rest stay transferred."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.core.fitting.predict import SNAP_MM
from workbench.core.fitting.surface import Surface
from workbench.core.geometry import similarity as sim

# region → landmarks that move with it (the first ones define its centre)
REGIONS = {"eye_r": ("ex_r", "en_r", "ps_r", "pi_r", "or_r", "os_r"),
           "eye_l": ("ex_l", "en_l", "ps_l", "pi_l", "or_l", "os_l"),
           "nose": ("prn", "sn", "al_r", "al_l", "ac_r", "ac_l", "sbal_r", "sbal_l", "c'", "se", "n"),
           "mouth": ("ch_r", "ch_l", "sto", "ls", "li", "cph_r", "cph_l", "sl")}
CENTRE = {"eye_r": ("ex_r", "en_r"), "eye_l": ("ex_l", "en_l"), "nose": ("prn", "sn", "al_r", "al_l"),
          "mouth": ("ch_r", "ch_l", "sto", "ls", "li")}
_RADIUS_MM = 22.0          # patch radius beyond the centre landmarks' spread
_MAX_SHIFT_MM = 15.0       # a region moved farther than this is a wrong fit, not a different face
_RIDGE = 0.05              # keeps a shift small along directions the patch does not constrain
_STEPS = 10
_PIT_MM = 0.5               # depth scale of the soft minimum (mm)
_COS_PROPOSAL = 0.0         # a proposal snaps onto scan skin facing the same side (within 90°)
_BORDER_TRUST = 0.6         # confidence factor for a proposal on the scan's edge or a hole's
MIRROR_WEIGHT = 0.0         # eye shifts: own fit vs the other eye's mirrored (0.5: exact mirror images)
_SYM_MM = 5.0              # left/right disagreement at which a side's confidence falls to 1/e


@dataclass
class RegionFit:
    shift: np.ndarray        # (3,) mm, reference frame
    support: float           # fraction of the patch with a close, agreeing scan point (0..1)
    stiffness: float         # smallest eigenvalue of the point-to-plane normal matrix: is the shift defined?
    asymmetry_mm: float = 0.0   # for a left/right pair: how far the two shifts were from mirror images


def _fit_patch(scan: Surface, affine: np.ndarray, p: np.ndarray, pn: np.ndarray) -> RegionFit:
    inv = np.linalg.inv(affine)
    lin_n = affine[:3, :3]                       # scan normals → reference frame: inverse transpose of inv
    d = np.zeros(3)
    ok, a = np.zeros(len(p), bool), np.eye(3) * 1e-9
    for _ in range(_STEPS):
        pos, face, _ = scan.closest(sim.apply(inv, p + d))
        c = sim.apply(affine, pos)
        cn = scan.normals[face] @ np.linalg.inv(lin_n)
        cn /= np.linalg.norm(cn, axis=1, keepdims=True)
        dist = np.linalg.norm(c - p - d, axis=1)
        ok = ((cn * pn).sum(1) > 0.5) & (dist < max(3.0 * np.median(dist), 2.0)) & ~scan.border[face]
        if ok.sum() < 20:
            break
        a = cn[ok].T @ cn[ok] / ok.sum()
        b = cn[ok].T @ ((c[ok] - p[ok] - d) * cn[ok]).sum(1) / ok.sum()
        step = np.linalg.solve(a + _RIDGE * np.eye(3), b)
        d = d + step
        if np.linalg.norm(d) > _MAX_SHIFT_MM:
            return RegionFit(np.zeros(3), 0.0, 0.0)
        if np.linalg.norm(step) < 0.02:
            break
    return RegionFit(d, float(ok.mean()), float(np.linalg.eigvalsh(a)[0]))


def fit_regions(scan: Surface, ref: Surface, affine: np.ndarray, landmarks: dict, count: int = 20000,
                seed: int = 11) -> dict:
    """Region name → RegionFit, for the regions whose centre landmarks the reference has."""
    pts, faces = ref.sample(count, seed)
    normals = ref.normals[faces]
    out = {}
    for name, centre_names in CENTRE.items():
        if not all(n in landmarks for n in centre_names):
            continue
        cp = np.array([landmarks[n] for n in centre_names])
        c = cp.mean(0)
        sel = np.linalg.norm(pts - c, axis=1) < _RADIUS_MM + 0.5 * np.linalg.norm(cp - c, axis=1).max()
        out[name] = _fit_patch(scan, affine, pts[sel], normals[sel])
    if "eye_r" in out and "eye_l" in out:          # the eyes should be mirror images about x = 0
        r, l = out["eye_r"], out["eye_l"]
        mirror = np.array([-1.0, 1.0, 1.0])
        w = MIRROR_WEIGHT
        gap = float(np.linalg.norm(r.shift - l.shift * mirror))
        out["eye_r"] = RegionFit((1 - w) * r.shift + w * l.shift * mirror, r.support, r.stiffness, gap)
        out["eye_l"] = RegionFit((1 - w) * l.shift + w * r.shift * mirror, l.support, l.stiffness, gap)
    for name in ("nose", "mouth"):                 # midline regions stay on the midline
        if name in out:
            out[name].asymmetry_mm = float(abs(out[name].shift[0]))
            out[name].shift[0] = 0.0
    return out


def eye_opening_faces(reference) -> np.ndarray:
    """(F,) skin faces of ``reference`` inside the eye openings, which a scan never shows: those facing their
    eyeball's centre (the socket lining behind it, the lids' inner faces on it) within 4 mm of its largest
    radius. None of them steer a landmark's smoothed normal (``smoothed_normals``' ``hidden``)."""
    out = np.zeros(len(reference.skin.faces), bool)
    eyes = getattr(reference, "eyes", None)
    if eyes is None or reference.eye_centres is None:
        return out
    centre = reference.skin.vertices[reference.skin.faces].mean(1)
    normal = reference.skin.face_normals()
    side = eyes.vertex_data["side"]
    for k, c in enumerate(reference.eye_centres):
        radius = float(np.max(np.linalg.norm(eyes.vertices[side == k] - c, axis=1)))
        rel = centre - c
        out |= (np.linalg.norm(rel, axis=1) < radius + 4.0) & (np.einsum("ij,ij->i", normal, rel) < 0.0)
    return out


def smoothed_normals(ref: Surface, points: np.ndarray, radius: float = 12.0,
                     hidden: np.ndarray | None = None) -> np.ndarray:
    """Area-weighted mean skin normal within ``radius`` of each point: a landmark in a crease (an eye corner)
    sits on a triangle turned away from the surface around it. ``hidden`` (F,): faces left out, skin no scan shows
    (the socket lining and the lids' inner faces turned ex's normal 56° downwards, onto the lower lid)."""
    from scipy.spatial import cKDTree

    faces = ref.mesh.faces if hidden is None else ref.mesh.faces[~hidden]
    v = ref.mesh.vertices[faces]
    area_n = 0.5 * np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    near = cKDTree(v.mean(1)).query_ball_point(points, radius)
    out = np.array([area_n[i].sum(0) if len(i) else np.zeros(3) for i in near])
    return out / np.maximum(np.linalg.norm(out, axis=1, keepdims=True), 1e-12)


def _project(scan: Surface, pts: np.ndarray, normals: np.ndarray):
    """The scan point along each normal (nearer of the two ray hits on skin facing the same way), else the
    closest point: at an eye corner the closest point can be inside the eyelid opening, facing backwards."""
    pos, face, dist = scan.closest(pts)
    t, hit = scan.cast_both(pts, normals)
    facing = (hit >= 0) & ((scan.normals[np.maximum(hit, 0)] * normals[:, None]).sum(-1) > _COS_PROPOSAL)
    t = np.where(facing, np.abs(t), np.inf)
    k = np.argmin(t, axis=1)
    tk = t[np.arange(len(t)), k]
    use = np.isfinite(tk) & ((scan.normals[face] * normals).sum(1) <= _COS_PROPOSAL)
    signed = np.where(k == 0, 1.0, -1.0) * tk
    pos = np.where(use[:, None], pts + np.where(use, signed, 0.0)[:, None] * normals, pos)
    face = np.where(use, hit[np.arange(len(t)), k], face)
    return pos, face, np.where(use, tk, dist)


def nose_tip(scan: Surface, affine: np.ndarray, guess: np.ndarray, radius: float = 10.0) -> np.ndarray | None:
    """Pronasale: the scan vertex farthest forward (+z of the reference frame) within ``radius`` mm of the guess
    and 3 mm of the symmetry plane; None where the scan has no vertex there (a hole at the nose)."""
    x = sim.apply(affine, scan.mesh.vertices)
    g = sim.apply(affine, guess[None])[0]
    near = (np.linalg.norm(x - g, axis=1) < radius) & (np.abs(x[:, 0]) < 3.0)
    if not near.any():
        return None
    return scan.mesh.vertices[np.flatnonzero(near)[np.argmax(x[near, 2])]]


def deepest(scan: Surface, affine: np.ndarray, guess: np.ndarray, normal: np.ndarray, radius: float = 5.0,
            cos_min: float = 0.8) -> np.ndarray | None:
    """The deepest point along ``normal`` (reference frame) near the guess: a soft minimum over the scan
    vertices within ``radius`` mm that face the same way (not the walls of a mouth slit), fading with distance
    (Gaussian, σ = radius / 2); None where there is none. The commissure is the pit where the lips meet.
    One ball only: walking on to the next pit overshot on humface (6–8 mm)."""
    x = sim.apply(affine, scan.mesh.vertices)
    g = sim.apply(affine, guess[None])[0]
    near = np.flatnonzero(np.linalg.norm(x - g, axis=1) < radius)
    if not len(near):
        return None
    vn = _vertex_normals(scan, near) @ np.linalg.inv(affine[:3, :3])
    vn /= np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-12)
    near = near[vn @ normal > cos_min]
    if not len(near):
        return None
    depth = (x[near] - g) @ normal
    r2 = ((x[near] - g) ** 2).sum(1) / (0.5 * radius) ** 2
    w = np.exp(-(depth - depth.min()) / _PIT_MM - r2)   # soft minimum, fading with distance: no flips
    return (w[:, None] * scan.mesh.vertices[near]).sum(0) / w.sum()


def _vertex_normals(scan: Surface, vertices: np.ndarray) -> np.ndarray:
    """Area-weighted normals of some vertices of the (oriented) scan, from the faces around them."""
    faces = scan.mesh.faces
    hit = np.isin(faces, vertices)
    rows = np.flatnonzero(hit.any(1))
    v = scan.mesh.vertices[faces[rows]]
    area_n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    out = np.zeros((len(scan.mesh.vertices), 3))
    for j in range(3):
        np.add.at(out, faces[rows, j], area_n)
    return out[vertices]


def _detect(scan: Surface, affine: np.ndarray, names: list, pos, ok, conf, factor, ref_n) -> None:
    """Landmarks found on the scan itself, near their proposals (in place): pronasale (the tip) and the mouth
    corners (the pits where the lips meet). Other landmarks stay transferred."""
    if "prn" in names and ok[names.index("prn")]:
        k = names.index("prn")
        tip = nose_tip(scan, affine, pos[k])
        if tip is not None:
            inside = np.linalg.norm(sim.apply(affine, tip[None]) - sim.apply(affine, pos[k][None])) < 8.0
            pos[k] = tip
            if inside:                   # a true local maximum, not the edge of the search ball: trust it
                conf[k] = max(conf[k], 0.8 * factor[k])
    for name in ("ch_r", "ch_l"):
        if name in names and ok[names.index(name)]:
            k = names.index(name)
            corner = deepest(scan, affine, pos[k], ref_n[k])
            if corner is not None:
                pos[k] = corner


def propose_landmarks(alignment, affine: np.ndarray, names: list, ref_pos: np.ndarray, ref_n: np.ndarray,
                      scan: Surface, snap_mm: float = SNAP_MM):
    """The first landmark set on ``scan`` (the frame ``affine`` maps onto the reference): reference landmarks
    moved by their region's shift, through the inverse pose, snapped. Returns (positions, on_scan, distance,
    confidence); confidence = surface support (distance, normal agreement, not at a hole's edge) × region
    support (how much of the region's patch found the scan) × left/right agreement of the region fits.
    Pronasale and the mouth corners are then found on the scan near their proposals (`_detect`)."""
    shift = np.zeros_like(ref_pos)
    factor = np.ones(len(names))
    fits = (alignment.regions if alignment is not None else None) or {}
    for region, members in REGIONS.items():
        fit = fits.get(region)
        if fit is None:
            continue
        idx = [i for i, n in enumerate(names) if n in members]
        shift[idx] = fit.shift
        factor[idx] = min(1.0, 2.0 * fit.support) * np.exp(-fit.asymmetry_mm / _SYM_MM)
    smooth = getattr(alignment, "landmark_normals", None) or {}
    ref_n = np.array([smooth.get(nm, ref_n[i]) for i, nm in enumerate(names)])
    inv = np.linalg.inv(affine)
    moved = sim.apply(inv, ref_pos + shift)
    n = ref_n @ affine[:3, :3]                          # normals by the inverse transpose of inv
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    pos, face, dist = _project(scan, moved, n)
    agree = (scan.normals[face] * n).sum(1)
    # same side of the skin is enough here: at a crease (an eye corner) the smoothed reference normal and the
    # scan's normal can differ by 60-70° on a correct proposal
    # an eye corner sits at the edge of the eyelid opening: the scan's hole border is allowed, with less trust
    ok = (dist <= snap_mm) & (agree > _COS_PROPOSAL)
    edge = np.where(scan.border[face], _BORDER_TRUST, 1.0)
    conf = np.where(ok, np.exp(-dist / (0.5 * snap_mm)) * (0.5 + 0.5 * agree) * edge, 0.0) * factor
    pos = np.where(ok[:, None], pos, moved)
    _detect(scan, affine, names, pos, ok, conf, factor, ref_n)
    return pos, ok, dist, conf
