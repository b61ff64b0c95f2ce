"""Warp-assisted landmark placement (paper §6.1): from a few placed landmarks, predict the rest on the scan."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from workbench.core.errors import LandmarkError
from workbench.core.fitting.landmark_fit import fit_landmarks
from workbench.core.fitting.surface import Surface
from workbench.core.geometry.mesh import Mesh
from workbench.core.geometry.warp import SimilarityWarp, ThinPlateSpline

SNAP_MM = 8.0                          # a prediction snaps to the scan only within this distance …
COS_SNAP = np.cos(np.radians(60.0))    # … and where the scan's normal agrees with the warped skin normal
PATCH_MM = 10.0                        # reference skin around a landmark that is matched to the scan as a whole
PATCH_SHIFT_MM = 6.0                   # a patch that would have to move farther than this is not trusted
PATCH_COVER = 0.4                      # … nor one whose points find the scan less often than this
PATCH_ITERATIONS = 25
AFFINE_RIDGE = 2.0                     # mm²: pull of an affine patch towards the identity
ANCHOR_MM = 60.0                       # unplaced landmarks this far from all placed ones follow their similarity
AFFINE_STRETCH = 1.4                   # an affine patch stretched or shrunk beyond this is not trusted
# the mouth stretches (a wider or narrower mouth): there an affine patch beat a translation on 4 of 8 synthetic
# seeds and lost on none by more than 0.1 mm; at the eyes it lost (en_l 1.8 → 2.5 mm on seed 0); measured before
# the joint landmark fit (landmark_fit.py) ran first
AFFINE_LANDMARKS = ("ch_r", "ch_l", "ls", "li", "sto", "cph_r", "cph_l", "sl")


@dataclass
class LandmarkPrediction:
    """Per skin landmark: position (scan frame), status placed | predicted | mid-air, distance to the scan (mm)."""

    names: list
    positions: np.ndarray
    status: list
    distance: np.ndarray
    confidence: np.ndarray
    warp: object

    def as_dict(self) -> dict:
        return {n: self.positions[i] for i, n in enumerate(self.names)}

    def status_dict(self) -> dict:
        return dict(zip(self.names, self.status))


def reference_landmarks(reference) -> tuple[list, np.ndarray, np.ndarray]:
    """Skin landmark names, positions and outward skin normals on the reference head."""
    skin = reference.skin
    names = list(reference.skin_landmarks.names)
    pos = reference.skin_landmarks.points.positions(skin)
    normals = skin.face_normals()[reference.skin_landmarks.points.triangles]
    return names, pos, normals


def snap(points: np.ndarray, normals: np.ndarray, scan: Surface, snap_mm: float = SNAP_MM):
    """Closest scan points where near and agreeing: (positions, on_scan mask, distance, confidence 0..1)."""
    pos, face, dist = scan.closest(points)
    agree = (scan.normals[face] * normals).sum(1)
    ok = (dist <= snap_mm) & (agree >= COS_SNAP) & ~scan.border[face]
    confidence = np.where(ok, np.exp(-dist / (0.5 * snap_mm)) * np.clip(agree, 0, 1), 0.0)
    return np.where(ok[:, None], pos, points), ok, dist, confidence


def _patches(reference_skin: Mesh, moved_vertices: np.ndarray, ref_points: np.ndarray, radius: float):
    """The warped reference skin vertices within ``radius`` of each landmark: (patch id, points, normals)."""
    groups = cKDTree(reference_skin.vertices).query_ball_point(ref_points, radius)
    gid = np.repeat(np.arange(len(groups)), [len(g) for g in groups])
    vid = np.concatenate([np.asarray(g, int) for g in groups]) if len(gid) else np.zeros(0, int)
    nrm = reference_skin.with_vertices(moved_vertices).vertex_normals()[vid]
    return gid, moved_vertices[vid], nrm


def _partners(scan: Surface, points: np.ndarray, normals: np.ndarray):
    """Closest scan points and which of them count: near, facing the same way, not on a hole's edge."""
    pos, face, dist = scan.closest_within(points, 0.5 * SNAP_MM)
    ok = (dist <= 0.5 * SNAP_MM) & ((scan.normals[face] * normals).sum(1) >= COS_SNAP) & ~scan.border[face]
    return pos, ok


