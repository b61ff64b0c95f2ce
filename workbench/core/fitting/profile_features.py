"""Features of the scan's own relief, seen from the front of the standard frame: the bulges and hollows of the
midline profile (glabella, nasal bridge, nose tip, columella base, upper lip, mouth fissure, lower lip), the
mouth fissure's ends, the brow's bulge over each eye and the inner eye corners' pits.

An automatic fit anchors its landmarks on them (fit.py), and the self-check compares the fitted nose tip and
mouth with the scan's (confidence.py): a correspondence that slid along a smooth face mask (a mouth put on the
lower lip, a brow 10 mm high) still lies on the scan, but its features do not lie on the scan's. Rays and
1-D extrema, not curvature: a scan's noise and holes move an extremum of the smoothed relief little.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter, gaussian_filter1d, maximum_filter1d

from workbench.core.fitting.surface import Surface
from workbench.core.geometry.mesh import ArrayKeyedCache, Mesh

STEP_MM = 0.25            # the profile is sampled this far apart in height
SMOOTH_MM = 0.75          # relief smoothed over this (σ): scan noise makes no extremum
PROMINENCE_MM = 0.6       # a bulge or hollow stands out of the lower of its flanks by this much
CORNER_PROMINENCE_MM = 0.1   # the mouth fissure is followed sideways while its hollow is this deep
FLANK_MM = 8.0            # the flanks a bulge or hollow must stand out of, above and below
GAP_MM = 6.0              # a ray hitting this far behind the relief within ±GAP_MM went into the mouth
FISSURE_FLANK_MM = 3.0    # the mouth fissure's crease stands out within this (the sulcus only over more)
REACH_MM = 12.0           # a feature is matched to the scan's nearest one of its kind within this height
# The relief is read with the face turned about x so that the reference's sellion–pogonion line leans back this
# far from the rays' vertical: a bulge or hollow of 0.5 mm is an extremum of depth only relative to a viewing
# direction, and the Frankfurt plane (ear and orbit) sets the face's lean differently from head to head (the
# build 1.0 reference leant 9.1°, the calibrated one 15°, and a mask's smooth lips vanished on the slope).
FACE_LEAN_DEG = 9.0
# Midline features, top down: kind +1 a bulge (most forward), -1 a hollow (deepest).
FEATURES = (("glabella", +1), ("bridge", -1), ("nose tip", +1), ("columella base", -1), ("upper lip", +1),
            ("mouth", -1), ("lower lip", +1))


@dataclass
class Profile:
    """The midline seen from the front: heights ``y`` (descending), depth ``z`` (NaN: no surface), the hit
    faces (−1 where none)."""

    y: np.ndarray
    z: np.ndarray
    face: np.ndarray

    @property
    def relief(self) -> np.ndarray:
        """z with the gaps bridged linearly (NaN where the profile has no surface at all)."""
        ok = np.isfinite(self.z)
        if ok.sum() < 2:
            return self.z.copy()
        k = np.arange(len(self.z))
        inside = (k >= np.flatnonzero(ok)[0]) & (k <= np.flatnonzero(ok)[-1])
        return np.where(inside, np.interp(k, np.flatnonzero(ok), self.z[ok]), np.nan)


def front_profile(surface: Surface, y_min: float, y_max: float, x: float = 0.0) -> Profile:
    """Rays from in front of the face backwards at x = 0, one per STEP_MM of height (the first surface hit)."""
    y = np.arange(y_max, y_min, -STEP_MM)
    front = float(surface.mesh.vertices[:, 2].max()) + 10.0
    o = np.column_stack([np.full(len(y), x), y, np.full(len(y), front)])
    t, face = surface.cast(o, np.tile([0.0, 0.0, -1.0], (len(y), 1)))
    z = np.where(np.isfinite(t), front - t, np.nan)
    z = _without_gaps(z)
    return Profile(y, z, np.where(np.isfinite(z), face, -1))


def _without_gaps(z: np.ndarray) -> np.ndarray:
    """NaN where a ray went between parted lips or into a nostril: a run of samples that steps back by more
    than GAP_MM from both sides (a step, not a slope: the nose's steep sides change little per sample)."""
    z = z.copy()
    ok = np.flatnonzero(np.isfinite(z))
    if len(ok) < 3:
        return z
    cuts = np.flatnonzero(np.abs(np.diff(z[ok])) > GAP_MM) + 1
    runs = np.split(ok, cuts)
    level = [float(np.median(z[r])) for r in runs]
    for k in range(1, len(runs) - 1):        # a handful of runs per profile
        if level[k] < min(level[k - 1], level[k + 1]) - GAP_MM and len(runs[k]) * STEP_MM < 25.0:
            z[runs[k]] = np.nan
    return z


def _smoothed(p: Profile, kind: int) -> np.ndarray:
    z = np.nan_to_num(p.relief, nan=float(np.nanmin(p.z)))
    return kind * gaussian_filter1d(z, SMOOTH_MM / STEP_MM, mode="nearest")


def prominence(p: Profile, idx: np.ndarray, kind: int, flank_mm: float = FLANK_MM) -> np.ndarray:
    """How far each sample ``idx`` stands out (kind +1) or in (−1) of the lower of the extreme points of its
    flanks within ``flank_mm`` above and below (not of a chord: a receding chin would hide the mouth)."""
    z = _smoothed(p, kind)
    f = max(int(flank_mm / STEP_MM), 1)
    windows = np.lib.stride_tricks.sliding_window_view(np.pad(z, f, mode="edge"), f)
    idx = np.asarray(idx, int)
    return z[idx] - np.maximum(windows[idx].min(1), windows[idx + f + 1].min(1))


def extrema(p: Profile, kind: int, window_mm: float = 3.0, prominence_mm: float = PROMINENCE_MM) -> np.ndarray:
    """Indices of bulges (kind +1) or hollows (−1) of the smoothed relief, each the extreme within
    ±``window_mm`` and standing out of the lower of its flanks by ``prominence_mm``."""
    ok = np.isfinite(p.z)
    if ok.sum() < 8:
        return np.zeros(0, int)
    z = _smoothed(p, kind)
    w = max(int(window_mm / STEP_MM), 1)
    dense = np.convolve(ok, np.ones(2 * w + 1), mode="same") >= w     # half the window has surface
    peak = np.flatnonzero((z >= maximum_filter1d(z, 2 * w + 1, mode="nearest")) & dense)
    peak = peak[(peak > w) & (peak < len(z) - w)]
    return peak[prominence(p, peak, kind) >= prominence_mm] if len(peak) else peak


@dataclass
class Lean:
    """A rotation about x (the standard frame's ear-to-ear axis) into the frame the relief is read in."""

    rot: np.ndarray

    @classmethod
    def of(cls, landmarks: dict) -> Lean:
        """The turn that leans the face's se–pg line FACE_LEAN_DEG back from vertical (none without them)."""
        if "se" not in landmarks or "pg" not in landmarks:
            return cls(np.eye(3))
        d = np.asarray(landmarks["se"], float) - np.asarray(landmarks["pg"], float)
        a = np.radians(FACE_LEAN_DEG) - np.arctan2(d[2], d[1])
        c, s = np.cos(a), np.sin(a)
        return cls(np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]))

    def to(self, points: np.ndarray) -> np.ndarray:
        return np.asarray(points, float) @ self.rot.T

    def back(self, points: np.ndarray) -> np.ndarray:
        return np.asarray(points, float) @ self.rot

    def mesh(self, mesh: Mesh) -> Mesh:
        return mesh.with_vertices(self.to(mesh.vertices))

    def surface(self, surface: Surface) -> Surface:
        return surface if np.allclose(self.rot, np.eye(3)) else surface.turned(self.rot)


