"""Automatic pose: a robust similarity (rotation, scale, translation) from a scan onto the reference skin.

Many hypotheses (48 principal-axis rotations × scan seeds × scales × overlaps) run as one batched trimmed ICP:
each step is one closest-point call for all hypotheses and one batched Umeyama fit. Correspondences go both
ways (scan → reference, and reference → scan where the scan has data) so a partial scan cannot shrink onto the
reference. The best few are refined with more points, then corrected by the face's own geometry
(`face_pose`): the scan's bilateral symmetry plane (mirror ICP, `symmetry.py`) fixes yaw and roll, the facial
profile in that plane (`profile.py`) fixes pitch, scale and the shift, and small local fits of the eye, nose
and mouth regions place the first landmarks (`regions.py`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from workbench.core.fitting import profile as prof
from workbench.core.fitting import regions
from workbench.core.fitting.hypotheses import (
    Hypothesis,
    PoseEvidence,
    corrected_evidence,
    distinct,
    margin,
    nose_starts,
)
from workbench.core.fitting.surface import Surface
from workbench.core.fitting.symmetry import Symmetry, face_samples, find_symmetry
from workbench.core.geometry import similarity as sim

_COS_NORMAL = 0.5           # normals within 60°: a correspondence on the same side of the surface
# (points, ICP steps, hypotheses kept, exact closest points)
_SCHEDULE = ((100, 10, 40, False), (400, 12, 8, False), (1500, 8, 4, True))
# With a relief ranking: 16 poses after the second stage; the 4 best by cost and the 4 best by relief evidence
# (a face mask fits the back of a head more closely than its own face: cost alone loses the right pose)
_WIDE, _BY_RELIEF = 16, 4
_CORRECTED = 2             # distinct rough poses and nose-tip poses each corrected by symmetry and profile
_NOSE_REFINED = 6          # nose-tip starts refined by the exact ICP stage
# a corrected rough pose this evident needs no nose-tip poses (a dense face scan: 0.6-0.7; the SIMPOP masks' right
# poses 0.2, where the nose-tip poses are the ones that find them; a wrong pose's relief does not correlate)
_NOSE_SKIP = 0.4
_FAR = 1e12
FACE_FOCUS = True         # the affine refinement pairs only on the reference face region
_FACE_MM = 4.0             # face coverage: reference face samples with scan data this close
_FLOOR_MM = 3.0            # distance always counted as close (mm), whatever the current median
_TRIM = 0.6                 # keep the best 60 % of scan→reference pairs (shoulders, hair, specks drop out)
_SIZE_RANGE = (0.6, 1.6)   # with a stated unit, a head 0.6-1.6× the reference's size (as fit.SCALE_WARN)
_TRIMS = np.array([0.6, 0.3])   # … or the best 30 % when the head is a small part of the scan (a bust)


@dataclass
class Alignment:
    scan_to_std: np.ndarray          # 4×4 similarity from the scan's coordinates (its own units) to the standard frame
    median_mm: float                 # median scan→reference distance of the inlier scan points (mm, reference frame)
    inlier_fraction: float           # scan samples with a close, agreeing reference point
    coverage: float                  # reference face samples with scan data close by
    searched: int                    # starting hypotheses of the batched ICP
    affine: np.ndarray | None = None  # affine refinement scan → standard frame (for landmark transfer)
    face_evidence: float = float("nan")   # fraction of face landmarks that find the scan after `affine`
    symmetry: Symmetry | None = None      # the scan's symmetry plane (standard frame: x = 0 after the pose)
    profile_mm: float = float("nan")      # trimmed mean distance of the reference profile to the scan's (mm)
    regions: dict | None = None           # region name → RegionFit (local shift of eyes, nose, mouth)
    landmark_normals: dict | None = None  # name → reference skin normal smoothed over 12 mm (for snapping)
    trim: float = _TRIM                   # share of scan→reference pairs kept (0.3: the head is part of a bust)
    final_median_mm: float = float("nan")  # median scan→reference distance at the final (face-corrected) pose
    # distinct candidate poses with their relief evidence (hypotheses.py), best first; margin: the evidence gap
    # between the best and the second-best (small = ambiguous: another pose explains the scan almost as well)
    hypotheses: list[Hypothesis] = field(default_factory=list)
    margin: float = float("nan")
    evidence: float = float("nan")        # relief evidence of this pose (0..1; hypotheses.Evidence.score)

    @property
    def scale(self) -> float:
        return sim.scale_of(self.scan_to_std)


def _axes(pts: np.ndarray) -> np.ndarray:
    """Principal axes as the columns of a rotation matrix."""
    _, vec = np.linalg.eigh(np.cov((pts - pts.mean(0)).T))
    return vec * np.sign(np.linalg.det(vec))


def _rotations(scan_pts: np.ndarray, ref_frames) -> np.ndarray:
    """Rotations taking the scan's principal axes onto each reference frame's, in all 24 proper axis orders."""
    cube = Rotation.create_group("O").as_matrix()
    a = _axes(scan_pts)
    return np.array([f @ g @ a.T for f in ref_frames for g in cube])


def _starts(scan_pts: np.ndarray, scales: np.ndarray, ref_centre: np.ndarray, radius: float, ref_frames):
    """Initial similarities: every rotation × seed centre × scale, mapping a seed's centre onto the reference's."""
    rots = _rotations(scan_pts, ref_frames)
    centre = scan_pts.mean(0)
    seeds = [centre]
    d = np.linalg.norm(scan_pts - centre, axis=1)
    for _ in range(3):                                             # farthest points: a head at the end of a bust
        far = scan_pts[int(np.argmax(d))]
        seeds.append(far)
        d = np.minimum(d, np.linalg.norm(scan_pts - far, axis=1))
    out = []
    for s in scales:
        centres = []
        for seed in seeds:
            near = np.linalg.norm(scan_pts - seed, axis=1) < radius / s
            centres.append(scan_pts[near].mean(0) if near.sum() > 10 else seed)
        for c in centres:
            for r in rots:
                out.append((s, r, ref_centre - s * r @ c))
    sc, rt, tr = (np.array(x) for x in zip(*out))
    return sc, rt, tr


def _trim_stats(dmask: np.ndarray, trim: np.ndarray):
    """Per row of ``dmask`` (B, n) (_FAR for pairs that do not count): the trim quantile ``cut`` (B, 1) (the
    value at rank round(trim (n − 1))) and the median of the values ≤ cut and < _FAR (1e9 where none: a
    hypothesis that lost the scan). One sort: the kept values are the first ones of the sorted row."""
    v = np.sort(dmask, axis=1)
    rows = np.arange(len(v))
    k = np.clip((trim * (v.shape[1] - 1)).round().astype(int), 0, v.shape[1] - 1)
    cut = v[rows, k][:, None]
    c = ((v <= cut) & (v < _FAR)).sum(1)
    lo = v[rows, np.maximum((c - 1) // 2, 0)]
    hi = v[rows, np.maximum(c // 2, 0)]
    return cut, np.where(c > 0, 0.5 * (lo + hi), 1e9)


def _icp(scan: Surface, ref: Surface, q, qn, p, pn, s, r, t, trim, steps: int, exact: bool = True):
    """Batched trimmed two-way ICP; returns refined (s, r, t) and per-hypothesis scores.

    ``exact=False`` pairs with the nearest of many surface samples (voxel table) instead of the exact surface.
    Exact closest points are asked only for the points that can matter (:func:`_exact_forward`; backwards, the
    pairs within the distance bound): the answer is the same as with every point queried.
    """
    b, n = len(s), len(q)
    for k in range(steps + 1):
        x = sim.apply_batch(s, r, t, q)                                           # scan samples in the ref frame
        if exact:
            pos, face, dist = _exact_forward(ref, x, qn, r, trim, median=k == steps)
        else:
            pos, face, dist = ref.nearest_sample(x.reshape(-1, 3))
            pos, dist = pos.reshape(b, n, 3), dist.reshape(b, n)
        agree = _dot3(np.take(ref.normals, face, axis=0).reshape(b, n, 3),
                      np.matmul(qn, np.transpose(r, (0, 2, 1)))) > _COS_NORMAL
        dmask = np.where(agree & np.isfinite(dist), dist, _FAR)
        cut, med = _trim_stats(dmask, trim)
        w_f = (agree & (dmask <= cut) & (dmask < _FAR)).astype(float)
        # reference samples → scan (in the scan's coordinates), kept where the scan has data close by
        inv_r = np.transpose(r, (0, 2, 1))
        y = np.matmul(p[None] - t[:, None], r) / s[:, None, None]
        bound = np.maximum(2.5 * med, _FLOOR_MM)                 # ref mm: farther pairs do not count
        if exact:   # a point surely beyond the bound (in scan units) is not asked: its pair is not used
            limit = np.repeat(bound / s * (1.0 + 1e-6), len(p))
            qpos, qface, qdist = scan.closest_beyond(y.reshape(-1, 3), limit)
        else:
            qpos, qface, qdist = scan.nearest_sample(y.reshape(-1, 3))
        qpos = qpos.reshape(b, len(p), 3)
        back = sim.apply_batch(s, r, t, qpos)
        gap = back - p[None]
        d_b = np.where(np.isfinite(qdist.reshape(b, len(p))), np.sqrt(_dot3(gap, gap)), np.inf)
        agree_b = _dot3(np.matmul(np.take(scan.normals, qface, axis=0).reshape(b, len(p), 3), inv_r),
                        pn[None]) > _COS_NORMAL
        w_b = (agree_b & (d_b < bound[:, None])).astype(float)
        if k == steps:
            inlier = (agree & (dist < np.maximum(2.0 * np.median(dist, axis=1), _FLOOR_MM)[:, None])).mean(1)
            return s, r, t, trim, med, inlier, w_b.mean(1)
        s2, r2, t2 = sim.fit_batch_parts([(q, pos, w_f), (qpos, p, w_b)])   # pairs both ways, one fit
        # a collapsing fit keeps its pose
        ok = ((w_f.sum(1) + w_b.sum(1)) >= 12) & np.isfinite(s2) & (s2 > 0.5 * s) & (s2 < 2.0 * s)
        s, r, t = np.where(ok, s2, s), np.where(ok[:, None, None], r2, r), np.where(ok[:, None], t2, t)


def _exact_forward(ref: Surface, x: np.ndarray, qn: np.ndarray, r: np.ndarray, trim: np.ndarray,
                   median: bool = True):
    """Exact closest reference points for the scan samples x (B, n, 3) as far as _icp uses them.

    _icp uses of these distances only order statistics (the trim quantile of the agreeing ones, and at the last
    step the median of all, ``median``) and pairs below them. So per hypothesis a radius T is guessed from the
    lower bounds; points surely beyond it are not asked (distance inf). If the statistics then all lie below T,
    they are the same as with every point known; where they do not, T is doubled (the ring between is asked),
    up to three times, then every point is asked.
    Returns positions (B, n, 3), faces (B·n,), distances (B, n)."""
    b, n = x.shape[:2]
    flat = x.reshape(-1, 3)
    lb = ref.lower_bound(flat).reshape(b, n)
    k_cut = np.clip((trim * (n - 1)).round().astype(int), 0, n - 1)
    lb_sorted = np.sort(lb, axis=1)
    guess = np.maximum(2.0 * lb_sorted[:, n // 2], lb_sorted[np.arange(b), k_cut]) if median else \
        lb_sorted[np.arange(b), k_cut]
    radius = np.maximum(1.25 * guess, _FLOOR_MM) + 2.0 * ref.lower_bound_step()
    pos, face, dist = ref.closest_beyond(flat, np.repeat(radius, n))
    pos, dist = pos.reshape(b, n, 3), dist.reshape(b, n)
    for round_ in range(4):
        agree = _dot3(np.take(ref.normals, face, axis=0).reshape(b, n, 3),
                      np.matmul(qn, np.transpose(r, (0, 2, 1)))) > _COS_NORMAL
        below = dist < radius[:, None]                # known exactly and below the radius
        known = (agree & below).sum(1) > k_cut
        if median:
            with np.errstate(invalid="ignore"):
                mid = np.median(dist, axis=1)
            known &= (below.sum(1) > n // 2) & (np.maximum(2.0 * mid, _FLOOR_MM) <= radius)
        if known.all():
            break
        last = round_ == 3
        radius = np.where(known, radius, np.inf if last else 2.0 * radius)   # widen where not yet known
        ask = (~np.isfinite(dist) & (lb < radius[:, None])).ravel()
        if ask.any():
            idx = np.flatnonzero(ask)
            p2, f2, d2 = ref.closest(flat[idx])
            pos.reshape(-1, 3)[idx], face[idx], dist.reshape(-1)[idx] = p2, f2, d2
        if last:
            break
    return pos, face, dist


def _dot3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot product over a last axis of length 3, column by column (numpy's sum over so short an
    axis is several times slower; same additions in the same order, so the same numbers)."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def _face_coverage(scan: Surface, p, pn, s, r, t) -> np.ndarray:
    """Per hypothesis: the fraction of reference face samples with scan data within _FACE_MM whose normal
    agrees within 45°. Absolute, so a trimmed fit of the wrong part (a skull cap, a turned bust) scores low."""
    y = np.matmul(p[None] - t[:, None], r) / s[:, None, None]
    qpos, qface, _ = scan.closest(y.reshape(-1, 3))
    back = sim.apply_batch(s, r, t, qpos.reshape(len(s), len(p), 3))
    d = np.linalg.norm(back - p[None], axis=-1)
    n = np.matmul(scan.normals[qface].reshape(len(s), len(p), 3), np.transpose(r, (0, 2, 1)))
    return ((d < _FACE_MM) & ((n * pn[None]).sum(-1) > np.cos(np.radians(45)))).mean(1)


def _cost(med, inl, cov):
    """Lower is better: a close fit of most scan points over as much of the reference face as possible."""
    return med / np.clip(inl, 0.05, 1.0) / np.clip(cov, 0.05, 1.0)


def align_scan(scan: Surface, ref: Surface, face_mask: np.ndarray, unit_mm: float | None,
               seed: int = 0, landmarks=None, reference_landmarks: dict | None = None,
               hidden_faces: np.ndarray | None = None) -> Alignment:
    """Similarity from ``scan`` (its own units) onto the reference skin ``ref`` (mm, standard frame).

    ``face_mask`` (faces of ``ref``) marks the face region used for coverage; ``unit_mm`` fixes the size
    guess (None: unknown units, several scales are tried). ``landmarks(affine 4×4) -> score`` gives the face
    evidence of the not-a-head test (see fitting.fit); without it the lowest ICP cost wins.
    ``reference_landmarks`` (name → (3,) on ``ref``) enables the pose hypotheses ranked by relief evidence
    (`hypotheses.py`), the face-geometry correction and the region fits; the result then carries
    ``hypotheses`` (distinct poses, best first) and ``margin``.
    """
    if reference_landmarks is None:
        cands = _coarse(scan, ref, face_mask, unit_mm, seed)
        if landmarks is None:
            return cands[0]
        return _by_face_evidence(scan, ref, face_mask, unit_mm, cands, landmarks)
    return _HypothesisSearch(scan, ref, face_mask, unit_mm, seed=seed, landmarks=landmarks,
                             reference_landmarks=reference_landmarks, hidden_faces=hidden_faces).run()


def _by_face_evidence(scan: Surface, ref: Surface, face_mask: np.ndarray, unit_mm: float | None, cands: list,
                      landmarks) -> Alignment:
    """The previous automatic pose (kept as bench_autoinit's baseline): 4 affine refinements ranked by how many
    face landmarks find the scan."""
    for a in cands:
        a.affine = affine_refine(scan, ref, a.scan_to_std, face_mask=face_mask if FACE_FOCUS else None)
        a.face_evidence = landmarks(a.affine)
    if unit_mm:                           # a stated unit: a head far from the reference's size is the wrong unit
        sized = [a for a in cands if _SIZE_RANGE[0] <= unit_mm / a.scale <= _SIZE_RANGE[1]]
        for a in cands if not sized else []:
            a.face_evidence = 0.0
        cands = sized or cands
    return max(cands, key=lambda a: round(a.face_evidence, 2))


class _HypothesisSearch:
    """Pose hypotheses, corrected by the face's geometry and ranked by relief evidence.

    Stages: rough poses by the batched ICP, where besides the best by cost the best by relief evidence reach
    the exact stage (`rough`); the most evident distinct ones corrected by the symmetry plane and the profile
    (`correct`); unless one of them is already evident (_NOSE_SKIP), poses from the nose-tip candidates, corrected
    the same way (`nose_poses`); every corrected pose scored again and ranked (`rank`); the winner's regions
    (`finish`).
    """

    def __init__(self, scan: Surface, ref: Surface, face_mask: np.ndarray, unit_mm: float | None, *,
                 seed: int = 0, landmarks=None, reference_landmarks: dict, hidden_faces: np.ndarray | None = None):
        self.scan, self.ref, self.face_mask, self.unit_mm, self.seed = scan, ref, face_mask, unit_mm, seed
        self.hidden_faces = hidden_faces
        self.landmarks, self.reference_landmarks = landmarks, reference_landmarks
        self.evidence = PoseEvidence(ref, face_mask)
        self.rough_poses: list[Alignment] = []
        self.corrected: list[Alignment] = []      # distinct corrected poses: the rough ones, then the nose-tip ones

    def run(self) -> Alignment:
        self.rough()
        rough = [a.scan_to_std.copy() for a in self.rough_poses]   # before the correction moves them
        self.correct(self.rough_poses)
        if max((self.corrected_evidence(a) for a in self.corrected if self.sized_right(a)), default=0.0) < _NOSE_SKIP:
            self.correct(self.nose_poses(rough))
        best = self.rank()
        self.finish(best)
        return best

    def score(self, m: np.ndarray) -> float:
        return self.evidence.score(self.scan, m).score

    def rough(self) -> None:
        cands = _coarse(self.scan, self.ref, self.face_mask, self.unit_mm, self.seed, rank=self.score)
        out: list = []
        for a in cands:                       # rough poses close to a better one add nothing
            a.evidence = self.score(a.scan_to_std)
            if not any(_same_pose(a.scan_to_std, b.scan_to_std, 12.0, 12.0) for b in out):
                out.append(a)
        self.rough_poses = sorted(out, key=lambda a: -a.evidence)[:_CORRECTED]

    def nose_poses(self, rough: list[np.ndarray]) -> list[Alignment]:
        """Poses from the scan's nose-tip candidates (hypotheses.nose_starts): the most evident starts, refined
        by the exact ICP stage (a half face's forward direction is off by tens of degrees), best first; none
        within 12° and 12 mm of another or of a ``rough`` pose (4×4, before their correction)."""
        scale = self.unit_mm or float(np.median([sim.scale_of(m) for m in rough]))
        starts = nose_starts(self.scan, scale, self.reference_landmarks["prn"])
        ev = np.array([self.score(m) for m in starts])
        top: list = []
        for k in np.argsort(-ev, kind="stable"):
            if not any(_same_pose(starts[k], m, 12.0, 12.0) for m in top):
                top.append(starts[k])
            if len(top) == _NOSE_REFINED:
                break
        out = _exact_stage(self.scan, self.ref, self.face_mask, self.seed, top, np.full(len(top), _TRIM))
        for a in out:
            a.evidence = self.score(a.scan_to_std)
        out.sort(key=lambda a: -a.evidence)
        kept: list = []
        for a in out:
            if not any(_same_pose(a.scan_to_std, b, 12.0, 12.0) for b in [k.scan_to_std for k in kept] + rough):
                kept.append(a)
        return kept[:_CORRECTED]

    def correct(self, poses: list[Alignment]) -> None:
        """Symmetry plane + profile: the face's own geometry sets the pose of each of ``poses`` (in place); the
        ones not within 3° and 3 mm of an earlier corrected pose join ``corrected``."""
        shape = prof.reference_profile(self.ref, self.reference_landmarks)
        for a in poses:
            face_pose(self.scan, a, shape)
            if not any(_same_pose(a.scan_to_std, b.scan_to_std) for b in self.corrected):
                self.corrected.append(a)

    def corrected_evidence(self, a: Alignment) -> float:
        """Relief evidence of a corrected pose, lowered by its profile residual (as :meth:`rank` scores it)."""
        return corrected_evidence(self.score(a.scan_to_std), a.profile_mm)

    def sized_right(self, a: Alignment) -> bool:
        """With a stated unit, the pose's head is 0.6-1.6× the reference's size (else it is the wrong unit)."""
        return not self.unit_mm or _SIZE_RANGE[0] <= self.unit_mm / a.scale <= _SIZE_RANGE[1]

    def rank(self) -> Alignment:
        hyps = []
        for a in self.corrected:
            ev = self.evidence.score(self.scan, a.scan_to_std)
            a.evidence = corrected_evidence(ev.score, a.profile_mm)
            a.affine = a.scan_to_std
            a.face_evidence = self.landmarks(a.affine) if self.landmarks is not None else ev.score
            sized = self.sized_right(a)
            hyps.append((a, Hypothesis(a.scan_to_std.copy(), a.evidence if sized else 0.0, ev, a.profile_mm,
                                       a.symmetry.residual_mm if a.symmetry is not None else float("nan"))))
        pool = [(a, h) for a, h in hyps if h.evidence > 0 or not self.unit_mm]
        self.sized = bool(pool)
        if self.unit_mm and not pool:
            for a, _ in hyps:
                a.face_evidence = 0.0         # no head at this unit: the caller may retry with a free scale
        best, _ = max(pool or hyps, key=lambda ah: ah[0].evidence)
        ranked = distinct([h for _, h in hyps])
        best.hypotheses, best.margin = ranked, margin(ranked)
        return best

    def finish(self, best: Alignment) -> None:
        _score_at(self.scan, self.ref, self.face_mask, best, self.seed)
        if not best.median_mm <= best.final_median_mm:     # a nose-tip pose (NaN), or the face moved it closer
            best.median_mm = best.final_median_mm
        if self.landmarks is not None and self.sized:   # the not-a-head threshold: affine-refined evidence
            aff = affine_refine(self.scan, self.ref, best.scan_to_std,
                                face_mask=self.face_mask if FACE_FOCUS else None)
            best.face_evidence = max(best.face_evidence, self.landmarks(aff))
        assert best.affine is not None, "every alignment of the search has its affine refinement"
        best.regions = regions.fit_regions(self.scan, self.ref, best.affine, self.reference_landmarks)
        lm_names = list(self.reference_landmarks)
        normals = regions.smoothed_normals(self.ref, np.array([self.reference_landmarks[n] for n in lm_names]),
                                           hidden=self.hidden_faces)
        best.landmark_normals = dict(zip(lm_names, normals))


def _score_at(scan: Surface, ref: Surface, face_mask: np.ndarray, a: Alignment, seed: int) -> None:
    """Median distance at the final pose (the face correction moved it off the ICP's optimum, which stays in
    ``median_mm``: the not-a-head threshold is calibrated on that)."""
    q, qf = scan.sample(_SCHEDULE[-1][0], seed)
    p, pf = ref.sample(_SCHEDULE[-1][0], seed + 1, mask=face_mask)
    s, r, t = sim.scale_of(a.scan_to_std), a.scan_to_std[:3, :3] / sim.scale_of(a.scan_to_std), a.scan_to_std[:3, 3]
    out = _icp(scan, ref, q, scan.normals[qf], p, ref.normals[pf], np.array([s]), r[None], t[None],
               np.array([a.trim]), steps=0)
    a.final_median_mm = float(out[4][0])


def _same_pose(a: np.ndarray, b: np.ndarray, degrees: float = 3.0, mm: float = 3.0) -> bool:
    """Two poses within ``degrees`` and ``mm`` (at the face) of each other: one is enough."""
    ra, rb = a[:3, :3] / sim.scale_of(a), b[:3, :3] / sim.scale_of(b)
    ang = np.degrees(np.arccos(np.clip((np.trace(ra @ rb.T) - 1) / 2, -1, 1)))
    face = np.array([0.0, 0.0, 80.0])
    gap = np.linalg.norm(sim.apply(np.linalg.inv(a), face) - sim.apply(np.linalg.inv(b), face)) * sim.scale_of(a)
    return bool(ang < degrees and gap < mm)


def face_pose(scan: Surface, a: Alignment, shape) -> Alignment:
    """Correct a rough pose in place by the scan's symmetry plane, then by its facial profile in that plane."""
    m = a.scan_to_std
    pts, nrm = face_samples(scan, m)
    if len(pts) < 100:
        return a
    sym = find_symmetry(scan, m, pts, nrm)
    m = sym.to_midplane() @ m
    yz, _ = prof.midline(scan.mesh.vertices, scan.mesh.faces, m)
    yz = yz[(yz[:, 1] > -20.0) & (yz[:, 0] > -160.0) & (yz[:, 0] < 130.0)]   # the face side, not the back
    fit = prof.fit_profile(yz, shape.yz, shape.tip)
    if fit is not None:
        m = fit.matrix @ m
        a.profile_mm = fit.residual_mm
    a.symmetry = Symmetry(np.array([1.0, 0.0, 0.0]), 0.0, sym.residual_mm, sym.support)   # x = 0 from now on
    a.scan_to_std = m
    return a


def _coarse(scan: Surface, ref: Surface, face_mask: np.ndarray, unit_mm: float | None, seed: int,
            rank=None) -> list:
    """Batched similarity ICP over rotation × seed × scale × overlap hypotheses; the best few, best first.

    ``rank(4×4 scan → standard) -> evidence`` (higher is better): then the second stage keeps _WIDE poses and
    the exact stage gets the best by cost and the _BY_RELIEF best by that evidence."""
    q_all, qf_all = scan.sample(4000, seed)
    p_all, pf_all = ref.sample(4000, seed + 1, mask=face_mask)
    extent = float(np.linalg.norm(np.ptp(scan.mesh.vertices, axis=0)))
    if unit_mm:
        scales = np.array([0.8, 1.0, 1.25]) * unit_mm
    else:                                       # scan diagonal between a 150 mm face patch and a 900 mm bust
        scales = np.geomspace(150.0, 900.0, 5) / max(extent, 1e-12)
    ref_all = ref.sample(2000, seed + 2)[0]
    frames = (_axes(ref_all), _axes(p_all))                        # whole head, and face only (a partial scan)
    s, r, t = _starts(q_all, scales, ref_all.mean(0), radius=120.0, ref_frames=frames)
    # Two overlap guesses per start: most of the scan is head (a face, a head) or only a part (a bust).
    s, r, t = np.concatenate([s, s]), np.concatenate([r, r]), np.concatenate([t, t])
    trim = np.repeat(_TRIMS, len(s) // 2)
    searched = len(s)
    for stage, (count, steps, keep, exact) in enumerate(_SCHEDULE):   # coarse to fine: many rough, few exact
        q, qn = q_all[:count], scan.normals[qf_all[:count]]
        p, pn = p_all[:count], ref.normals[pf_all[:count]]
        s, r, t, trim, med, inl, cov = _icp(scan, ref, q, qn, p, pn, s, r, t, trim, steps, exact)
        best = np.argsort(_cost(med, inl, cov))
        if rank is not None and stage == 1:
            best = best[:_WIDE]
            ev = np.array([rank(sim.matrix(s[i], r[i], t[i])) for i in best])
            by_ev = [int(i) for i in best[np.argsort(-ev, kind="stable")] if i not in best[:keep // 2]]
            best = np.concatenate([best[:keep // 2], by_ev[:_BY_RELIEF]]).astype(int)
        elif rank is not None and stage == 2:
            best = best[:2 * keep]                # all of them go on: the relief ranks them afterwards
        else:
            best = best[:keep]
        s, r, t, trim, med, inl, cov = s[best], r[best], t[best], trim[best], med[best], inl[best], cov[best]
    return [Alignment(sim.matrix(s[i], r[i], t[i]), float(med[i]), float(min(inl[i], 1.0)), float(cov[i]),
                      searched=searched, trim=float(trim[i])) for i in range(len(s))]


def _exact_stage(scan: Surface, ref: Surface, face_mask: np.ndarray, seed: int, mats: list,
                 trim: np.ndarray) -> list:
    """The coarse search's exact last stage (_SCHEDULE[-1]) from the given poses (4×4 scan → standard)."""
    if not mats:
        return []
    count, steps, _, _ = _SCHEDULE[-1]
    q, qf = scan.sample(4000, seed)
    p, pf = ref.sample(4000, seed + 1, mask=face_mask)
    q, qn, p, pn = q[:count], scan.normals[qf[:count]], p[:count], ref.normals[pf[:count]]
    s = np.array([sim.scale_of(m) for m in mats])
    r = np.array([m[:3, :3] / sim.scale_of(m) for m in mats])
    t = np.array([m[:3, 3] for m in mats])
    s, r, t, trim, med, inl, cov = _icp(scan, ref, q, qn, p, pn, s, r, t, trim, steps, True)
    return [Alignment(sim.matrix(s[i], r[i], t[i]), float(med[i]), float(min(inl[i], 1.0)), float(cov[i]),
                      searched=len(mats), trim=float(trim[i])) for i in range(len(s))]


def affine_refine(scan: Surface, ref: Surface, scan_to_std: np.ndarray, steps: int = 12, seed: int = 3,
                  count: int = 2000, face_mask: np.ndarray | None = None) -> np.ndarray:
    """A 3×4 affine map (as 4×4) from the scan onto the reference skin, refined from a similarity by two-way
    trimmed ICP: it absorbs a longer or wider face than the reference's, so landmarks transfer closer."""
    q, qf = scan.sample(count, seed)
    p, pf = ref.sample(count, seed + 1, mask=face_mask)
    qn, pn = scan.normals[qf], ref.normals[pf]
    m = scan_to_std.copy()
    lin0 = m[:3, :3]
    for _ in range(steps):
        lin_n = np.linalg.inv(m[:3, :3]).T                        # normals transform by the inverse transpose
        x = sim.apply(m, q)
        pos, face, dist = ref.closest(x)
        nq = qn @ lin_n.T
        nq /= np.linalg.norm(nq, axis=1, keepdims=True)
        agree = (ref.normals[face] * nq).sum(1) > _COS_NORMAL
        cut = np.quantile(dist[agree], _TRIM) if agree.any() else -1.0   # no agreeing pair: none kept
        f_ok = agree & (dist <= cut)
        if face_mask is not None:                                 # only pairs on the face: features decide
            f_ok &= face_mask[face]
        med = float(np.median(dist[f_ok])) if f_ok.any() else 1.0
        y = np.linalg.solve(m[:3, :3], (p - m[:3, 3]).T).T
        qpos, qface, _ = scan.closest(y)
        back = sim.apply(m, qpos)
        nb = scan.normals[qface] @ lin_n.T
        nb /= np.linalg.norm(nb, axis=1, keepdims=True)
        b_ok = ((nb * pn).sum(1) > _COS_NORMAL) & (np.linalg.norm(back - p, axis=1) < max(2.5 * med, _FLOOR_MM))
        src = np.vstack([q[f_ok], qpos[b_ok]])
        dst = np.vstack([pos[f_ok], p[b_ok]])
        if len(src) < 50:
            break
        a = np.hstack([src, np.ones((len(src), 1))])
        sol, *_ = np.linalg.lstsq(a, dst, rcond=None)
        new = np.eye(4)
        new[:3, :3], new[:3, 3] = sol[:3].T, sol[3]
        sv = np.linalg.svd(new[:3, :3] @ np.linalg.inv(lin0), compute_uv=False)
        if sv.max() / sv.min() > 1.5 or np.linalg.det(new[:3, :3]) <= 0:
            break                                                 # keep the stretch plausible for a head
        m = new
    return m