def _group_mean(gid: np.ndarray, values: np.ndarray, weights: np.ndarray, k: int) -> np.ndarray:
    total = np.maximum(np.bincount(gid, weights, k), 1e-12)
    return np.stack([np.bincount(gid, weights * values[:, j], k) for j in range(values.shape[1])], 1) / total[:, None]


def patch_match(reference_skin: Mesh, moved_vertices: np.ndarray, ref_points: np.ndarray, scan: Surface,
                radius: float = PATCH_MM):
    """Shift per landmark that lays its warped neighbourhood of the reference skin onto the scan (translation ICP).

    A smooth warp puts a landmark near the right place but slides it along the surface; snapping to the closest
    scan point fixes only the normal part. The skin around an eye or mouth corner, an ala or the subnasale is
    curved, so its closest-point ICP also fixes the tangential part (a flat patch gets no tangential pull and
    stays). All patches run in one batch: one open3d closest-point query per iteration.
    Returns (shift (K, 3), trusted (K,) bool).
    """
    gid, pts, nrm = _patches(reference_skin, moved_vertices, ref_points, radius)
    k = len(ref_points)
    size = np.maximum(np.bincount(gid, minlength=k), 1)
    shift = np.zeros((k, 3))
    cover = np.zeros(k)
    for _ in range(PATCH_ITERATIONS):
        pos, ok = _partners(scan, pts + shift[gid], nrm)
        d = np.where(ok[:, None], pos - pts - shift[gid], 0.0)
        cover = np.bincount(gid, ok, k) / size
        step = np.stack([np.bincount(gid, d[:, j], k) for j in range(3)], 1) / np.maximum(cover * size, 1)[:, None]
        shift += step
        if np.abs(step).max() < 0.01:        # every patch has settled (0.01 mm)
            break
    trusted = (cover >= PATCH_COVER) & (np.linalg.norm(shift, axis=1) <= PATCH_SHIFT_MM)
    return np.where(trusted[:, None], shift, 0.0), trusted


def patch_affine(reference_skin: Mesh, moved_vertices: np.ndarray, ref_points: np.ndarray, landmarks: np.ndarray,
                 scan: Surface, radius: float = PATCH_MM, ridge: float = AFFINE_RIDGE):
    """Like `patch_match`, but each patch may also stretch, shear and turn (affine ICP, ridge towards the
    identity): a translation cannot follow a mouth that is wider than the warp says, an affine patch can move
    the corner along the lip line. ``landmarks`` (K, 3) are the warped landmarks whose displacement is returned.
    Distrusted (as `patch_match`, and where the patch stretched beyond AFFINE_STRETCH): (shift (K, 3), trusted).
    """
    gid, pts, nrm = _patches(reference_skin, moved_vertices, ref_points, radius)
    k = len(ref_points)
    size = np.maximum(np.bincount(gid, minlength=k), 1)
    centre = _group_mean(gid, pts, np.ones(len(gid)), k)
    local = pts - centre[gid]                  # patch coordinates about their centre: A and t decouple
    a: np.ndarray = np.tile(np.eye(3), (k, 1, 1))
    t, cover = np.zeros((k, 3)), np.zeros(k)
    for _ in range(PATCH_ITERATIONS):
        pos, ok = _partners(scan, np.einsum("nij,nj->ni", a[gid], local) + centre[gid] + t[gid], nrm)
        w = ok.astype(float)
        cover = np.bincount(gid, w, k) / size
        q = pos - centre[gid]
        mp, mq = _group_mean(gid, local, w, k), _group_mean(gid, q, w, k)
        pp, qq = local - mp[gid], q - mq[gid]
        spp, sqp = np.zeros((k, 3, 3)), np.zeros((k, 3, 3))
        np.add.at(spp, gid, w[:, None, None] * pp[:, :, None] * pp[:, None, :])
        np.add.at(sqp, gid, w[:, None, None] * qq[:, :, None] * pp[:, None, :])
        lam = ridge * np.maximum(np.bincount(gid, w, k), 1)[:, None, None] * np.eye(3)
        # A (Spp + λ) = Sqp + λ I: least squares with a pull towards no deformation where the patch is flat
        a_new = np.linalg.solve(spp + lam, (sqp + lam).transpose(0, 2, 1)).transpose(0, 2, 1)
        t_new = mq - np.einsum("kij,kj->ki", a_new, mp)
        step = np.abs(a_new - a).max() * radius + np.abs(t_new - t).max()
        a, t = a_new, t_new
        if step < 0.01:
            break
    shift = np.einsum("kij,kj->ki", a, landmarks - centre) + centre + t - landmarks
    stretch = np.linalg.svd(a, compute_uv=False)
    trusted = ((cover >= PATCH_COVER) & (np.linalg.norm(shift, axis=1) <= PATCH_SHIFT_MM)
               & (stretch.min(1) >= 1 / AFFINE_STRETCH) & (stretch.max(1) <= AFFINE_STRETCH))
    return np.where(trusted[:, None], shift, 0.0), trusted