@dataclass
class ReferenceFeatures:
    """The reference skin's profile features as surface points: face index and barycentric coordinates."""

    names: list
    kinds: np.ndarray
    faces: np.ndarray
    bary: np.ndarray

    def on(self, skin: Mesh) -> np.ndarray:
        return (skin.vertices[skin.faces[self.faces]] * self.bary[:, :, None]).sum(1)


_FEATURES = ArrayKeyedCache()


def reference_features(skin: Mesh, landmarks: dict) -> ReferenceFeatures:
    """:func:`_reference_features`, once per reference: a fit asks for them twice (anchors, self-check) and a
    batch for every scan; keyed by the skin's and the landmarks' bytes."""
    key = (skin.vertices, skin.faces, np.array([landmarks[n] for n in ("gn", "g", "prn")], float))
    return _FEATURES.get(key, lambda: _reference_features(skin, landmarks))


def leaned_reference_features(skin: Mesh, landmarks: dict) -> tuple[Lean, ReferenceFeatures]:
    """The reference's lean (:class:`Lean`, from its own landmarks) and its features read in that lean: what the
    fit's anchors and the self-check's profile check both start from."""
    lean = Lean.of(landmarks)
    return lean, reference_features(lean.mesh(skin), {n: lean.to(p) for n, p in landmarks.items()})


