"""Rule-based placement of the 60 skin landmarks on the reference head (standard frame, Frankfurt horizontal).

Every landmark comes from an explicit geometric rule (an extreme point, a profile extremum, a ray probe, a
feature region of the MakeHuman topology), never from typed coordinates; docs/reference-head.md lists the rules.
Rules are evaluated on the subject's right side; the left landmark is the mirror image, snapped to the
(symmetric) skin, so pairs are mirror images by construction. Midline landmarks are placed on x = 0.
"""
from __future__ import annotations

import numpy as np

from workbench.core.errors import LandmarkError
from workbench.core.geometry.mesh import Mesh, closest_points
from workbench.core.reference.surface_probe import Probe, front_profile, local_extrema

MIDLINE = ("v", "g", "n", "se", "prn", "c'", "sn", "ls", "sto", "li", "sl", "pg", "gn", "op")
BILATERAL = ("eu", "ft", "sci", "os", "en", "ex", "ps", "pi", "or", "pu", "zy", "go", "al", "ac", "sbal",
             "cph", "ch", "t", "sa", "sba", "pra", "pa", "mf")
SKIN_NAMES = MIDLINE + tuple(f"{c}_{s}" for c in BILATERAL for s in ("r", "l"))

# Documented judgement where the surface alone does not fix a point (see docs/reference-head.md).
CHIN_DEPTH = 40.0           # mm behind labiale inferius still counted as chin (not throat) for gnathion
SE_TO_N_MIN = 1.0           # mm: n at least this far above se, g at least twice that (a nearly straight profile)
NASION_FRACTION = 0.35      # n lies this far from se towards g along the profile height (n over the suture)
ORBITALE_BELOW_PI = 9.0     # mm: the infraorbital rim lies about 9 mm below the lower lid margin
MF_X_FRACTION = 0.55        # mf lies at 55 % of en's distance from the midline (mf-mf ≈ 0.55 en-en)
MF_ABOVE_EN = 5.0           # mm above the endocanthion level
FT_ABOVE_G = 20.0           # mm: frontotemporale is sought on the horizontal section this far above glabella
LIP_EDGE = 0.5              # the red lip ends where MPFB's lips texture mask (0..1) falls below one half
CREASE_MM = 0.5            # mm: the lids' meeting crease, deeper than the mean of the lid skin around it by this
CREASE_SPAN = 2.0           # mm above and below the crease where that lid skin is taken
CPH_X_FRACTION = 0.22       # philtrum column at 22 % of the mouth half-width
CPH_SEARCH_ABOVE_LS = 6.0   # mm: the Cupid's bow peak is sought up to this far above ls
SCI_ABOVE_OS = 8.0          # mm: the eyebrow's upper edge above the supraorbital rim (no brows on the mesh)
TRAGION_ABOVE_CONCHA = 4.0  # mm: the tragal notch sits a little above the concha's deepest point
LID_MIDDLE = 1.0 / 3.0      # ps and pi: the middle third of the fissure's width en-ex (Farkas's "middle portion")
GO_IN_FRONT_OF_SBA = 10.0   # mm: the jaw angle lies a little in front of the ear lobe's lowest point


def _right(points: np.ndarray) -> np.ndarray:
    return points[:, 0] < 0


def _argbest(points: np.ndarray, score: np.ndarray, what: str) -> np.ndarray:
    ok = np.isfinite(score)
    if not ok.any():
        raise LandmarkError(f"reference landmark rule for {what} found no candidate points.")
    return points[np.flatnonzero(ok)[np.argmax(score[ok])]]


