"""Pose hypotheses ranked by evidence a wrong pose cannot fake: the face's relief.

A face mask fits the back of a head, a cheek or an upside-down face almost as closely as its own face (a smooth
bowl fits a smooth bowl), so distances alone do not tell the poses apart. The relief does: the height of the
surface over the mean surface around it (``RELIEF_MM``), positive on the nose ridge and tip, the brows, lips and
chin, negative in the eye sockets, beside the nose and at the mouth corners. Under the right pose the scan's
relief at each reference face sample agrees with the reference's (correlation near 1); under a wrong one it is
unrelated (near 0) or reversed. The relief is also mirror-symmetric about the right pose's midplane.

Vectorised: area-uniform samples, a k-d tree's sparse distance matrix for the Gaussian-weighted neighbourhood
means, one k-d tree query per hypothesis.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import sparse
from scipy.spatial import cKDTree

from workbench.core.fitting.surface import Surface
from workbench.core.geometry import similarity as sim

RELIEF_MM = 20.0          # neighbourhood radius (reference mm): the size of a nose, an eye socket
PAIR_MM = 6.0             # a reference sample pairs with the scan's nearest sample this close (reference mm)
ONE_SIDED = 0.35          # a neighbourhood whose mean lies this far sideways (× radius) is cut by an edge
_SAMPLES = 3000
_COS_NORMAL = 0.5         # paired samples face the same way (within 60°)
DISTINCT_DEG, DISTINCT_MM = 12.0, 12.0   # hypotheses closer than this are the same pose
NOSE_MM = 35.0            # relief radius at which the nose tip is the most prominent point of a head (mm; at 25
#                           the ears win on a whole head)
FORWARD_MM = 45.0         # the face's forward direction: the mean normal this far around the nose tip (mm)
_TIPS, _TURNS = 3, 12     # nose-tip candidates (most prominent first) × turns about the forward direction


@dataclass
class Relief:
    """Surface samples (N, 3) in their mesh's units, smoothed unit normals (N, 3), relief (N,) in the same units
    (height over the neighbourhood's weighted mean, along the normal) and ``reliable`` (N,) bool: the
    neighbourhood is not cut by the surface's edge or a hole."""

    points: np.ndarray
    normals: np.ndarray
    values: np.ndarray
    reliable: np.ndarray
    tree: cKDTree = field(repr=False)


def relief(surface: Surface, radius: float, *, count: int = _SAMPLES, seed: int = 21,
           mask: np.ndarray | None = None) -> Relief:
    """Relief of ``surface`` at ``count`` area-uniform samples; ``radius`` in the surface's units."""
    pts, faces = surface.sample(count, seed, mask=mask) if mask is not None else surface.sample(count, seed)
    tree = cKDTree(pts)
    dist = tree.sparse_distance_matrix(tree, radius, output_type="coo_matrix")
    w = np.exp(-0.5 * (dist.data / (0.5 * radius)) ** 2)
    n = len(pts)
    wm = sparse.csr_matrix((w, (dist.row, dist.col)), shape=(n, n)) + sparse.identity(n, format="csr")
    total = np.asarray(wm.sum(1)).ravel()
    mean = (wm @ pts) / total[:, None]
    nrm = wm @ surface.normals[faces]
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
    off = pts - mean
    height = (off * nrm).sum(1)
    side = np.linalg.norm(off - height[:, None] * nrm, axis=1)
    return Relief(pts, nrm, height, side < ONE_SIDED * radius, tree)


@dataclass
class Evidence:
    """How well a pose explains the scan as a face: ``score`` = relief correlation × √coverage (0..1)."""

    score: float
    correlation: float      # Pearson correlation of the reference's and the scan's relief at paired samples
    coverage: float         # fraction of the reference face samples paired with a reliable scan sample
    mirror: float           # correlation of the scan's relief with itself mirrored in the pose's plane x = 0


class PoseEvidence:
    """The reference face's relief, computed once; :meth:`score` judges one pose of one scan."""

    def __init__(self, ref: Surface, face_mask: np.ndarray, *, count: int = _SAMPLES):
        self.ref = relief(ref, RELIEF_MM, count=count, mask=face_mask)
        keep = self.ref.reliable
        self.points, self.normals, self.values = self.ref.points[keep], self.ref.normals[keep], self.ref.values[keep]
        self._scan: dict = {}

    def scan_relief(self, scan: Surface, scale: float) -> Relief:
        """The scan's relief at the neighbourhood size RELIEF_MM under ``scale`` (scan units → mm), cached per
        10 % of scale (hypotheses of one unit share one)."""
        key = (id(scan), int(np.round(np.log(scale) / np.log(1.1))))
        if key not in self._scan:
            self._scan = {k: v for k, v in self._scan.items() if k[0] == id(scan)}
            self._scan[key] = relief(scan, RELIEF_MM / (1.1 ** key[1]))
        return self._scan[key]

    def score(self, scan: Surface, scan_to_std: np.ndarray) -> Evidence:
        s = sim.scale_of(scan_to_std)
        rel = self.scan_relief(scan, s)
        inv = np.linalg.inv(scan_to_std)
        y = sim.apply(inv, self.points)                         # reference face samples in the scan's frame
        d, i = rel.tree.query(y, distance_upper_bound=PAIR_MM / s)
        found = np.isfinite(d)
        i = np.minimum(i, len(rel.points) - 1)
        rot = scan_to_std[:3, :3] / s
        agree = (rel.normals[i] @ rot.T * self.normals).sum(1) > _COS_NORMAL
        ok = found & agree & rel.reliable[i]
        coverage = float(ok.mean())
        corr = _correlation(self.values[ok], rel.values[i[ok]] * s)
        mirror = self._mirror(rel, scan_to_std)
        return Evidence(float(max(corr, 0.0) * np.sqrt(coverage)), corr, coverage, mirror)

    @staticmethod
    def _mirror(rel: Relief, scan_to_std: np.ndarray) -> float:
        """Correlation of the relief with its mirror image in the pose's midplane (1: symmetric about it)."""
        m = np.diag([-1.0, 1.0, 1.0, 1.0]) @ scan_to_std
        back = sim.apply(np.linalg.inv(scan_to_std) @ m, rel.points)     # each sample's mirror image, scan frame
        s = sim.scale_of(scan_to_std)
        d, i = rel.tree.query(back, distance_upper_bound=0.5 * PAIR_MM / s)
        ok = np.isfinite(d) & rel.reliable & rel.reliable[np.minimum(i, len(rel.points) - 1)]
        return _correlation(rel.values[ok], rel.values[np.minimum(i, len(rel.points) - 1)][ok])


def _correlation(a: np.ndarray, b: np.ndarray) -> float:
    if len(a) < 30:
        return 0.0
    a, b = a - a.mean(), b - b.mean()
    den = np.sqrt((a * a).sum() * (b * b).sum())
    return float((a * b).sum() / den) if den > 0 else 0.0


def nose_starts(scan: Surface, scale: float, ref_tip: np.ndarray, *, tips: int = _TIPS,
                turns: int = _TURNS) -> list[np.ndarray]:
    """Poses (4×4 scan → standard frame at ``scale``, scan units → mm) from the scan's own geometry: its most
    prominent points (relief at NOSE_MM) as the nose tip on ``ref_tip``, the mean normal around each as forward,
    and ``turns`` rotations about it (the symmetry plane then sets the roll). Independent of the ICP's
    poses, so a face mask that the ICP lays onto the back of the head still gets its own face's pose."""
    rel = relief(scan, NOSE_MM / scale, seed=23)
    order = np.flatnonzero(rel.reliable)[np.argsort(-rel.values[rel.reliable], kind="stable")]
    chosen: list[int] = []
    for i in order:                                   # most prominent first, 30 mm apart
        if all(np.linalg.norm(rel.points[i] - rel.points[j]) * scale > 30.0 for j in chosen):
            chosen.append(int(i))
        if len(chosen) == tips:
            break
    out = []
    for i in chosen:
        near = rel.tree.query_ball_point(rel.points[i], FORWARD_MM / scale)
        fwd = rel.normals[near].sum(0)
        fwd /= max(np.linalg.norm(fwd), 1e-12)
        u = np.cross(fwd, [1.0, 0.0, 0.0] if abs(fwd[0]) < 0.9 else [0.0, 1.0, 0.0])
        u /= np.linalg.norm(u)
        w = np.cross(fwd, u)
        for a in np.arange(turns) * 2 * np.pi / turns:
            up = np.cos(a) * u + np.sin(a) * w
            rot = np.array([np.cross(up, fwd), up, fwd])        # rows: scan directions of x, y, z
            out.append(sim.matrix(scale, rot, ref_tip - scale * rot @ rel.points[i]))
    return out


@dataclass
class Hypothesis:
    """One distinct candidate pose: 4×4 scan → standard frame and its evidence (higher is better)."""

    scan_to_std: np.ndarray
    evidence: float
    relief: Evidence | None = None
    profile_mm: float = float("nan")     # facial profile residual at this pose (mm)
    symmetry_mm: float = float("nan")    # mirror ICP residual at this pose (mm)


def same_pose(a: np.ndarray, b: np.ndarray, degrees: float = DISTINCT_DEG, mm: float = DISTINCT_MM) -> bool:
    """Two poses (scan → standard) within ``degrees`` and ``mm`` (at the face) of each other: one is enough."""
    ra, rb = a[:3, :3] / sim.scale_of(a), b[:3, :3] / sim.scale_of(b)
    ang = np.degrees(np.arccos(np.clip((np.trace(ra @ rb.T) - 1) / 2, -1, 1)))
    face = np.array([0.0, 0.0, 80.0])
    gap = np.linalg.norm(sim.apply(np.linalg.inv(a), face) - sim.apply(np.linalg.inv(b), face)) * sim.scale_of(a)
    return bool(ang < degrees and gap < mm)


def distinct(hypotheses: list[Hypothesis]) -> list[Hypothesis]:
    """Best first, one per pose: a hypothesis close to a better one is dropped."""
    out: list[Hypothesis] = []
    for h in sorted(hypotheses, key=lambda h: -h.evidence):
        if not any(same_pose(h.scan_to_std, o.scan_to_std) for o in out):
            out.append(h)
    return out


PROFILE_MM = 2.0          # a facial profile residual this large (mm) divides a corrected pose's evidence by e
_NO_PROFILE_MM = 3.0      # residual counted for a pose whose midline gives no profile


def corrected_evidence(relief_score: float, profile_mm: float) -> float:
    """Evidence of a pose after the symmetry and profile correction: the relief score, lowered by the profile
    residual (an upside-down face correlates in relief but its profile does not fit)."""
    p = profile_mm if np.isfinite(profile_mm) else _NO_PROFILE_MM
    return float(relief_score * np.exp(-p / PROFILE_MM))


def margin(hypotheses: list[Hypothesis]) -> float:
    """Evidence gap between the best and the second-best distinct pose (the best's own evidence if alone)."""
    if not hypotheses:
        return 0.0
    return float(hypotheses[0].evidence - (hypotheses[1].evidence if len(hypotheses) > 1 else 0.0))