def _reference_features(skin: Mesh, landmarks: dict) -> ReferenceFeatures:
    """The FEATURES on the reference skin: the nose tip (most forward near prn); above it the deepest hollow
    (bridge) and the most forward bulge within 40 mm over that (glabella); below it the bulges and hollows
    in the order of FEATURES (columella base to chin) as they come down the profile."""
    surface = Surface(skin)
    p = front_profile(surface, landmarks["gn"][1] - 15.0, landmarks["g"][1] + 25.0)
    relief = p.relief
    tip = int(np.nanargmax(np.where(np.abs(p.y - landmarks["prn"][1]) < 10, relief, np.nan)))
    bulges, hollows = extrema(p, +1), extrema(p, -1)
    chosen = {"nose tip": tip}
    up = hollows[(hollows < tip) & (p.y[hollows] < p.y[tip] + 50.0)]
    if len(up):
        chosen["bridge"] = int(up[np.argmin(relief[up])])
        over = bulges[(bulges < chosen["bridge"]) & (p.y[bulges] < p.y[chosen["bridge"]] + 40.0)]
        if len(over):
            chosen["glabella"] = int(over[np.argmax(relief[over])])
    below = iter(FEATURES[FEATURES.index(("columella base", -1)):])
    name, kind = next(below)
    for i, k in sorted([(i, +1) for i in bulges if i > tip] + [(i, -1) for i in hollows if i > tip]):
        if k != kind:
            continue
        chosen[name] = int(i)
        nxt = next(below, None)
        if nxt is None:
            break
        name, kind = nxt
    names = [n for n, _ in FEATURES if n in chosen]
    idx = np.array([chosen[n] for n in names], int)
    kinds = np.array([dict(FEATURES)[n] for n in names])
    pts, faces, _ = surface.closest(np.column_stack([np.zeros(len(idx)), p.y[idx], relief[idx]]))
    bary = surface.barycentric(faces, pts)
    return ReferenceFeatures(names, kinds, faces, bary)


@dataclass
class FeatureMatch:
    """One reference feature where the fit put it (``fitted``) and the scan's nearest of its kind (``found``,
    None: the scan has no profile there or no such feature within REACH_MM); ``offset`` in mm (NaN / inf)."""

    name: str
    fitted: np.ndarray
    found: np.ndarray | None
    offset: float


def match_features(ref: ReferenceFeatures, fitted_skin: Mesh, scan: Surface) -> list[FeatureMatch]:
    """Per reference feature: where the fit put it and the scan's nearest feature of the same kind within
    REACH_MM (for the mouth: the sharpest hollow there); NaN: the scan has (almost) no midline there, inf: it
    has relief but no such feature."""
    at = ref.on(fitted_skin)
    out = []
    for name, kind, q in zip(ref.names, ref.kinds, at):
        # the vertical line through the fitted feature: a face's midline need not lie on x = 0 exactly
        p = front_profile(scan, q[1] - REACH_MM - FLANK_MM, q[1] + REACH_MM + FLANK_MM, x=float(q[0]))
        near = np.abs(p.y - q[1]) <= REACH_MM
        if not near.any() or np.isfinite(p.z[near]).mean() < 0.8:
            out.append(FeatureMatch(name, q, None, float("nan")))
            continue
        found = extrema(p, kind)
        cand = found[np.abs(p.y[found] - q[1]) <= REACH_MM]
        if not len(cand):
            out.append(FeatureMatch(name, q, None, float("inf")))
            continue
        relief = p.relief
        d = np.hypot(p.y[cand] - q[1], relief[cand] - q[2])
        # the fissure is the sharpest hollow near the mouth (lips meet in a crease; the sulcus below is broad)
        k = cand[int(np.argmax(prominence(p, cand, kind, FISSURE_FLANK_MM)))] if name == "mouth" else \
            cand[int(np.argmin(d))]
        out.append(FeatureMatch(name, q, np.array([q[0], p.y[k], relief[k]]), float(d[cand == k][0])))
    return out


