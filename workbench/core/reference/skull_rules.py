"""Rule-based placement of the 22 skull landmarks on the cranium and mandible (standard frame, Frankfurt).

As for the skin (reference_landmarks.py): explicit rules, right side first, left by mirroring and snapping,
midline points on x = 0. The rules are listed in docs/reference-head.md.
"""
from __future__ import annotations

import numpy as np

from workbench.core.errors import LandmarkError
from workbench.core.geometry.mesh import Mesh, closest_points
from workbench.core.reference.landmark_rules import turning_point
from workbench.core.reference.surface_probe import Probe, front_profile, local_extrema

SKULL_MIDLINE = ("vertex", "glabella", "nasion", "rhinion", "subspinale", "prosthion", "supramentale",
                 "pogonion", "menton", "opisthocranion")
SKULL_BILATERAL = ("euryon", "frontotemporale", "orbitale", "porion", "zygion", "gonion")
SKULL_NAMES = SKULL_MIDLINE + tuple(f"{c}_{s}" for c in SKULL_BILATERAL for s in ("r", "l"))
ON_MANDIBLE = ("supramentale", "pogonion", "menton", "gonion_r", "gonion_l")

UPPER_INCISOR_CROWN = 10.5   # mm: prosthion lies this far above the upper incisal edge (crown height)
LOWER_INCISOR_CROWN = 9.0    # mm: the lower alveolar crest lies this far below the lower incisal edge
FT_ABOVE_GLABELLA = 20.0     # mm, as for the skin frontotemporale
APERTURE_JUMP = 8.0
PORION_BEHIND_CONDYLE = 12.0  # mm: the external meatus lies just behind the condyle (judgement, see docs)
PORION_ABOVE_CONDYLE = 3.0    # mm: and its upper rim a little above the condyle's top


def mesh_of(name: str) -> str:
    return "mandible" if name in ON_MANDIBLE else "skull"


def _midline(p: np.ndarray) -> np.ndarray:
    return np.array([0.0, p[1], p[2]])


def cranium_midline(probe: Probe, skull: Mesh) -> dict:
    v = skull.vertices
    out = {}
    mid = np.abs(v[:, 0]) < 5
    top = v[mid][np.argmax(v[mid, 1])]
    out["vertex"] = probe.from_above([[0.0, top[2]]])[0]
    prof = front_profile(probe, v[:, 1].min(), top[1] - 5, step=0.25)
    y, z = prof[:, 1], prof[:, 2]
    # Glabella: the most anterior point of the upper half of the profile (the face's lower half holds the nasal
    # bones and teeth, which project further).
    upper = np.flatnonzero(y > 0.5 * (y.max() + y.min()))
    i_g = upper[np.argmax(z[upper])]
    out["glabella"] = prof[i_g]
    # Rhinion: walking down from glabella past the nasal bones' most forward point, the last point before the
    # profile sinks APERTURE_JUMP mm within 3 mm of height (the edge of the piriform aperture).
    step = 0.25
    n3 = int(3.0 / step)
    down = np.flatnonzero(y < y[i_g])
    nasal = down[(y[down] > y[i_g] - 60)]
    i_tip = nasal[np.argmax(np.where(y[nasal] < y[i_g] - 15, z[nasal], -np.inf))]
    cand = np.flatnonzero((np.arange(len(y)) >= i_tip) & (np.arange(len(y)) < len(y) - n3))
    drop = z[cand] - z[cand + n3]
    sink = cand[drop > APERTURE_JUMP]
    if not len(sink):
        raise LandmarkError("the piriform aperture was not found on the reference skull's midline profile.")
    i_rh = int(sink[0])
    out["rhinion"] = prof[i_rh]
    # Nasion: deepest point of the profile between glabella and the nasal bones' tip.
    seg = np.flatnonzero((y < y[i_g]) & (y > y[i_tip]))
    out["nasion"] = prof[seg[np.argmin(z[seg])]]
    # The aperture: samples below rhinion lying APERTURE_JUMP behind it (the ray meets the septum or nothing).
    after = np.arange(i_rh + 1, len(y))
    inside = after[z[after] < z[i_rh] - APERTURE_JUMP]
    run = inside[np.r_[True, np.diff(inside) <= int(2.0 / step)].cumprod().astype(bool)] if len(inside) else inside
    i_floor = int(run[-1]) if len(run) else i_rh          # the first run of deep samples: the aperture
    # Below the aperture: the maxilla down to the upper incisal edge (the lowest frontal hit of the cranium).
    maxilla = np.flatnonzero((np.arange(len(y)) > i_floor) & (z > z[i_rh] - 30))
    maxilla = maxilla[np.r_[True, np.diff(maxilla) == 1].cumprod().astype(bool)]   # contiguous run only
    y_inc = y[maxilla].min()
    i_pr = maxilla[np.argmin(np.abs(y[maxilla] - (y_inc + UPPER_INCISOR_CROWN)))]
    out["prosthion"] = prof[i_pr]
    # Subspinale (point A): the deepest point between the aperture's floor and prosthion.
    seg = maxilla[y[maxilla] > y[i_pr]]
    out["subspinale"] = prof[seg[np.argmin(z[seg])]] if len(seg) else prof[maxilla[0]]
    back = v[mid & (v[:, 2] < v[:, 2].mean())]
    far = back[np.argmax(np.linalg.norm(back - out["glabella"], axis=1))]
    out["opisthocranion"] = probe.first_hit(np.array([[0.0, far[1], -500.0]]), (0, 0, 1.0))[0]
    return {k: _midline(p) for k, p in out.items()}


