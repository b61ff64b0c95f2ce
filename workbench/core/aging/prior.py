"""The age shape prior: what the norm tables do not pin down follows MakeHuman's age shapes (CC0).

resources/reference/age_prior_{f,m}.npz (built by tools/build_age_prior.py) holds, for each skin vertex of the
reference (by its MakeHuman ``hm08_index``), the head's shape at 1, 10, 25 and 90 years with the size taken
out. Between the ages the shapes blend piecewise linearly, as MakeHuman's age modifier does.

The tabulated distances stay hard constraints: of the prior's change from one age to another only the part
that the landmark warp cannot express is kept (the prior's offsets minus their thin-plate interpolation from
the warp's control points), so every control point keeps its solved place and the face between them takes a
child's (or an older adult's) local shape: nose, cheeks, chin, lips, eyes.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from workbench.core.errors import InputError
from workbench.core.geometry.warp import SimilarityWarp, ThinPlateSpline
from workbench.core.paths import resource_path

STAGES = ("baby", "child", "young", "old")
SMOOTH_POINTS = 400          # skin vertices that carry the prior's residual to the bones, eyes and teeth


class AgePrior:
    """MakeHuman's age shapes on the reference skin: ``shapes`` (4, V, 3) mm at ``ages`` (4,) years."""

    def __init__(self, hm08_index: np.ndarray, ages: np.ndarray, shapes: np.ndarray):
        self.hm08_index = np.asarray(hm08_index, dtype=np.int64)
        self.ages = np.asarray(ages, dtype=float)
        self.shapes = np.asarray(shapes, dtype=float)

    def shape_at(self, age: float) -> np.ndarray:
        """(V, 3) mm: the blended shape at ``age`` (clamped to 1-90 years)."""
        a = float(np.clip(age, self.ages[0], self.ages[-1]))
        k = int(np.clip(np.searchsorted(self.ages, a) - 1, 0, len(self.ages) - 2))
        w = (a - self.ages[k]) / (self.ages[k + 1] - self.ages[k])
        return (1.0 - w) * self.shapes[k] + w * self.shapes[k + 1]

    def offsets(self, skin, age_from: float, age_to: float) -> np.ndarray | None:
        """(V_skin, 3) mm: the prior's change from ``age_from`` to ``age_to`` on ``skin`` (in its frame and size),
        or None when the skin does not derive from the reference (no MakeHuman vertex numbering)."""
        ids = skin.vertex_data.get("hm08_index") if getattr(skin, "vertex_data", None) else None
        if ids is None:
            return None
        where = {int(i): k for k, i in enumerate(self.hm08_index)}
        rows = np.array([where.get(int(i), -1) for i in np.asarray(ids)])
        if (rows < 0).any():
            return None
        start, end = self.shape_at(age_from)[rows], self.shape_at(age_to)[rows]
        to_skin = SimilarityWarp(start, skin.vertices)          # the prior's frame and size -> this head's
        return (end - start) @ (to_skin.scale * to_skin.rotation).T


@lru_cache(maxsize=2)
def load_prior(sex: str) -> AgePrior | None:
    """The bundled prior for ``sex``, or None when this installation has none."""
    if sex not in ("f", "m"):
        raise InputError(f"unknown sex {sex!r}: use f or m.")
    try:
        path = resource_path("reference", f"age_prior_{sex}.npz")
    except Exception:                            # no resources folder: aging works without a prior
        return None
    if not path.is_file():
        return None
    with np.load(path, allow_pickle=False) as data:
        return AgePrior(data["hm08_index"], data["ages"], np.stack([data[s] for s in STAGES]))


def residual(offsets: np.ndarray, skin_vertices: np.ndarray, control: np.ndarray,
             control_offsets: np.ndarray) -> np.ndarray:
    """(V, 3) mm: ``offsets`` less their thin-plate interpolation from the control points, so the residual is
    zero at every control point (the landmark warp's own business) and keeps the prior's local shape."""
    at = ThinPlateSpline(control, control + control_offsets).transform(skin_vertices) - skin_vertices
    return offsets - at


NECK_FADE_MM = 15.0           # below gnathion the prior fades out over this height (MakeHuman's neck is the body's)


def neck_fade(skin_vertices: np.ndarray, landmarks: dict) -> np.ndarray:
    """(V,) 0..1: 1 from gnathion up, 0 from NECK_FADE_MM below it."""
    gn = landmarks.get("gn")
    if gn is None:
        return np.ones(len(skin_vertices))
    return np.clip((skin_vertices[:, 1] - (gn[1] - NECK_FADE_MM)) / NECK_FADE_MM, 0.0, 1.0)


SMOOTHING_STEPS = 8          # umbrella steps over the skin: creases the landmark pins leave are smoothed out
EYE_FADE_MM = (6.0, 16.0)    # the prior fades out towards the eye fissure (en-ex): the eyeballs do not follow it


def smooth_on_skin(r: np.ndarray, faces: np.ndarray, steps: int = SMOOTHING_STEPS) -> np.ndarray:
    """(V, 3): ``r`` averaged with its mesh neighbours ``steps`` times (half its own, half theirs)."""
    import scipy.sparse as sp

    n = len(r)
    i = faces[:, [0, 1, 2, 1, 2, 0]].reshape(-1)
    j = faces[:, [1, 2, 0, 0, 1, 2]].reshape(-1)
    adj = sp.csr_matrix((np.ones(len(i)), (i, j)), shape=(n, n))
    adj.data[:] = 1.0
    deg = np.asarray(adj.sum(1)).reshape(-1)
    mean = sp.diags(1.0 / np.maximum(deg, 1.0)) @ adj
    out = r.copy()
    for _ in range(steps):
        out = 0.5 * out + 0.5 * (mean @ out)
    return out