def midline_landmarks(probe: Probe, skin: Mesh, mouth_y: float, lips: np.ndarray) -> dict:
    """The 14 midline landmarks from the midline profile (seen from the front) and extreme points.
    ``mouth_y``: height of the mouth corners (cheilion), which fixes the band searched for stomion; ``lips``:
    (V,) 0..1, the red lips on the skin (the asset's lips texture mask at each vertex)."""
    v = skin.vertices
    mid = np.abs(v[:, 0]) < 1e-6
    top = v[mid][np.argmax(v[mid, 1])]
    out = {"v": probe.from_above([[0.0, top[2]]])[0]}
    prof = front_profile(probe, v[:, 1].min() + 5.0, top[1] - 5.0)        # y descending, front-most surface
    y, z = prof[:, 1], prof[:, 2]
    i_prn = int(np.argmax(np.where(y < out["v"][1] - 80, z, -np.inf)))   # nose tip: most anterior below the brow
    out["prn"] = prof[i_prn]
    above = np.flatnonzero((y > y[i_prn]) & (y < y[i_prn] + 50))
    i_se = above[np.argmin(z[above])]
    out["se"] = prof[i_se]
    brow = np.flatnonzero((y > y[i_se] + 2 * SE_TO_N_MIN) & (y < y[i_se] + 40))
    i_g = brow[np.argmax(z[brow])]
    out["g"] = prof[i_g]
    n_y = y[i_se] + max(NASION_FRACTION * (y[i_g] - y[i_se]), SE_TO_N_MIN)
    out["n"] = prof[np.argmin(np.abs(y - n_y))]
    # Below the nose, by bands: sto at the mouth corners' height (the middle of the oral fissure where frontal
    # rays pass between the lips, or the deepest sample there if they meet).

    def band(lo, hi):
        return np.flatnonzero((y >= lo) & (y <= hi))

    def best(idx, kind, what):
        if not len(idx):
            raise LandmarkError(f"reference landmark rule for {what} found no profile samples.")
        return int(idx[np.argmax(z[idx]) if kind == "max" else np.argmin(z[idx])])

    # The face plane for the fissure test: 15 mm behind the deepest point of the upper lip under the nose.
    i_deep = best(band(y[i_prn] - 25, y[i_prn] - 1), "min", "the upper lip")
    face_z = z[i_deep] - 15.0
    mouth = band(mouth_y - 4, mouth_y + 4)
    fissure = mouth[z[mouth] < face_z]
    lips_ = mouth[z[mouth] >= face_z]
    if len(fissure):
        edge = [max(fissure.min() - 1, 0), min(fissure.max() + 1, len(y) - 1)]
        out["sto"] = np.array([0.0, y[fissure].mean(), z[edge].mean()])
        sto_y = y[fissure].mean()
    else:
        out["sto"] = prof[best(lips_, "min", "sto")]
        sto_y = out["sto"][1]
    solid = z >= face_z
    # ls, li: the vermilion lines, where the red lip meets the skin. The smooth mesh shows no white roll; the
    # asset's own lips texture mask paints the red lips: going away from the fissure, the first profile sample
    # where the mask falls below one half.
    w = _profile_weights(skin, prof, lips)
    upper = np.flatnonzero(solid & (y > sto_y) & (y < y[i_prn]))
    lower = np.flatnonzero(solid & (y < sto_y) & (y > sto_y - 20.0))
    i_ls = _lip_edge(upper[::-1], w, "labiale superius")      # upwards from the fissure
    i_li = _lip_edge(lower, w, "labiale inferius")            # downwards from the fissure
    # sn: the columella base meets the lip where the profile turns from running back (columella) to running
    # down (lip): the point deepest behind the chord from the nose tip to labiale superius.
    i_sn = _off_chord(prof, prof[i_prn], prof[i_ls], behind=True)
    # The chin: sl is the deepest point behind the chord from li to the chin's bulge (the most prominent point
    # in front of the chord from li to the chin's lowest point); pg the most prominent point in front of the
    # chord from sl to that lowest point; gn the most anterior-inferior point below pg (where a 45° down-forward
    # tangent touches). Chords, not depth
    # alone, because the Frankfurt-level chin recedes (the most anterior chin point would sit on sl).
    v = skin.vertices
    mid = np.abs(v[:, 0]) < 1e-6
    chin = mid & (v[:, 2] > z[i_li] - CHIN_DEPTH) & (v[:, 1] < y[i_li])
    low = v[chin][np.argmin(v[chin, 1])]                            # the chin's lowest point
    i_chin = _off_chord(prof, prof[i_li], low, behind=False)           # the chin's bulge, first guess
    i_sl = _off_chord(prof, prof[i_li], prof[i_chin], behind=True)
    i_pg = _off_chord(prof, prof[i_sl], low, behind=False)
    under = chin & (v[:, 1] < prof[i_pg][1] - 2.0)
    out["gn"] = v[under][np.argmax(v[under, 2] - v[under, 1])]        # 45° tangent point below pogonion
    for name, i in (("sn", i_sn), ("ls", i_ls), ("li", i_li), ("sl", i_sl), ("pg", i_pg)):
        out[name] = prof[i]
    # c': on the columella crest halfway (in height) between subnasale and pronasale, seen from below.
    y_c = 0.5 * (out["sn"][1] + out["prn"][1])
    cands = prof[(y < y[i_prn]) & (y > out["sn"][1])]
    out["c'"] = cands[np.argmin(np.abs(cands[:, 1] - y_c))]
    # op: midline point farthest from glabella.
    back = v[mid & (v[:, 2] < out["prn"][2] - 120) & (v[:, 1] > out["prn"][1])]   # occiput, above the nose tip
    out["op"] = back[np.argmax(np.linalg.norm(back - out["g"], axis=1))]
    for k2 in out:
        out[k2] = np.array([0.0, out[k2][1], out[k2][2]])
    return out