def mandible_midline(probe: Probe, mandible: Mesh) -> dict:
    v = mandible.vertices
    mid = np.abs(v[:, 0]) < 5
    prof = front_profile(probe, v[mid, 1].min() - 2, v[mid, 1].max() + 2, step=0.25)
    prof = prof[prof[:, 2] > np.percentile(v[:, 2], 70)]
    y, z = prof[:, 1], prof[:, 2]
    top = y.max()                                               # lower incisal edge
    crest = top - LOWER_INCISOR_CROWN
    # Supramentale: the first depth minimum below the alveolar crest; pogonion: the most forward point below it.
    below = np.flatnonzero(y < crest)
    mins = local_extrema(z[below], "min", window=8)
    i_b = below[mins[0]] if len(mins) else below[np.argmin(z[below])]
    chin = np.flatnonzero(y < y[i_b])
    i_pg = chin[np.argmax(z[chin])]
    out = {"pogonion": prof[i_pg], "supramentale": prof[i_b]}
    low = v[mid][np.argmin(v[mid, 1])]
    out["menton"] = probe.from_below([[0.0, low[2]]])[0]
    return {k: _midline(p) for k, p in out.items()}


def orbitale_right(probe: Probe, skull: Mesh, glabella: np.ndarray) -> np.ndarray:
    """Lowest point of the right orbit's lower rim: frontal rays that sink deep into the orbit mark its opening."""
    xs = np.arange(-55.0, -8.0, 0.5)
    ys = np.arange(glabella[1] - 60.0, glabella[1] + 5.0, 0.5)
    gx, gy = np.meshgrid(xs, ys)
    hits = probe.from_front(np.column_stack([gx.ravel(), gy.ravel()]))
    depth = np.where(np.isfinite(hits[:, 2]), hits[:, 2], -1e3).reshape(gx.shape)
    rim_z = np.percentile(depth[depth > -1e3], 90)
    hole = depth < rim_z - 25.0
    from scipy import ndimage

    lab, n = ndimage.label(hole)
    if n == 0:
        raise LandmarkError("the right orbit was not found on the reference skull.")
    # The orbit: the largest deep region whose centre lies within the orbit's expected height band.
    sizes = ndimage.sum(hole, lab, range(1, n + 1))
    k = int(np.argmax(sizes)) + 1
    rows, cols = np.nonzero(lab == k)
    low_row = rows.min()
    c = cols[rows == low_row][len(cols[rows == low_row]) // 2]
    below = hits.reshape(gx.shape + (3,))[max(low_row - 1, 0), c]
    return below


def porion_right(probe: Probe, skull: Mesh, condyle_top: np.ndarray) -> np.ndarray:
    """Right porion. The OpenSim cranium models no ear canal, so the meatus is placed where it lies relative to
    the mandibular condyle: PORION_BEHIND_CONDYLE behind and PORION_ABOVE_CONDYLE above the condyle's top,
    on the lateral bone surface seen from the side."""
    yz = [[condyle_top[1] + PORION_ABOVE_CONDYLE, condyle_top[2] - PORION_BEHIND_CONDYLE]]
    hit = probe.from_side(yz, side=-1.0)[0]
    if not np.isfinite(hit).all():
        raise LandmarkError("no bone found beside the right condyle for porion.")
    return hit


def place_skull_landmarks(skull: Mesh, mandible: Mesh, condyles: np.ndarray) -> dict:
    """name -> (3,) position for the 22 skull landmarks. ``condyles``: (2, 3) right, left condyle tops."""
    probe_s, probe_m = Probe(skull), Probe(mandible)
    out = cranium_midline(probe_s, skull)
    out.update(mandible_midline(probe_m, mandible))
    v, mv = skull.vertices, mandible.vertices
    right = {}
    right["orbitale"] = orbitale_right(probe_s, skull, out["glabella"])
    right["porion"] = porion_right(probe_s, skull, condyles[0])
    sel = (v[:, 0] < 0) & (v[:, 1] > right["porion"][1] + 20)
    right["euryon"] = v[sel][np.argmin(v[sel, 0])]
    arch = (v[:, 0] < 0) & (v[:, 1] < right["orbitale"][1] + 2) & (v[:, 1] > right["orbitale"][1] - 30) \
        & (v[:, 2] > right["porion"][2]) & (v[:, 2] < right["orbitale"][2])
    right["zygion"] = v[arch][np.argmin(v[arch, 0])]
    right["frontotemporale"] = turning_point(skull, out["glabella"][1] + FT_ABOVE_GLABELLA)
    # Gonion: the point of the right mandibular angle farthest down and back (bisector of ramus and base).
    side = mv[:, 0] < -20
    score = -(mv[side, 1] + mv[side, 2])
    right["gonion"] = mv[side][np.argmax(score)]
    for k, p in right.items():
        out[f"{k}_r"] = p
        out[f"{k}_l"] = p * np.array([-1.0, 1.0, 1.0])
    snapped: dict[str, np.ndarray] = {}
    for part, mesh in (("skull", skull), ("mandible", mandible)):
        names = [n for n in SKULL_NAMES if mesh_of(n) == part]
        _, _, pos = closest_points(mesh, np.array([out[n] for n in names]))
        snapped.update(zip(names, pos))
    return {n: snapped[n] for n in SKULL_NAMES}
