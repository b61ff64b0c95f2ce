"""A fit's self-check: a confidence 0..1 from evidence a wrong fit cannot fake, with a reason per check.

Every check turns one measured figure into a score (1 = no doubt, 0 = the fit is wrong) by a linear ramp
between a "good" and a "bad" value; the confidence is the **weakest** check (one strong piece of evidence
against a fit is enough: a skin wrapped around a face mask can lie close to the scan and still be wrong).
A fit below ``THRESHOLD`` is refused by ``headshop fit`` unless ``--accept-low-confidence`` is given.
Ramps calibrated on the MeshMonk SIMPOP face masks in random poses (the wrong automatic fits), the real scans
(Lee Perry-Smith, rvcg humface, dummyhead), synthetic scans from the reference and their crops
(docs/fitting.md, "Self-check"; benchmarks/calibrate_confidence.py).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from workbench.core.anthropometry.measure import measure
from workbench.core.anthropometry.norms import load_norms
from workbench.core.errors import InputError, WarpError
from workbench.core.fitting import metrics, profile_features
from workbench.core.fitting.surface import Surface
from workbench.core.geometry import similarity as sim
from workbench.core.geometry.warp import SimilarityWarp

THRESHOLD = 0.5
# Face landmarks (Farkas codes without side): the share with scan data under them is the landmark coverage.
FACE_LANDMARKS = {"ex", "en", "prn", "ch", "sn", "n", "g", "ls", "li", "sto", "al", "pg", "c'", "se", "sbal", "ac"}
EYES_AND_NOSE = (("en_r", "ex_r"), ("en_l", "ex_l"), "prn")   # a partial face needs the nose and one eye
# An eye corner or nose tip this close (mm) to the scan's outer edge was squeezed onto the crop by the fit (a face
# cut under the eyes had its eyes pulled 14 mm down onto the cut and passed): for the gate it has no data
GATE_EDGE_MM = 3.0
PARTIAL_MID_AIR = 3            # this many face landmarks mid-air: a partial face, said in every summary
# What a partial face's fit is worth (docs/performance.md "Partial faces": SIMPOP crops in random poses), so a
# passed self-check is not read as a whole face's accuracy
PARTIAL_NOTE = ("PARTIAL FACE: where the scan ends the head is the reference's, warped, and the landmarks with "
                "data are less certain than on a whole face (cropped test faces: median 0.2-1.5 mm, p90 up to 4.4 mm "
                "against 0.9 / 2.5 mm whole), and one just beyond the scan's cut may be called on the scan; check "
                "them on the scan before measuring")
# (good, bad) ramps, each with its unit and reason.
RESIDUAL_MM = (1.0, 3.0)       # median scan → skin over the scan near the head (mm, fitted size): a fit is close
EXPLAINED = (0.80, 0.55)       # share of the scan near the face with a skin counterpart (≤ 3 mm, normals agree)
LANDMARK_SHARE = (0.45, 0.20)  # share of the face landmarks with scan data under them
MIRROR_MM = (2.5, 6.0)         # median distance of the face's scan samples mirrored in the fitted midplane
ASYMMETRY_MM = (4.0, 10.0)     # median |mirror(right landmark) − left landmark| of the fitted face (mm)
Z_MEDIAN = (2.5, 4.0)          # median |z| of the size-free fitted measurements (every SIMPOP/real fit: ≤ 1.7)
Z_WILD = 8.0                   # a measurement this many SD off: not a face (counted as 'wild')
WILD = (1, 4)                  # wild measurements
DISTORTION = (0.06, 0.12)      # RMS of the fitted face after a similarity onto the reference's, / its size
RELIEF_MM = (2.0, 2.8)         # RMS of the nose or the mouth after its own affine map onto the reference's (mm)
RELIEF_REGIONS, RELIEF_RADIUS_MM = (("nose", "prn"), ("mouth", "sto")), 25.0
# ... and each eye (lids, socket, brow below it; centred between its corners), with the same bounds: right fits of
# SIMPOP masks and their crops 1.0-1.8 mm, a face without eyes fitted upside down 2.4 / 2.7 (session 11)
EYE_REGIONS, EYE_RADIUS_MM = (("right eye", ("en_r", "ex_r")), ("left eye", ("en_l", "ex_l"))), 20.0
PROFILE_MM = (3.0, 6.0)        # the fitted nose tip / mouth fissure from the scan's own on its midline profile (mm)
FOLDS = (0, 30)                # flipped plus newly self-intersecting skin triangles
MARGIN = (0.02, 0.0)           # evidence gap between the best and the second distinct pose: fails only on a tie
SCALE_RANGE = (0.6, 1.6)       # a head this size × the reference in the stated unit is plausible (fit.SCALE_WARN)
NEAR_MM = 20.0                 # scan points closer than this to the fitted skin are "near the head"
OTHER_PART = 0.5               # a separate scan part this share of the face's size, away from the head: a 2nd face
SIMILAR_PART = 0.7             # … and this share of the largest part's extent (diagonal of its bounding box)


class LowConfidenceFit(InputError):
    """A fit whose self-check found it doubtful; the message says what looks wrong and what to do."""


@dataclass
class Check:
    """One piece of evidence: the measured ``value`` (``unit``), its ``score`` 0..1 and what it means."""

    name: str
    value: float
    unit: str
    score: float
    reason: str
    advice: str = ""

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass
class FitConfidence:
    """The self-check of one fit: ``score`` (the weakest check), ``checks``, and the face coverage."""

    score: float
    checks: list
    coverage: float                    # share of the face-region skin vertices with scan data under them
    mid_air: list = field(default_factory=list)   # face landmarks without scan data (the reference's, warped)
    threshold: float = THRESHOLD
    accepted_low: bool = False         # the head was kept although below the threshold (--accept-low-confidence)

    @property
    def passed(self) -> bool:
        return self.score >= self.threshold

    @property
    def partial(self) -> bool:
        """A partial face: PARTIAL_MID_AIR or more face landmarks without scan data (whole masks have none)."""
        return len(self.mid_air) >= PARTIAL_MID_AIR

    @property
    def mark(self) -> str:
        """'' for a confident fit, else the mark every output carries."""
        return "" if self.passed else "LOW CONFIDENCE"

    def failing(self) -> list:
        return sorted((c for c in self.checks if c.score < self.threshold), key=lambda c: c.score)

    def message(self) -> str:
        """What looks wrong and what to do (empty for a passed fit)."""
        bad = self.failing()
        if not bad:
            return ""
        what = "; ".join(f"{c.reason}" for c in bad)
        todo = []
        for c in bad:
            if c.advice and c.advice not in todo:
                todo.append(c.advice)
        return (f"the fit looks wrong (confidence {self.score:.2f}, below {self.threshold:.2f}): {what}. "
                f"What to do: {' '.join(todo)}")

    def summary(self) -> str:
        text = f"confidence {self.score:.2f}" + (f" ({self.mark})" if self.mark else "")
        text += f"; face coverage {self.coverage:.0%}"
        if self.mid_air:
            text += f"; mid-air (no scan data): {', '.join(self.mid_air)}"
        if self.partial:
            text += "; " + PARTIAL_NOTE
        return text

    def as_dict(self) -> dict:
        return {"score": self.score, "threshold": self.threshold, "passed": self.passed, "mark": self.mark,
                "accepted_low_confidence": self.accepted_low, "coverage": self.coverage, "mid_air": list(self.mid_air),
                "partial": self.partial,
                "checks": [c.as_dict() for c in self.checks], "message": self.message()}


def ramp(value: float, good: float, bad: float) -> float:
    """1 at ``good``, 0 at ``bad``, linear between (either direction); NaN counts as bad."""
    if not np.isfinite(value):
        return 0.0
    return float(np.clip((value - bad) / (good - bad), 0.0, 1.0))


def face_mask(reference) -> np.ndarray:
    """Skin faces of the face region: in front of the ears, above the chin (used to judge coverage)."""
    pos = reference.skin_landmark_positions()
    c = reference.skin.vertices[reference.skin.faces].mean(1)
    z0 = np.mean([pos[n][2] for n in ("t_r", "t_l") if n in pos]) if "t_r" in pos else np.median(c[:, 2])
    y0 = pos["gn"][1] if "gn" in pos else np.percentile(c[:, 1], 15)
    return (c[:, 2] > z0) & (c[:, 1] > y0)


def is_face_landmark(name: str) -> bool:
    return name.split("_")[0] in FACE_LANDMARKS


def has_eyes_and_nose(on_scan: dict) -> bool:
    """The nose tip and both corners of at least one eye have scan data (``on_scan``: name → bool)."""
    eye = any(all(on_scan.get(n, False) for n in pair) for pair in EYES_AND_NOSE[:2])
    return eye and bool(on_scan.get(EYES_AND_NOSE[2], False))


PLACE = "place three landmarks on the scan (--landmarks: e.g. ex_r, ex_l, prn) to give the pose;"
CROP = "crop the scan to the one head (a mesh editor);"
UNIT = "give the scan's unit (--units mm|cm|m);"


class FitAssessment:
    """The self-check of a finished fit (standard frame, the fitted head's mm); ``run()`` → FitConfidence.

    ``head``: the fitted HeadModel; ``reference``: the head it was fitted from; ``scan``: the scan in the
    head's frame and size; ``alignment``: the automatic pose (None with placed landmarks); ``placed``: the
    placed landmark names; ``unit_doubted``: the stated unit gave no head and a free scale was used;
    ``relative_scale``: the head's size against the reference's in the stated unit.
    """

    def __init__(self, head, reference, scan: Surface, *, alignment=None, placed=(), unit_doubted: bool = False,
                 relative_scale: float = 1.0, norms=None, seed: int = 11):
        self.head, self.reference, self.scan, self.alignment = head, reference, scan, alignment
        self.placed, self.unit_doubted, self.relative_scale = set(placed), unit_doubted, float(relative_scale)
        self.norms, self.seed = norms, seed
        self.landmarks = head.skin_landmark_positions()
        self.skin = Surface(head.skin)
        self.checks: list = []
        self.face_vertices = np.zeros(len(head.skin.vertices), bool)   # the reference's face region
        self.samples = np.zeros((0, 3))                                 # scan samples near the fitted face
        self.sample_normals = np.zeros((0, 3))

    def run(self) -> FitConfidence:
        self._face_region()
        self.residual()
        self.landmark_share()
        self.mirror()
        self.asymmetry()
        self.proportions()
        self.distortion()
        self.relief()
        self.profile()
        self.folds()
        self.pose_agreement()
        self.unit()
        self.other_parts()
        status = self.head.landmark_status or {}
        mid_air = [n for n in self.landmarks if is_face_landmark(n) and status.get(n) == "mid-air"]
        dist = self.head.skin_fields.get("scan_distance")
        cov = float(np.isfinite(dist[self.face_vertices]).mean()) if dist is not None else float("nan")
        score = min(c.score for c in self.checks)
        return FitConfidence(round(float(score), 3), self.checks, round(cov, 3), mid_air)

    # -- set-up ----------------------------------------------------------------------------------------------
    def _face_region(self) -> None:
        """Face-region skin vertices (the reference's face mask) and scan samples near the fitted face."""
        mask = face_mask(self.reference)
        self.face_vertices[np.unique(self.reference.skin.faces[mask])] = True
        q, qf = self.scan.sample(6000, seed=self.seed)
        _, sf, d = self.skin.closest(q)
        near = (d <= NEAR_MM) & mask[sf]
        self.samples, self.sample_normals = q[near], self.scan.normals[qf[near]]

    def _add(self, name, value, unit, score, reason, advice="") -> None:
        self.checks.append(Check(name, float(value), unit, round(float(score), 3), reason, advice))

    # -- checks ----------------------------------------------------------------------------------------------
    def residual(self) -> None:
        if len(self.samples) < 50:
            self._add("residual", float("nan"), "mm", 0.0, "almost no scan data lies near the fitted face",
                      PLACE)
            return
        d, ok = metrics.scan_to_skin(self.samples, self.sample_normals, self.skin)
        med = float(np.median(d))
        close = float((ok & (d <= 3.0)).mean())
        self._add("residual", med, "mm", ramp(med, *RESIDUAL_MM),
                  f"the scan near the face lies {med:.1f} mm (median) from the fitted skin", PLACE)
        self._add("explained", close, "share", ramp(close, *EXPLAINED),
                  f"only {close:.0%} of the scan around the face is matched by the fitted skin (within 3 mm, "
                  "same facing)", PLACE)

    def landmark_share(self) -> None:
        status = self.head.landmark_status or {}
        face = [n for n in self.landmarks if is_face_landmark(n)]
        on = {n: status.get(n) in ("placed", "refined") for n in face}
        share = float(np.mean(list(on.values()))) if on else 0.0
        score = ramp(share, *LANDMARK_SHARE)
        reason = f"{share:.0%} of the face landmarks have scan data under them"
        at_edge = self._at_outer_edge([*EYES_AND_NOSE[0], *EYES_AND_NOSE[1], EYES_AND_NOSE[2]])
        gate = {n: ok and n not in at_edge for n, ok in on.items()}
        if not has_eyes_and_nose(gate) and not self.placed:
            score, reason = 0.0, reason + " and the nose tip or the eyes have none"
            if at_edge:
                reason += f" ({', '.join(sorted(at_edge))} lie on the scan's outer edge: pulled onto a crop)"
        self._add("landmark_coverage", share, "share", score, reason, PLACE)

    def _at_outer_edge(self, names) -> set:
        """The named landmarks within GATE_EDGE_MM of the scan's outer edge (not its inner holes)."""
        names = [n for n in names if n in self.landmarks]
        d = self.scan.outer_edge_distance(np.array([self.landmarks[n] for n in names]))
        return {n for n, dn in zip(names, d) if dn < GATE_EDGE_MM}

    def mirror(self) -> None:
        """The scan's face mirrored in the fitted midplane (x = 0) should fall onto the scan again."""
        if len(self.samples) < 50:
            self._add("mirror", float("nan"), "mm", 0.0, "no scan data near the face to mirror", PLACE)
            return
        m = self.samples * [-1.0, 1.0, 1.0]
        _, face, d = self.scan.closest(m)
        over = ~self.scan.border[face]          # a mirror image beyond the scan's edge (one side only) says nothing
        if over.sum() < 50:
            self._add("mirror", float("nan"), "mm", 0.0, "the scan has no mirror-image partner of its face "
                      "across the fitted midplane", PLACE)
            return
        med = float(np.median(d[over]))
        self._add("mirror", med, "mm", ramp(med, *MIRROR_MM),
                  f"the scan mirrored in the fitted face's midplane lies {med:.1f} mm from itself (the fitted "
                  "midplane is not the face's)", PLACE)

    def asymmetry(self) -> None:
        pairs = [(n, n[:-2] + "_l") for n in self.landmarks if n.endswith("_r") and is_face_landmark(n)
                 and n[:-2] + "_l" in self.landmarks]
        r = np.array([self.landmarks[a] for a, _ in pairs]) * [-1.0, 1.0, 1.0]
        v = float(np.median(np.linalg.norm(r - np.array([self.landmarks[b] for _, b in pairs]), axis=1)))
        reason = f"the fitted face's left and right landmarks differ by {v:.1f} mm (median) in mirror image"
        if v > ASYMMETRY_MM[0]:
            reason += self._own_mirror(pairs, v)
        self._add("asymmetry", v, "mm", ramp(v, *ASYMMETRY_MM), reason, PLACE)

    def _own_mirror(self, pairs: list, v: float) -> str:
        """What a large asymmetry is: the landmarks about their own best mirror plane (a rigid fit of the face to
        its mirror image, sides swapped) say whether the face is lopsided or the head's frame is turned."""
        mid = [n for n in self.landmarks if is_face_landmark(n) and not n.endswith(("_r", "_l"))]
        names = [a for a, _ in pairs] + [b for _, b in pairs] + mid
        swapped = [b for _, b in pairs] + [a for a, _ in pairs] + mid
        p = np.array([self.landmarks[n] for n in names])
        q = np.array([self.landmarks[n] for n in swapped]) * [-1.0, 1.0, 1.0]
        try:
            w = SimilarityWarp(q, p)
        except WarpError:                       # too few landmarks, or all on one line: say nothing more
            return ""
        own = float(np.median(np.linalg.norm(w.transform(q) - p, axis=1)[:len(pairs)]))
        turn = float(np.degrees(np.arccos(np.clip((np.trace(w.rotation) - 1.0) / 2.0, -1.0, 1.0)))) / 2.0
        if own < 0.5 * v:
            return (f"; about their own mirror plane they differ by {own:.1f} mm, and that plane is turned "
                    f"{turn:.1f}° from the head's midplane: the face is symmetric but the head's frame (the pose) "
                    "is off")
        return f"; about their own mirror plane still {own:.1f} mm: the fitted face is lopsided"

    def proportions(self) -> None:
        norms = self.norms if self.norms is not None else load_norms()
        meta = self.head.metadata or {}
        sex = meta.get("sex", "f") if meta.get("sex") in ("f", "m") else "f"
        age = float(meta.get("age", 25.0) or 25.0)
        # only measurements between landmarks with scan data: a mid-air one is the reference's, extrapolated
        status = self.head.landmark_status or {}
        pts = {k: np.asarray(v) for k, v in self.landmarks.items() if status.get(k) in ("placed", "refined")}
        ms = [m for m in measure(norms, pts, sex, age) if m.z is not None and np.isfinite(m.z) and m.sd]
        if not ms:
            return
        # size taken out by the best uniform scale (a child, a large head): the check is on proportions
        v, mu, sd = np.array([(m.value, m.mean, m.sd) for m in ms], float).T
        k = float((v * mu / sd ** 2).sum() / max((v * v / sd ** 2).sum(), 1e-12))
        z = (k * v - mu) / sd
        med, wild = float(np.median(np.abs(z))), int((np.abs(z) > Z_WILD).sum())
        self._add("proportions", med, "|z| median", ramp(med, *Z_MEDIAN),
                  f"the fitted face's proportions (measurements with scan data, size taken out) are {med:.1f} SD "
                  "(median |z|) from the norms", PLACE)
        self._add("wild_measurements", wild, "count", ramp(wild, *WILD),
                  f"{wild} fitted measurement(s) lie beyond {Z_WILD:.0f} SD of the norms", PLACE)

    def distortion(self) -> None:
        """How far the fitted face is from a scaled, turned copy of the reference's (a wrapped skin is far)."""
        idx = np.flatnonzero(self.face_vertices)
        src, dst = self.reference.skin.vertices[idx], self.head.skin.vertices[idx]
        s, r, t = sim.fit_batch(src[None], dst[None], np.ones((1, len(idx))))
        moved = sim.apply_batch(s, r, t, src[None])[0]
        size = float(np.linalg.norm(np.ptp(dst, axis=0)))
        v = float(np.sqrt(np.mean(np.sum((moved - dst) ** 2, axis=1))) / max(size, 1e-9))
        self._add("distortion", v, "RMS / face size", ramp(v, *DISTORTION),
                  f"the fitted face departs from the reference's shape by {v:.0%} of its size (RMS)", PLACE)

    def relief(self) -> None:
        """The nose and the mouth, each fitted by its own affine map onto the reference's: a face turned upside
        down or wrapped round a mask puts another part of the scan there, whose relief no affine map matches.
        The same for each eye: a crop without eyes, turned over, puts its chin and mouth under the fitted eyes."""
        ref_lm = self.reference.skin_landmark_positions()
        nose = [(name, ref_lm[centre], RELIEF_RADIUS_MM) for name, centre in RELIEF_REGIONS]
        worst, where = self._worst_relief(nose)
        self._add("nose_mouth", worst, "mm RMS", ramp(worst, *RELIEF_MM),
                  f"the fitted {where or 'nose'} departs from a nose's and mouth's relief by {worst:.1f} mm RMS "
                  "(another part of the scan lies where they should be)", PLACE)
        eyes = [(name, np.mean([ref_lm[n] for n in corners], axis=0), EYE_RADIUS_MM) for name, corners in EYE_REGIONS]
        worst, where = self._worst_relief(eyes)
        self._add("eyes", worst, "mm RMS", ramp(worst, *RELIEF_MM),
                  f"the fitted {where or 'eyes'} depart{'s' if where else ''} from an eye's relief by {worst:.1f} mm "
                  "RMS (another part of the scan lies where the eyes should be)", PLACE)

    def _worst_relief(self, regions: list) -> tuple[float, str]:
        """(largest RMS in reference mm, its region's name) of ``regions`` (name, centre, radius), each region's
        fitted skin after its own affine map onto the reference's; regions mostly mid-air are the reference's
        own and say nothing."""
        dist = self.head.skin_fields.get("scan_distance")
        rv, fv = self.reference.skin.vertices, self.head.skin.vertices
        worst, where = 0.0, ""
        for name, centre, radius in regions:
            idx = np.flatnonzero(np.linalg.norm(rv - centre, axis=1) < radius)
            if dist is None or np.isfinite(dist[idx]).mean() < 0.5:      # mostly mid-air: the reference's own
                continue
            x = np.c_[rv[idx], np.ones(len(idx))]           # an affine: a longer, broader nose is still a nose
            a = np.linalg.lstsq(x, fv[idx], rcond=None)[0]
            scale = max(float(np.cbrt(abs(np.linalg.det(a[:3])))), 1e-9)
            rms = float(np.sqrt(np.mean(np.sum((x @ a - fv[idx]) ** 2, axis=1))) / scale)   # reference mm
            if rms > worst:
                worst, where = rms, name
        return worst, where

    def profile(self) -> None:
        """The fitted nose tip and mouth fissure against the scan's own on its midline profile: a correspondence
        slid along a smooth face (a mouth put on the lower lip) still lies on the scan, its features do not. A
        scan without a midline there, or a mouth without a visible fissure, says nothing."""
        lean, feats = profile_features.leaned_reference_features(   # read in the face's lean, as the anchors are
            self.reference.skin, self.reference.skin_landmark_positions())
        worst, where = 0.0, ""
        for m in profile_features.match_features(feats, lean.mesh(self.head.skin), lean.surface(self.scan)):
            if m.name not in ("nose tip", "mouth") or np.isnan(m.offset) or (m.name == "mouth" and
                                                                            np.isinf(m.offset)):
                continue
            if m.offset > worst:
                worst, where = m.offset, m.name
        if not where:
            return
        text = (f"the fitted {where} lies {worst:.1f} mm from the scan's own (on its midline profile)"
                if np.isfinite(worst) else f"the scan's midline shows no {where} near the fitted one")
        self._add("profile", worst if np.isfinite(worst) else profile_features.REACH_MM, "mm",
                  ramp(worst, *PROFILE_MM), text, PLACE)

    def folds(self) -> None:
        flipped = metrics.flipped_triangles(self.reference.skin, self.head.skin)
        crossing = max(0, metrics.self_intersections(self.head.skin) - metrics.self_intersections(self.reference.skin))
        n = flipped + crossing
        self._add("folds", n, "triangles", ramp(n, *FOLDS),
                  f"{flipped} skin triangle(s) turned over and {crossing} newly crossing", PLACE)

    def pose_agreement(self) -> None:
        a = self.alignment
        # `margin` and `hypotheses` come with the pose search's ranking; older alignments have neither
        margin = getattr(a, "margin", None) if a is not None else None
        if margin is None or not np.isfinite(margin):
            return
        self._add("pose_margin", margin, "evidence", ramp(float(margin), *MARGIN),
                  f"another pose explains the scan almost as well (evidence gap {float(margin):.2f})", PLACE)

    def unit(self) -> None:
        # the free scale is the fallback when no head fits at the stated unit; wrong only if it is far from 1
        if self.unit_doubted and not (SCALE_RANGE[0] <= self.relative_scale <= SCALE_RANGE[1]):
            self._add("unit", self.relative_scale, "× reference", 0.0,
                      f"at the stated unit no head fits (it would be {self.relative_scale:.2g}× the reference's "
                      "size)", UNIT)

    def other_parts(self) -> None:
        """A second separate surface of a face's size away from the fitted head: two faces (or objects)."""
        face_size = float(np.linalg.norm(np.ptp(self.head.skin.vertices[self.face_vertices], axis=0)))
        lo, hi = self.head.skin.vertices.min(0), self.head.skin.vertices.max(0)
        parts = separate_parts(self.scan.mesh)
        largest = float(np.linalg.norm(np.ptp(self.scan.mesh.vertices[parts[0]], axis=0))) if parts else 0.0
        worst = 0.0
        for idx in parts:
            pts = self.scan.mesh.vertices[idx]
            extent = float(np.linalg.norm(np.ptp(pts, axis=0)))
            centre = 0.5 * (pts.min(0) + pts.max(0))
            inside = np.all((centre > lo) & (centre < hi))     # eyeballs, a mouth cavity: parts of this head
            # a second face is about as large as the largest part (Lee Perry-Smith's loose ear-sized pieces: 0.47)
            if extent < OTHER_PART * face_size or extent < SIMILAR_PART * largest or inside:
                continue
            pick = pts[:: max(1, len(pts) // 400)]
            if np.median(self.skin.closest(pick)[2]) > NEAR_MM:
                worst = max(worst, extent / face_size)
        self._add("other_parts", worst, "× face size", 0.0 if worst else 1.0,
                  f"the scan holds another separate surface {worst:.1f}× the face's size away from the fitted "
                  "head (two faces or heads in one file?)", CROP)


def separate_parts(mesh) -> list:
    """Vertex indices (used vertices only) of each connected part of ``mesh``, largest extent first."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    f = mesh.faces
    n = len(mesh.vertices)
    adj = coo_matrix((np.ones(2 * len(f)), (np.r_[f[:, 0], f[:, 1]], np.r_[f[:, 1], f[:, 2]])), (n, n))
    _, label = connected_components(adj, directed=False)
    used = np.unique(f)
    order = used[np.argsort(label[used], kind="stable")]
    cuts = np.flatnonzero(np.diff(label[order])) + 1
    parts = np.split(order, cuts)
    return sorted(parts, key=lambda p: -float(np.linalg.norm(np.ptp(mesh.vertices[p], axis=0))))


def head_sized_parts(mesh) -> int:
    """How many separate parts of ``mesh`` are nearly as large as the largest (two heads in one file: 2)."""
    parts = separate_parts(mesh)
    if not parts:
        return 0
    big = float(np.linalg.norm(np.ptp(mesh.vertices[parts[0]], axis=0)))
    return sum(float(np.linalg.norm(np.ptp(mesh.vertices[p], axis=0))) >= SIMILAR_PART * big for p in parts)