def match_landmarks(reference_head, start: np.ndarray, fixed: np.ndarray, surface: Surface) -> np.ndarray:
    """Landmarks moved onto the scan's features: all unplaced ones together first, so the whole face's shape
    moves them (`landmark_fit.fit_landmarks`), then each one by the shape around it (`patch_match`, and
    `patch_affine` at the mouth). ``start``: (n, 3) first guesses; ``fixed``: (n,) bool, kept. Not snapped."""
    names, ref_pos, _ = reference_landmarks(reference_head)
    joint = fit_landmarks(reference_head.skin, ref_pos, start, surface, fixed)
    pred, moved = joint.positions, joint.skin
    shift, _ = patch_match(reference_head.skin, moved, ref_pos, surface)
    mouth = np.flatnonzero(np.isin(names, AFFINE_LANDMARKS))
    stretched, trusted = patch_affine(reference_head.skin, moved, ref_pos[mouth], pred[mouth], surface)
    shift[mouth[trusted]] = stretched[trusted]              # translation where the affine is doubtful
    return np.where(fixed[:, None], start, pred + shift)


def landmark_warp_from(ref_pos: np.ndarray, target: np.ndarray, names: list, smoothing: float = 0.0,
                       others: np.ndarray | None = None):
    """Similarity for 3 landmarks, thin-plate spline from 4 (similarity when the 4+ are coplanar).

    ``others``: the reference landmarks that were not placed. Those farther than ANCHOR_MM from every placed
    one are tied to the similarity of the placed ones: a few landmarks all on the face (eye corners and a mouth
    corner lie nearly in one plane) leave the spline's affine part free out of that plane, and it would throw
    the nose tip 200-300 mm off; anchored, the spline bends the face and leaves the far head to the similarity.
    """
    if len(names) < 3:
        raise LandmarkError(f"warp-assisted placement needs at least 3 placed landmarks; got {len(names)} "
                            f"({', '.join(names) or 'none'}). Place three well-spread ones first "
                            "(e.g. ex_r, ex_l, prn).")
    similarity = SimilarityWarp(ref_pos, target, names=names)
    if len(names) == 3:
        return similarity
    src, dst, labels = ref_pos, target, list(names)
    if others is not None and len(others):
        far = others[cKDTree(ref_pos).query(others)[0] > ANCHOR_MM]
        src, dst = np.vstack([ref_pos, far]), np.vstack([target, similarity.transform(far)])
        labels += [f"anchor {k + 1}" for k in range(len(far))]
    try:
        return ThinPlateSpline(src, dst, smoothing=smoothing, names=labels)
    except Exception:
        return similarity