FACE_FADE_MM = 20.0          # the prior shapes the face: it fades out behind the tragions and above glabella


def face_fade(skin_vertices: np.ndarray, landmarks: dict) -> np.ndarray:
    """(V,) 0..1: 1 on the face, 0 on the cranium (the tables' breadth, length, height and circumference shape
    it), fading over FACE_FADE_MM in front of the tragions and above glabella."""
    t = [landmarks[k] for k in ("t_r", "t_l") if k in landmarks]
    g = landmarks.get("g")
    if not t or g is None:
        return np.ones(len(skin_vertices))
    front = np.clip((skin_vertices[:, 2] - np.mean([p[2] for p in t])) / FACE_FADE_MM, 0.0, 1.0)
    below = np.clip((g[1] + FACE_FADE_MM - skin_vertices[:, 1]) / FACE_FADE_MM, 0.0, 1.0)
    return front * below


def eye_fade(skin_vertices: np.ndarray, landmarks: dict) -> np.ndarray:
    """(V,) 0..1: 0 within EYE_FADE_MM[0] of either eye fissure (segment en-ex), 1 beyond EYE_FADE_MM[1]."""
    near, far = EYE_FADE_MM
    out = np.ones(len(skin_vertices))
    for side in ("r", "l"):
        a, b = landmarks.get(f"en_{side}"), landmarks.get(f"ex_{side}")
        if a is None or b is None:
            continue
        ab = b - a
        t = np.clip((skin_vertices - a) @ ab / max(ab @ ab, 1e-9), 0.0, 1.0)
        d = np.linalg.norm(skin_vertices - (a + t[:, None] * ab), axis=1)
        out = np.minimum(out, np.clip((d - near) / (far - near), 0.0, 1.0))
    return out


PIN_FADE_MM = (2.0, 8.0)     # ... and towards the warp's other control points (the circumference tape, arc mids)


def pin_fade(skin_vertices: np.ndarray, pins: np.ndarray) -> np.ndarray:
    """(V,) 0..1: 0 within PIN_FADE_MM[0] of a pinned point, 1 beyond PIN_FADE_MM[1]."""
    if not len(pins):
        return np.ones(len(skin_vertices))
    from scipy.spatial import cKDTree

    d = cKDTree(np.asarray(pins, dtype=float)).query(skin_vertices)[0]
    near, far = PIN_FADE_MM
    return np.clip((d - near) / (far - near), 0.0, 1.0)


def plane_fade(skin_vertices: np.ndarray, planes: list) -> np.ndarray:
    """(V,) 0..1: 0 within PIN_FADE_MM[0] of a tape's plane (a point on it, its normal), 1 beyond PIN_FADE_MM[1]:
    the head circumference is cut in that plane, so the skin there keeps the solved shape."""
    out = np.ones(len(skin_vertices))
    near, far = PIN_FADE_MM
    for point, normal in planes:
        n = np.asarray(normal, dtype=float) / max(np.linalg.norm(normal), 1e-12)
        d = np.abs((skin_vertices - np.asarray(point, dtype=float)) @ n)
        out = np.minimum(out, np.clip((d - near) / (far - near), 0.0, 1.0))
    return out


MAX_PRIOR_MM = 6.0           # the prior shapes the face between the landmarks by at most this; more is the tables'


def clip_length(r: np.ndarray, limit: float) -> np.ndarray:
    """(V, 3): ``r`` with every row longer than ``limit`` mm shortened to it."""
    n = np.linalg.norm(r, axis=1, keepdims=True)
    return r * np.minimum(1.0, limit / np.maximum(n, 1e-12))


def keep_landmarks(r: np.ndarray, corners: np.ndarray, barycentric: np.ndarray, passes: int = 4) -> None:
    """Adjust ``r`` (V, 3) in place so no landmark moves: each landmark (a point of its triangle ``corners``
    (n, 3) vertex ids at ``barycentric`` (n, 3)) gets its triangle's least-norm correction; a few passes settle
    landmarks that share vertices."""
    w = barycentric / (barycentric ** 2).sum(1, keepdims=True)
    for _ in range(passes):
        moved = np.einsum("nk,nkd->nd", barycentric, r[corners])
        np.add.at(r, corners.reshape(-1), -(w[:, :, None] * moved[:, None, :]).reshape(-1, 3))




class ResidualWarp:
    """x -> x + the residual, smoothly interpolated from ``SMOOTH_POINTS`` skin vertices: the bones follow the
    skin's new local shape (tissue depths kept); ``held`` points (the eyes, teeth, tongue) stay where they are."""

    def __init__(self, skin_vertices: np.ndarray, r: np.ndarray, *, held: np.ndarray | None = None, seed: int = 0):
        rng = np.random.default_rng(seed)
        n = len(skin_vertices)
        pick = rng.choice(n, min(SMOOTH_POINTS, n), replace=False)
        src, dst = [skin_vertices[pick]], [skin_vertices[pick] + r[pick]]
        if held is not None and len(held):
            held = np.asarray(held, dtype=float)
            src.append(held)
            dst.append(held)
        self._tps = ThinPlateSpline(np.vstack(src), np.vstack(dst), smoothing=1.0)

    def transform(self, points) -> np.ndarray:
        return self._tps.transform(np.asarray(points, dtype=float))