def mouth_corners(scan: Surface, mouth: np.ndarray, out_to: np.ndarray, step: float = 0.5) -> np.ndarray | None:
    """(2, 3) the ends of the mouth fissure, right (−x) then left, followed from the midline hollow ``mouth``
    (0, y, z) sideways no farther than ``out_to`` (the x of each side's end as proposed): in each vertical line
    the hollow nearest the last one's height; the fissure ends where its hollow fades (under
    CORNER_PROMINENCE_MM) or jumps in height. None when a side has no fissure at all."""
    ys = np.arange(mouth[1] + 8.0, mouth[1] - 8.0, -STEP_MM)
    front = float(scan.mesh.vertices[:, 2].max()) + 10.0
    out = []
    for side, limit in zip((-1.0, 1.0), np.abs(np.asarray(out_to, float))):
        xs = np.arange(step, limit + step / 2, step)
        gx, gy = np.meshgrid(side * xs, ys, indexing="ij")
        o = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, front)])
        t, face = scan.cast(o, np.tile([0.0, 0.0, -1.0], (len(o), 1)))
        z = np.where(np.isfinite(t), front - t, np.nan).reshape(gx.shape)
        last_y, end = mouth[1], None
        for k in range(len(xs)):                    # one vertical line per step sideways (a few dozen)
            line = Profile(ys, _without_gaps(z[k]), face.reshape(gx.shape)[k])
            h = extrema(line, -1, window_mm=2.0, prominence_mm=CORNER_PROMINENCE_MM)
            h = h[np.abs(ys[h] - last_y) <= 1.5]
            if not len(h):
                break
            j = h[np.argmin(np.abs(ys[h] - last_y))]
            last_y, end = ys[j], np.array([side * xs[k], ys[j], line.relief[j]])
        if end is None:
            return None
        out.append(end)
    return np.array(out)


def nearest_on_line(scan: Surface, point: np.ndarray, kind: int, reach: float = REACH_MM) -> np.ndarray | None:
    """The bulge (kind +1) or hollow (−1) of the vertical line x = point's x nearest ``point`` within ``reach``
    of its height (the brow's bulge over the pupil for the supraorbital point); None if there is none."""
    p = front_profile(scan, point[1] - reach - FLANK_MM, point[1] + reach + FLANK_MM, x=float(point[0]))
    near = np.abs(p.y - point[1]) <= reach
    if not near.any() or np.isfinite(p.z[near]).mean() < 0.8:
        return None
    cand = extrema(p, kind)
    cand = cand[np.abs(p.y[cand] - point[1]) <= reach]
    if not len(cand):
        return None
    k = cand[np.argmin(np.hypot(p.y[cand] - point[1], p.relief[cand] - point[2]))]
    return np.array([point[0], p.y[k], p.relief[k]])


def deepest_near(scan: Surface, point: np.ndarray, reach: float = 6.0, step: float = 0.5) -> np.ndarray | None:
    """The deepest point (least z seen from the front, smoothed over SMOOTH_MM) within ``reach`` of ``point``
    in x and y: the inner eye corner's pit. None if the scan has a gap there or the deepest point lies on the
    window's edge (no pit, only a slope)."""
    g = np.arange(-reach, reach + step / 2, step)
    gx, gy = np.meshgrid(point[0] + g, point[1] + g, indexing="ij")
    front = float(scan.mesh.vertices[:, 2].max()) + 10.0
    o = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, front)])
    t, _ = scan.cast(o, np.tile([0.0, 0.0, -1.0], (len(o), 1)))
    z = (front - t).reshape(gx.shape)
    if not np.isfinite(z).all():
        return None
    zs = gaussian_filter(z, SMOOTH_MM / step, mode="nearest")
    i, j = np.unravel_index(np.argmin(zs), zs.shape)
    if i in (0, len(g) - 1) or j in (0, len(g) - 1):
        return None
    return np.array([gx[i, j], gy[i, j], z[i, j]])