def predict_landmarks(reference_head, placed: dict, scan: Mesh | Surface, snap_mm: float = SNAP_MM,
                      smoothing: float = 0.0) -> LandmarkPrediction:
    """Predict every reference skin landmark on ``scan`` from the ``placed`` ones (name → (3,), scan frame, mm).

    Placed landmarks keep their position; the others are warped from the reference and snapped onto the scan
    where it has data near the prediction, else left in mid-air. Call again with more placed landmarks:
    each fixed one improves the rest.
    """
    surface = scan if isinstance(scan, Surface) else Surface(scan.validate("scan"), orient=True)
    names, ref_pos, ref_n = reference_landmarks(reference_head)
    unknown = [n for n in placed if n not in names]
    if unknown:
        raise LandmarkError(f"placed landmarks {', '.join(unknown)} are not skin landmarks of the reference head.")
    fixed = [n for n in names if n in placed]
    idx = np.array([names.index(n) for n in fixed], dtype=int)
    target = np.array([np.asarray(placed[n], float).reshape(3) for n in fixed]).reshape(-1, 3)
    if not np.isfinite(target).all():
        raise LandmarkError("placed landmarks contain NaN or infinite coordinates.")
    warp = landmark_warp_from(ref_pos[idx], target, fixed, smoothing, np.delete(ref_pos, idx, axis=0))
    pred = warp.transform(ref_pos)
    moved_n = _warped_normals(warp, ref_pos, ref_n, pred)
    # with a TPS the shape around each landmark is trustworthy enough to be matched (when any is left to match)
    if 3 < len(fixed) < len(names):
        start = pred.copy()
        start[idx] = target
        pred = match_landmarks(reference_head, start, np.isin(np.arange(len(names)), idx), surface)
    return _snapped(names, pred, moved_n, surface, snap_mm, idx, target, warp)


def _warped_normals(warp, ref_pos: np.ndarray, ref_n: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Unit normals carried by ``warp``: the finite difference along each reference normal (``at``: the warped
    landmarks)."""
    moved_n = warp.transform(ref_pos + ref_n) - at
    return moved_n / np.maximum(np.linalg.norm(moved_n, axis=1, keepdims=True), 1e-12)


def _snapped(names: list, pred: np.ndarray, normals: np.ndarray, surface: Surface, snap_mm: float,
             idx: np.ndarray, target: np.ndarray, warp) -> LandmarkPrediction:
    """The prediction snapped onto the scan where it has data (else mid-air), the placed ones (``idx``) at
    ``target``."""
    pos, ok, dist, conf = snap(pred, normals, surface, snap_mm)
    status = np.where(ok, "predicted", "mid-air").astype(object)
    pos[idx], status[idx], conf[idx] = target, "placed", 1.0
    return LandmarkPrediction(names, pos, list(status), surface.closest(pos)[2], conf, warp)


def predict_from(reference_head, placed: dict, start: np.ndarray, scan: Surface,
                 snap_mm: float = SNAP_MM) -> LandmarkPrediction:
    """Like :func:`predict_landmarks`, but the unplaced landmarks start from ``start`` (n, 3), first guesses for
    every landmark (an automatic fit's proposals), not from a warp of the placed ones: for three placed landmarks,
    too few for a spline (a similarity through them turns the face about them). The joint fit and the patch
    matches (`match_landmarks`) then move the unplaced ones together, the placed ones held."""
    names, ref_pos, ref_n = reference_landmarks(reference_head)
    idx = np.array([names.index(n) for n in placed], dtype=int)
    target = np.array([np.asarray(placed[n], float).reshape(3) for n in placed])
    start = np.asarray(start, float).copy()
    start[idx] = target
    pred = match_landmarks(reference_head, start, np.isin(np.arange(len(names)), idx), scan)
    warp = ThinPlateSpline(ref_pos, pred, names=list(names))   # normals follow the fitted landmarks' warp
    return _snapped(names, pred, _warped_normals(warp, ref_pos, ref_n, pred), scan, snap_mm, idx, target, warp)