def _profile_weights(skin: Mesh, points: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """A per-vertex weight (V,) interpolated at surface points (barycentric on the closest triangle)."""
    tri, bary, _ = closest_points(skin, points)
    return np.einsum("nk,nk->n", bary, np.asarray(weight, float)[skin.faces[tri]])


def _lip_edge(walk: np.ndarray, lips: np.ndarray, what: str) -> int:
    """The first sample along ``walk`` (indices, leaving the fissure) past the red lip where the lips mask has
    fallen below LIP_EDGE."""
    if len(walk) < 3:
        raise LandmarkError(f"no lip profile for {what}.")
    inside = lips[walk] >= LIP_EDGE
    if not inside.any():
        raise LandmarkError(f"no red lip on the profile for {what}.")
    past = np.flatnonzero(~inside[int(np.argmax(inside)):])
    if not len(past):
        raise LandmarkError(f"the red lip does not end on the profile for {what}.")
    return int(walk[int(np.argmax(inside)) + past[0]])


def _off_chord(prof: np.ndarray, a: np.ndarray, b: np.ndarray, behind: bool, depth: float = 5.0) -> int:
    """Index of the profile sample between points a and b (in height, and at most ``depth`` mm behind the
    nearer of them: not the throat or the mouth) farthest behind (or in front of) the chord a-b."""
    y, z = prof[:, 1], prof[:, 2]
    lo, hi = sorted((a[1], b[1]))
    idx = np.flatnonzero((y > lo) & (y < hi) & (z > min(a[2], b[2]) - depth))
    if not len(idx):
        raise LandmarkError(f"the profile between heights {lo:.1f} and {hi:.1f} mm is too short for a landmark.")
    t = (b - a)[1:]
    normal = np.array([-t[1], t[0]]) / np.linalg.norm(t)          # in (y, z)
    if normal[1] < 0:
        normal = -normal                                           # pointing forward
    d = (prof[idx, 1:] - a[1:]) @ normal
    return int(idx[np.argmin(d) if behind else np.argmax(d)])


def eye_landmarks(probe: Probe, eyes: Mesh, centre: np.ndarray, skin_pos) -> dict:
    """en, ex, ps, pi, pu of the right eye from the palpebral fissure seen from the front.

    ps, pi: the highest and lowest points where a frontal ray meets the eyeball before the skin, in the middle
    third (LID_MIDDLE) of the fissure between en and ex: Farkas (1994) takes them in the middle portion of the lid
    margins, and beyond it the calibrated lids leave a slit of eyeball that is no lid apex. The canthi lie
    beyond the visible eyeball: the lids meet in a crease that runs on to each commissure (medially past the
    lacrimal lake). From each end of the visible eyeball (at the middle of the fissure's height there) the rule
    follows that crease outwards, column by column, while the skin lies more than CREASE_MM below the mean of
    the lid skin CREASE_SPAN above and below it; en and ex are where the crease ends."""
    eye_probe = Probe(eyes)
    r, step = 16.0, 0.2
    xs, ys = np.arange(centre[0] - r, centre[0] + r, step), np.arange(centre[1] - r, centre[1] + r, step)
    gx, gy = np.meshgrid(xs, ys)                         # (ny, nx): rows are heights
    xy = np.column_stack([gx.ravel(), gy.ravel()])
    origins = np.column_stack([xy, np.full(len(xy), 500.0)])
    t_skin, hit_skin = probe.cast(origins, np.broadcast_to([0, 0, -1.0], origins.shape))
    t_eye, hit_eye = eye_probe.cast(origins, np.broadcast_to([0, 0, -1.0], origins.shape))
    open_ = np.isfinite(t_eye) & (t_eye < t_skin)
    if open_.sum() < 20:
        raise LandmarkError("the palpebral fissure of the reference eye could not be found (no visible eyeball).")
    fis = hit_eye[open_]
    out = {}
    depth = np.where(np.isfinite(t_skin), 500.0 - t_skin, np.nan).reshape(gx.shape)   # skin z seen from the front
    k = int(round(CREASE_SPAN / step))
    crease = np.full(gx.shape, -np.inf)
    crease[k:-k] = 0.5 * (depth[2 * k:] + depth[:-2 * k]) - depth[k:-k]
    crease = np.nan_to_num(crease, nan=-np.inf)
    seen = open_.reshape(gx.shape)
    cols = np.flatnonzero(seen.any(axis=0))
    for name, col, step_x in (("en", cols.max(), 1), ("ex", cols.min(), -1)):      # right eye: medial is +x
        row = int(round(np.flatnonzero(seen[:, col]).mean()))     # the middle of the fissure at its end
        i = row * len(xs) + col
        end = hit_eye[i]
        # Follow the crease column by column (at most one sample up or down per column: it runs level).
        c = col + step_x
        while 0 <= c < len(xs):
            near = np.arange(max(row - 1, 0), min(row + 2, len(ys)))
            deep = near[crease[near, c] > CREASE_MM]
            if not len(deep):
                break
            row = int(deep[np.argmax(crease[deep, c])])
            end = hit_skin[row * len(xs) + c]
            c += step_x
        out[name] = end
    middle = 0.5 * (out["en"][0] + out["ex"][0])
    lids = fis[np.abs(fis[:, 0] - middle) <= 0.5 * LID_MIDDLE * abs(out["en"][0] - out["ex"][0])]
    if not len(lids):
        raise LandmarkError("the middle of the reference eye's palpebral fissure shows no eyeball.")
    out["ps"], out["pi"] = lids[np.argmax(lids[:, 1])], lids[np.argmin(lids[:, 1])]
    # pu: the eye looking straight ahead has its pupil straight in front of the eyeball's centre (the low-poly
    # MakeHuman eyeball has no cornea; its most anterior vertex lies off that axis).
    out["pu"] = eye_probe.from_front([centre[:2]])[0]
    # Lid points lie on the skin next to the fissure's extreme: snap each to the closest skin point.
    return {k: skin_pos(p) for k, p in out.items()}


def right_landmarks(probe: Probe, skin: Mesh, regions: dict, eyes_r: Mesh, eye_centre_r: np.ndarray,
                    mid: dict) -> dict:
    """The 23 bilateral landmarks on the subject's right side."""
    v = skin.vertices
    snap = lambda p: closest_points(skin, np.asarray(p)[None])[2][0]      # noqa: E731
    out = eye_landmarks(probe, eyes_r, eye_centre_r, snap)
    pu_x = out["pu"][0]
    # or: front surface below the pupil, ORBITALE_BELOW_PI under the lower lid margin.
    out["or"] = probe.from_front([[pu_x, out["pi"][1] - ORBITALE_BELOW_PI]])[0]
    # os: the most forward point of the brow above the pupil (the skin over the supraorbital rim).
    col = front_profile(probe, out["ps"][1] + 3, out["ps"][1] + 25, x=pu_x)
    out["os"] = col[np.argmax(col[:, 2])]
    # sci: the eyebrow's upper edge above its middle: SCI_ABOVE_OS above os on the same vertical (bald mesh).
    out["sci"] = probe.from_front([[pu_x, out["os"][1] + SCI_ABOVE_OS]])[0]
    # mf: beside the nasal root, medial and a little above the endocanthion.
    out["mf"] = probe.from_front([[MF_X_FRACTION * out["en"][0], out["en"][1] + MF_ABOVE_EN]])[0]
    ear = regions["auricle"] & _right(v)
    ev = v[ear]
    out["sa"] = ev[np.argmax(ev[:, 1])]
    out["sba"] = ev[np.argmin(ev[:, 1])]
    out["pa"] = ev[np.argmin(ev[:, 2])]
    # pra: the front end of the auricle's attachment: its most anterior vertex.
    out["pra"] = ev[np.argmax(ev[:, 2])]
    out["t"] = _tragion(probe, out)
    # eu: most lateral point of the head above the ears.
    above = _right(v) & (v[:, 1] > out["sa"][1] + 5)
    out["eu"] = v[above][np.argmin(v[above, 0])]
    # zy: most lateral point of the face between the tragus and the outer eye corner, 0-25 mm below orbitale.
    cheek = _right(v) & ~regions["auricle"] & (v[:, 2] > out["t"][2] + 8) & (v[:, 2] < out["ex"][2]) \
        & (v[:, 1] < out["or"][1] + 2) & (v[:, 1] > out["or"][1] - 25)
    out["zy"] = v[cheek][np.argmin(v[cheek, 0])]
    # ft: on the horizontal section FT_ABOVE_G above glabella, where the surface turns 45° from front to side.
    out["ft"] = turning_point(skin, mid["g"][1] + FT_ABOVE_G)
    # Nose: the nose region of the MakeHuman nose targets.
    nose = regions["nose"] & _right(v) & (v[:, 1] < mid["prn"][1] + 5) & (v[:, 1] > mid["sn"][1] - 3)
    nv = v[nose]
    out["al"] = nv[np.argmin(nv[:, 0])]
    # ac: the most posterior point of the alar crease, on the cheek-side outline below alare.
    wing = nv[(nv[:, 1] < out["al"][1]) & (nv[:, 0] < 0.7 * out["al"][0])]
    out["ac"] = wing[np.argmin(wing[:, 2])]
    # sbal: the lowest point of the alar base between the columella and the wing.
    base = nv[(nv[:, 0] < 0.4 * out["al"][0]) & (nv[:, 0] > 0.8 * out["al"][0])]
    out["sbal"] = base[np.argmin(base[:, 1])]
    # ch: mouth corner: the mouth-region vertex the MakeHuman mouth-width target moves furthest sideways.
    out["ch"] = _corner(skin, regions["mouth_width"])
    # cph: on the philtrum column (CPH_X_FRACTION of the mouth half-width), where it meets the upper vermilion
    # line: going up that column from the mouth corners' height, the first sample off the red lip.
    col = front_profile(probe, out["ch"][1], mid["ls"][1] + CPH_SEARCH_ABOVE_LS, x=CPH_X_FRACTION * out["ch"][0])
    out["cph"] = col[_lip_edge(np.arange(len(col))[::-1], _profile_weights(skin, col, regions["lips"]), "cph")]
    # go: the lateral surface (seen from the side) halfway in height between subaurale and gnathion,
    # GO_IN_FRONT_OF_SBA in front of subaurale: over the mandibular angle.
    go = probe.from_side([[0.5 * (out["sba"][1] + mid["gn"][1]), out["sba"][2] + GO_IN_FRONT_OF_SBA]], side=-1.0)[0]
    if not np.isfinite(go).all():
        raise LandmarkError("no skin found at the jaw angle for gonion.")
    out["go"] = go
    return out


def _tragion(probe: Probe, ear: dict) -> np.ndarray:
    """Right tragion: find the concha (deepest point of the side view inside the auricle's box), then walk
    forward at TRAGION_ABOVE_CONCHA above it to the first lateral crest: the top of the tragus."""
    h, d = ear["sa"][1] - ear["sba"][1], ear["pra"][2] - ear["pa"][2]
    # The concha lies in the middle band of the ear's height, in its front two thirds (behind the auricle,
    # side rays slip between ear and head and would look deeper).
    ys = np.arange(ear["sba"][1] + 0.3 * h, ear["sba"][1] + 0.7 * h, 0.5)
    zs = np.arange(ear["pa"][2] + 0.35 * d, ear["pra"][2], 0.5)
    gy, gz = np.meshgrid(ys, zs, indexing="ij")
    hits = probe.from_side(np.column_stack([gy.ravel(), gz.ravel()]), side=-1.0)
    depth = np.where(np.isfinite(hits[:, 0]), hits[:, 0], -np.inf)       # larger x: deeper on the right side
    concha = hits[int(np.argmax(depth))]
    zs = np.arange(concha[2], ear["pra"][2] + 10.0, 0.25)
    line = probe.from_side(np.column_stack([np.full(len(zs), concha[1] + TRAGION_ABOVE_CONCHA), zs]), side=-1.0)
    lateral = -line[:, 0]
    crest = local_extrema(np.nan_to_num(lateral, nan=-1e9), "max", window=4)
    return line[crest[0]] if len(crest) else line[np.nanargmax(lateral)]


def _corner(skin: Mesh, width_offsets: np.ndarray) -> np.ndarray:
    """Right mouth corner: vertex with the largest sideways (−x) displacement in the mouth-width target."""
    dx = np.where(skin.vertices[:, 0] < 0, -width_offsets[:, 0], -np.inf)
    return skin.vertices[int(np.argmax(dx))]


def turning_point(skin: Mesh, y: float) -> np.ndarray:
    """On the right front of the horizontal section at height y, the point whose normal is 45° off forward."""
    import trimesh

    tm = trimesh.Trimesh(skin.vertices, skin.faces, process=False)
    sec = tm.section(plane_origin=[0, y, 0], plane_normal=[0, 1, 0])
    if sec is None:
        raise LandmarkError(f"no skin section at height {y:.1f} mm for frontotemporale.")
    pts = np.asarray(sec.vertices)
    pts = pts[(pts[:, 0] < 0) & (pts[:, 2] > np.median(pts[:, 2]))]
    order = np.argsort(pts[:, 0])[::-1]            # from the midline outwards
    pts = pts[order]
    d = np.gradient(pts, axis=0)
    # Slope dz/dx along the contour: −1 where the contour runs at 45° between forward and lateral.
    with np.errstate(divide="ignore", invalid="ignore"):
        slope = d[:, 2] / -d[:, 0]
    i = np.flatnonzero(np.isfinite(slope) & (slope < -1.0))
    return pts[i[0]] if len(i) else pts[-1]


def place_skin_landmarks(skin: Mesh, regions: dict, eyes: Mesh, eye_centres: np.ndarray) -> dict:
    """name -> (3,) position for all 60 skin landmarks (snapped onto the skin)."""
    probe = Probe(skin)
    mid = midline_landmarks(probe, skin, _corner(skin, regions["mouth_width"])[1], regions["lips"])
    side = eyes.vertex_data["side"]
    eyes_r = Mesh(eyes.vertices, eyes.faces[np.all(side[eyes.faces] == 0, axis=1)], "eye_r")
    right = right_landmarks(probe, skin, regions, eyes_r, eye_centres[0], mid)
    out = {k: p for k, p in mid.items()}
    for k, p in right.items():
        out[f"{k}_r"] = p
        out[f"{k}_l"] = p * np.array([-1.0, 1.0, 1.0])
    names = list(SKIN_NAMES)
    pts = np.array([out[n] for n in names])
    _, _, snapped = closest_points(skin, pts)
    return dict(zip(names, snapped))
