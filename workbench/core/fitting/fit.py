"""Fit the reference head to a raw scan (paper §6): pose, landmarks, feature-mesh refinement, dense
correspondence (dense.py), final warp of the whole head."""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from workbench.core.errors import Cancelled, InputError, LandmarkError
from workbench.core.fitting import dense as dense_stage
from workbench.core.fitting import metrics, partial, profile_features
from workbench.core.fitting.align import Alignment, align_scan
from workbench.core.fitting.confidence import (
    FACE_LANDMARKS,
    FitAssessment,
    FitConfidence,
    face_mask,
    has_eyes_and_nose,
    head_sized_parts,
)
from workbench.core.fitting.predict import (
    SNAP_MM,
    LandmarkPrediction,
    predict_from,
    predict_landmarks,
    reference_landmarks,
    snap,
)
from workbench.core.fitting.refine import FeatureMeshes, refine_once
from workbench.core.fitting.regions import eye_opening_faces, propose_landmarks
from workbench.core.fitting.surface import Surface
from workbench.core.geometry import similarity as sim
from workbench.core.geometry.mesh import ArrayKeyedCache, Mesh, clustered
from workbench.core.geometry.warp import SimilarityWarp, ThinPlateSpline, one_blas_thread
from workbench.core.model.head import HeadModel

# TPS smoothing λ (mm): a little relaxation so one slightly wrong pair cannot pull a spike into the skin.
SMOOTHING = 0.5
FAR_MM = 30.0             # a placed landmark farther than this from the scan is a mistake, not "mid-air"
CONTRADICT_MM = 30.0      # a placed landmark this far from where the others put it is contradictory
SCALE_WARN = (0.6, 1.6)   # head size relative to the reference beyond which the stated unit is doubted
# A scan is refused as "not a head" when the pose fit leaves this median distance (mm) or covers less face.
NOT_HEAD_MEDIAN_MM, NOT_HEAD_EVIDENCE = 4.0, 0.6   # calibrated: heads 0.77-0.82, bare skull 0.45 (docs/fitting.md)
# Anchors an automatic fit finds on the scan's own relief (profile_features.py): the nose tip and the mouth
# fissure on the midline, the fissure's ends, the brow's bulge over each eye, the inner eye corners' pits. The
# rest is predicted from them as from placed landmarks: the pose's proposals alone can slide a mouth onto the
# lower lip of a smooth face mask, or a brow 10 mm up the forehead.
PROFILE_LANDMARKS = {"nose tip": "prn", "mouth": "sto"}
BROW_LANDMARKS = ("os_r", "os_l")
PIT_LANDMARKS, PIT_REACH_MM = ("en_r", "en_l"), 6.0   # the inner eye corners: the deepest point near each
ANCHOR_MOVE_MM = 10.0     # farther than this, the scan's feature may be another one (the sulcus for the mouth)
PARTIAL_EVIDENCE = 0.3    # below 0.6, a face is still fitted when its nose tip and one eye find the scan
# The pose search runs on a copy of a denser scan clustered to about POSE_TRIANGLES: its closest-point queries
# cost grows with the triangles near each query, its answer does not (it was tuned on 8-20k-triangle scans)
POSE_TRIANGLES, POSE_COPY_FROM = 25000, 60000


@dataclass
class FitResult:
    head: object                         # the fitted HeadModel (standard frame, mm)
    landmarks: LandmarkPrediction        # initial scan landmarks L* (standard frame)
    iterations: list                     # IterationRecord per refinement iteration
    distances: list                      # scan-to-skin summary after the initial warp and each iteration
    timings: dict                        # seconds per stage
    scan_to_standard: np.ndarray         # 4×4 from the scan (mm as given) to the standard frame
    alignment: Alignment | None = None
    convergence: list = field(default_factory=list)   # median |Δ distance| (mm) between successive iterations
    warnings: list = field(default_factory=list)
    scan_standard: Mesh | None = None    # the scan moved into the standard frame
    working_to_final: float = 1.0        # records (F, F*) are in the reference's size; × this gives final mm
    initial_skin: np.ndarray | None = None   # skin after the initial landmark warp (working frame)
    working_scan: Mesh | None = None     # the scan in the working frame (reference size)
    dense: object | None = None          # dense.DenseResult of the dense correspondence stage (None: skipped)
    confidence: FitConfidence | None = None   # the self-check (confidence.py): score, checks, face coverage

    @property
    def pairs_per_iteration(self) -> list:
        return [r.pairs_total for r in self.iterations]


class _Steps:
    """progress / cancel between stages, with timings."""

    def __init__(self, progress, cancel, total: int):
        self.progress, self.cancel, self.total, self.done = progress, cancel, total, 0
        self.timings: dict = {}
        self._t = time.perf_counter()

    def __call__(self, name: str, message: str) -> None:
        now = time.perf_counter()
        self.timings[name] = self.timings.get(name, 0.0) + now - self._t
        self._t = now
        self.done += 1
        if self.cancel is not None and self.cancel():
            raise Cancelled(f"fitting cancelled after {name}; nothing was changed.")
        if self.progress is not None:
            self.progress(min(self.done / self.total, 1.0), message)


class NotAHead(InputError):
    """The automatic pose found no face on the scan."""


class ScaledWarp:
    """``warp`` followed by a uniform scale about the origin (the working frame → the scan's true size)."""

    def __init__(self, warp, scale: float):
        self.warp, self.scale = warp, float(scale)

    def transform(self, points):
        return self.warp.transform(points) * self.scale

    __call__ = transform


def _check_scan(scan: Mesh) -> Mesh:
    scan.validate("the scan")
    v = scan.vertices[scan.faces]
    area = 0.5 * np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1)
    if (area > 0).sum() < 100:
        raise InputError(f"the scan has only {(area > 0).sum()} non-degenerate triangles; a head scan needs "
                         "thousands. Is it a point cloud or a line drawing?")
    return Mesh(scan.vertices, scan.faces[area > 0], scan.name)


def _placed_pose(reference, landmarks: dict, scan: Surface):
    """Similarity standard → scan from user landmarks, after checking them."""
    names, ref_pos, _ = reference_landmarks(reference)
    unknown = [n for n in landmarks if n not in names]
    if unknown:
        raise LandmarkError(f"landmarks {', '.join(unknown[:10])} are not skin landmarks of the reference "
                            "head; use the catalogue names (resources/landmarks/catalogue.csv).")
    given = [n for n in names if n in landmarks]
    pts = np.array([np.asarray(landmarks[n], float).reshape(3) for n in given]).reshape(-1, 3)
    if not np.isfinite(pts).all():
        raise LandmarkError("landmarks contain NaN or infinite coordinates; fix the landmark file.")
    if len(given) < 3:
        raise LandmarkError(f"at least 3 landmarks are needed to fit; got {len(given)}. Give more or leave "
                            "--landmarks out for automatic initialisation.")
    d = np.linalg.norm(pts[:, None] - pts[None], axis=-1) + np.eye(len(pts)) * 1e9
    i, j = np.unravel_index(np.argmin(d), d.shape)
    if d[i, j] < 0.5:
        raise LandmarkError(f"landmarks {given[i]} and {given[j]} are at the same position "
                            f"({d[i, j]:.2g} mm apart): one of them is duplicated; fix or remove it.")
    dist = scan.closest(pts)[2]
    far = [f"{given[k]} ({dist[k]:.0f} mm)" for k in np.flatnonzero(dist > FAR_MM)]
    if far:
        raise LandmarkError(f"landmarks far from the scan surface: {', '.join(far[:10])}; they must lie on or "
                            f"near the scan (within {FAR_MM:.0f} mm). Are they in the scan's frame and units?")
    idx = np.array([names.index(n) for n in given])
    simw = SimilarityWarp(ref_pos[idx], pts, names=given)
    resid = np.linalg.norm(simw.transform(ref_pos[idx]) - pts, axis=1) / max(simw.scale, 1e-9)
    bad = [f"{given[k]} ({resid[k]:.0f} mm off)" for k in np.flatnonzero(resid > CONTRADICT_MM)]
    if bad:
        raise LandmarkError(f"landmarks contradict each other: {', '.join(bad[:10])} relative to the rest "
                            "(left/right swapped, or a wrong name?). Check these landmarks.")
    return np.linalg.inv(simw.matrix), given


_REFERENCE_SURFACES = ArrayKeyedCache()


def reference_surface(skin: Mesh) -> Surface:
    """The reference skin as a Surface, once per reference (keyed by its bytes): the pose search's sample grid
    and distance bound on it (0.1 s) are built at its first fit and reused by the next ones of a batch."""
    return _REFERENCE_SURFACES.get((skin.vertices, skin.faces),     # a copy: the caller's arrays may change
                                   lambda: Surface(Mesh(skin.vertices.copy(), skin.faces.copy())))


def _auto_pose(reference, scan: Surface, scale_known: bool) -> Alignment:
    ref = reference_surface(reference.skin)
    names, ref_pos, ref_n = reference_landmarks(reference)
    face = np.array([n.split("_")[0] in FACE_LANDMARKS for n in names])

    def evidence(affine: np.ndarray) -> float:
        inv = np.linalg.inv(affine)
        moved, moved_n = _through(inv, ref_pos[face], ref_n[face])
        return float(snap(moved, moved_n, scan, SNAP_MM * sim.scale_of(inv))[1].mean())

    a = align_scan(scan, ref, face_mask(reference), unit_mm=1.0 if scale_known else None, landmarks=evidence,
                   reference_landmarks=dict(zip(names, ref_pos)), hidden_faces=eye_opening_faces(reference))
    # A partial face (cut under the nose, at the brows, one side) is fitted as long as its eyes and nose are there
    on_scan = partial.face_parts_on_scan(a, names, ref_pos, ref_n, scan)
    is_partial = a.face_evidence >= PARTIAL_EVIDENCE and has_eyes_and_nose(on_scan)
    if a.median_mm > NOT_HEAD_MEDIAN_MM or not (a.face_evidence >= NOT_HEAD_EVIDENCE or is_partial):
        raise NotAHead(f"this does not look like a head scan, no face found: the best alignment with the reference "
                       f"head leaves a median distance of {a.median_mm:.1f} mm, only {a.face_evidence:.0%} of the "
                       "face landmarks (eyes, nose, mouth) find a matching surface" + partial.needs_note(on_scan)
                       + ". A fit needs the eyes and the nose: check that the file is a face or head surface (not "
                       "the back of a head, a bare skull or another object), or place landmarks (--landmarks) to "
                       "fit it anyway." + _parts_note(scan.mesh))
    partial.check_midplane(a)
    return a


def pose_surface(surface: Surface) -> Surface:
    """``surface`` itself, or for a scan of more than POSE_COPY_FROM triangles a copy clustered to about
    POSE_TRIANGLES: cells of the median edge × √(triangles / POSE_TRIANGLES) (the median, so that a few large
    triangles of a backdrop do not coarsen the face); the scan itself where the copy would keep too little."""
    mesh = surface.mesh
    if len(mesh.faces) <= POSE_COPY_FROM:
        return surface
    v = mesh.vertices[mesh.faces]
    edge = float(np.median(np.linalg.norm(v - np.roll(v, 1, axis=1), axis=2)))
    copy = clustered(mesh, edge * np.sqrt(len(mesh.faces) / POSE_TRIANGLES))
    return Surface(copy) if len(copy.faces) >= POSE_TRIANGLES // 4 else surface


def _parts_note(mesh: Mesh) -> str:
    n = head_sized_parts(mesh)
    return (f" The file holds {n} separate surfaces of similar size (two faces or heads in one file?): crop it to "
            "one head." if n > 1 else "")


def _warp_without_flips(ref_skin: Mesh, src, dst, smoothing: float):
    """TPS through the pairs; where it would fold a skin triangle over, relax it (λ × 4, up to 3 times)."""
    lam = smoothing
    for _ in range(4):
        warp = ThinPlateSpline(src, dst, smoothing=lam)
        skin = ref_skin.with_vertices(warp.transform(ref_skin.vertices))
        if metrics.flipped_triangles(ref_skin, skin) == 0:
            break
        lam = max(4 * lam, 0.5)
    return warp, skin, lam


def _through(affine: np.ndarray, pts: np.ndarray, normals: np.ndarray):
    """Points and normals through an affine 4×4 (normals by the inverse transpose, renormalised)."""
    n = normals @ np.linalg.inv(affine[:3, :3])
    return sim.apply(affine, pts), n / np.linalg.norm(n, axis=1, keepdims=True)


def _head_following(reference, skin_vertices: np.ndarray, unit: float):
    """The whole head carried by a TPS that follows the dense skin, then the skin set to it exactly.

    Skull and mandible go through ``HeadModel.warped`` (paired skin–skull landmarks keep their depths); the
    small residual between that TPS and the dense skin moves the skin alone, and the muscles are rebuilt on it.
    """
    from workbench.core.model.muscles import rebuild_muscles

    lm = reference.skin_landmarks.points
    follow = dense_stage.follow_warp(reference.skin, skin_vertices, lm.positions(reference.skin),
                                     lm.positions(reference.skin.with_vertices(skin_vertices)))
    head = reference.warped(ScaledWarp(follow, unit))
    head.skin = reference.skin.with_vertices(skin_vertices * unit)
    rebuild_muscles(head)
    return head


class HeadFit:
    """One fit of ``reference`` (a HeadModel) to ``scan``, stage by stage (see :func:`fit_head`).

    ``run()`` calls the stages in order, under one BLAS thread; each leaves its result in attributes for the next:
    ``prepare`` (checks), ``pose`` (placed or automatic; the working frame), ``initial_landmarks`` (L*),
    ``initial_warp``, ``iterate`` (one feature-mesh refinement), ``dense_correspondence``, ``final_head`` (the whole
    head at the scan's size), ``self_check`` (the confidence, confidence.py).
    """

    def __init__(self, scan: Mesh, reference, landmarks: dict | None = None, iterations: int = 3, progress=None,
                 cancel=None, *, scale_known: bool = True, smoothing: float = SMOOTHING, sample_points: int = 20000,
                 dense: bool = True):
        if iterations < 0 or iterations > 6:
            raise InputError(f"iterations must be between 0 and 6; got {iterations}.")
        self.raw_scan, self.reference, self.placed = scan, reference, landmarks or None
        self.iterations, self.smoothing, self.sample_points, self.dense = iterations, smoothing, sample_points, dense
        self.scale_known = scale_known
        self.use_anchors = True                       # automatic fits: anchors from the scan's relief
        self.anchors: dict = {}                       # anchor landmark → position found (working frame)
        self.steps = _Steps(progress, cancel, total=6 + iterations + int(dense))
        self.warnings: list = []
        self.names, self.ref_pos, self.ref_n = reference_landmarks(reference)
        # set by the stages
        self.scan: Mesh | None = None                 # the checked scan (degenerate triangles dropped)
        self.surface_raw: Surface | None = None       # … as a Surface in its own frame, winding fixed
        self.alignment: Alignment | None = None
        self.unit_doubted = False                     # the stated unit gave no head; a free scale was used
        self.to_std = np.eye(4)                       # scan → working frame (scale-free pose)
        self.given: list = []                         # the placed landmark names, in reference order
        self.rel_scale = 1.0                          # the scan's head size relative to the reference
        self.to_final = np.eye(4)                     # scan → standard frame at the final size
        self.unit = 1.0                               # working-frame mm → final mm
        self.surface: Surface | None = None           # the scan in the working frame
        self.scan_std: Mesh | None = None
        self.pred: LandmarkPrediction | None = None
        self.points = np.zeros((0, 3))                # scan samples for the distance figures (working frame)
        self.point_normals = np.zeros((0, 3))
        self.warp: ThinPlateSpline | None = None      # the current TPS reference → working frame
        self.skin: Mesh | None = None                 # the current skin (working frame)
        self.initial_skin: np.ndarray | None = None
        self.distances: list = []
        self.previous = np.zeros(0)                   # per-sample distances of the last stage (NaN: no counterpart)
        self.meshes: FeatureMeshes | None = None
        self.records: list = []
        self.convergence: list = []
        self.dense_result: dense_stage.DenseResult | None = None
        self.head: HeadModel | None = None
        self.scan_final: Mesh | None = None
        self.surface_final: Surface | None = None     # … as a Surface (the head's checks ask it)
        self.confidence: FitConfidence | None = None

    def run(self) -> FitResult:
        # One BLAS thread: the fit's matrices are small (≤ a few thousand rows), and on shared cores the threads'
        # hand-offs cost more than they gain (the landmark fit's products: 4 s CPU instead of 1 s at load 8)
        with one_blas_thread():
            return self._stages()

    def _stages(self) -> FitResult:
        self.prepare()
        self.pose()
        self.initial_landmarks()
        self.initial_warp()
        for it in range(1, self.iterations + 1):
            self.iterate(it)
        if self.dense:
            self.dense_correspondence()
        self.final_head()
        self.self_check()
        assert self.pred is not None, "initial_landmarks() sets it"
        return FitResult(self.head, self.pred, self.records, self.distances, self.steps.timings, self.to_final,
                         self.alignment, self.convergence, self.warnings, self.scan_final, self.unit,
                         self.initial_skin, self.scan_std, self.dense_result, self.confidence)

    def prepare(self) -> None:
        self.scan = _check_scan(self.raw_scan)
        self.surface_raw = Surface(self.scan, orient=True)
        self.steps("prepare", "scan checked")

    def pose(self) -> None:
        """The working frame: the scan in the reference's standard frame and size (landmarks transfer best
        there); the head is brought to the scan's true size at the end when the unit is known."""
        assert self.surface_raw is not None, "prepare() first"   # run() calls the stages in order
        if self.placed:
            self.to_std, self.given = _placed_pose(self.reference, self.placed, self.surface_raw)
        else:
            search = pose_surface(self.surface_raw)
            try:
                self.alignment = _auto_pose(self.reference, search, self.scale_known)
            except NotAHead:
                if not self.scale_known:
                    raise
                self.alignment = _auto_pose(self.reference, search, False)   # the unit may be the mistake
                self.scale_known, self.unit_doubted = False, True
                self.warnings.append(f"at the stated unit no head fits; with a free scale it does, at "
                                     f"{1 / self.alignment.scale:.3g}× the reference's size: the unit is probably "
                                     "wrong (check --units). The head keeps the reference's size; exports still "
                                     "overlay the scan.")
            self.to_std = self.alignment.scan_to_std
        self.rel_scale = 1.0 / sim.scale_of(self.to_std)
        self.to_final = np.diag([self.rel_scale] * 3 + [1.0]) @ self.to_std if self.scale_known else self.to_std
        self.unit = self.rel_scale if self.scale_known else 1.0
        if self.scale_known and not (SCALE_WARN[0] <= self.rel_scale <= SCALE_WARN[1]):
            self.warnings.append(f"the scan's head is {self.rel_scale:.2f}× the size of the reference head in the "
                                 "stated units; the unit is probably wrong (a scan 10× off is in cm or m, not mm): "
                                 "check --units.")
        self.steps("pose", "pose found" + (" from landmarks" if self.placed else " automatically"))

    def initial_landmarks(self) -> None:
        """L*: the placed landmarks and the rest predicted (§6.1), or the automatic pose's proposals."""
        assert self.scan is not None and self.surface_raw is not None, "prepare() first"
        self.surface = self.surface_raw.moved(sim.apply(self.to_std, self.scan.vertices))
        self.scan_std = self.surface.mesh
        if self.placed:
            placed = {n: sim.apply(self.to_std, np.asarray(self.placed[n], float)[None])[0] for n in self.given}
            self.pred = predict_landmarks(self.reference, placed, self.surface)
        else:  # reference landmarks through an affine refinement of the pose (a longer/wider face), then snapped
            assert self.alignment is not None and self.alignment.affine is not None, "pose() sets it"
            aff = self.alignment.affine @ np.linalg.inv(self.to_std)          # working frame → reference
            pos, ok, dist, conf = propose_landmarks(self.alignment, aff, self.names, self.ref_pos, self.ref_n,
                                                    self.surface)
            self.pred = LandmarkPrediction(self.names, pos, ["predicted" if o else "mid-air" for o in ok], dist,
                                           conf, None)
            if self.use_anchors:
                self.anchors = self._anchors()
                if len(self.anchors) > 3:
                    self.pred = predict_landmarks(self.reference, self.anchors, self.surface)
                elif self.anchors:   # too few for a spline (a face cut under the nose): from the proposals
                    self.pred = predict_from(self.reference, self.anchors, self.pred.positions, self.surface)
        on = sum(s != "mid-air" for s in self.pred.status)
        self.steps("landmarks", f"{on} of {len(self.names)} landmarks on the scan")

    def _anchors(self) -> dict:
        """Anchors (PROFILE_LANDMARKS, the mouth's ends, BROW_LANDMARKS, PIT_LANDMARKS) found on the scan's relief
        near the pose's proposals; none when fewer than 3 or no nose tip are found (too little to predict from).
        Three are what a face cut under the nose gives (the nose tip and the inner eye corners)."""
        assert self.surface is not None and self.pred is not None, "initial_landmarks() sets them"
        warp = ThinPlateSpline(self.ref_pos, self.pred.positions, smoothing=self.smoothing, names=self.names)
        skin = self.reference.skin.with_vertices(warp.transform(self.reference.skin.vertices))
        # the relief is read in the face's own lean
        lean, feats = profile_features.leaned_reference_features(self.reference.skin,
                                                                 dict(zip(self.names, self.ref_pos)))
        surface = lean.surface(self.surface)
        found = {}
        for m in profile_features.match_features(feats, lean.mesh(skin), surface):
            if m.name in PROFILE_LANDMARKS and m.found is not None and m.offset <= ANCHOR_MOVE_MM:
                found[PROFILE_LANDMARKS[m.name]] = m.found
        now = {n: lean.to(p) for n, p in zip(self.names, self.pred.positions)}
        if "sto" in found:
            both = np.array([now["ch_r"], now["ch_l"]])
            # followed out to the proposals at most: a real mouth's fissure fades before its corners
            ends = profile_features.mouth_corners(surface, found["sto"], both[:, 0])
            if ends is not None and np.linalg.norm(ends - both, axis=1).max() <= ANCHOR_MOVE_MM:
                found["ch_r"], found["ch_l"] = ends
        for name in BROW_LANDMARKS:
            hit = profile_features.nearest_on_line(surface, now[name], +1, ANCHOR_MOVE_MM)
            if hit is not None:
                found[name] = hit
        for name in PIT_LANDMARKS:
            hit = profile_features.deepest_near(surface, now[name], PIT_REACH_MM)
            if hit is not None:
                found[name] = hit
        found = {n: lean.back(p) for n, p in found.items()}
        return found if len(found) >= 3 and "prn" in found else {}

    def initial_warp(self) -> None:
        """TPS reference landmarks → L*, and the scan samples every later distance figure uses."""
        assert self.scan is not None and self.surface is not None and self.pred is not None, "initial_landmarks()"
        n = min(self.sample_points, max(2000, len(self.scan.faces)))
        self.points, faces = self.surface.sample(n, seed=1)
        self.point_normals = self.surface.normals[faces]
        self.warp = ThinPlateSpline(self.ref_pos, self.pred.positions, smoothing=self.smoothing, names=self.names)
        self.skin = self.reference.skin.with_vertices(self.warp.transform(self.reference.skin.vertices))
        self.initial_skin = self.skin.vertices.copy()
        summary, self.previous = self._distances()
        self.distances.append(summary)
        self.meshes = FeatureMeshes(np.asarray(self.reference.feature_mesh, np.int64), self.pred.positions.copy(),
                                    self.ref_pos.copy(), np.ones(len(self.names), bool),
                                    np.zeros(len(self.names), int))
        self.steps("initial_warp", f"initial warp: median {summary['median_mm']:.2f} mm")

    def iterate(self, it: int) -> None:
        """One feature-mesh refinement (refine.py), the TPS through all pairs, and the convergence figure."""
        assert self.meshes is not None and self.warp is not None, "initial_warp() first"
        assert self.surface is not None and self.skin is not None, "initial_warp() first"
        m = self.meshes
        f_vertices = np.where(m.accepted[:, None], self.warp.transform(np.nan_to_num(m.source)), m.target)
        self.meshes, rec = refine_once(m, f_vertices, self.surface, self.skin, self.reference.skin, it)
        t0 = time.perf_counter()
        src, dst = self.meshes.pairs()
        self.warp, self.skin, lam = _warp_without_flips(self.reference.skin, src, dst, self.smoothing)
        rec.timings["warp_s"] = time.perf_counter() - t0
        rec.timings["smoothing"] = lam
        summary, cur = self._distances()
        rec.timings["distance"] = summary
        self.distances.append(summary)
        both = np.isfinite(cur) & np.isfinite(self.previous)
        diff = np.abs(cur[both] - self.previous[both])
        self.convergence.append(float(np.median(diff)) if both.any() else float("nan"))
        self.previous = cur
        self.records.append(rec)
        self.steps(f"iteration_{it}", f"iteration {it}: {rec.accepted_new} new pairs, median "
                   f"{summary['median_mm']:.2f} mm")

    def dense_correspondence(self) -> None:
        assert self.pred is not None and self.skin is not None and self.surface is not None, "initial_warp() first"
        fixed = np.array([self.names.index(n) for n in (self.given or list(self.anchors))], int)  # placed/anchors stay
        pins = (self.reference.skin_landmarks.points.subset(fixed), self.pred.positions[fixed])
        self.dense_result = dense_stage.dense_fit(self.skin, self.surface, reference=self.reference.skin, pins=pins)
        if self.dense_result.backed_off.all():
            self.warnings.append("the dense correspondence stage could not avoid folding the skin and was dropped: "
                                 "the fitted skin is the feature-mesh refinement's smooth warp (less close to the "
                                 "scan).")
        self.skin = self.reference.skin.with_vertices(self.dense_result.vertices)
        summary, _ = self._distances()
        self.distances.append(summary)
        self.steps("dense", f"dense correspondence: median {summary['median_mm']:.2f} mm")

    def final_head(self) -> None:
        """The whole head at the scan's size, its frame, per-vertex scan distance and landmark status."""
        assert self.scan is not None and self.surface_raw is not None, "prepare() first"
        assert self.skin is not None and self.meshes is not None, "initial_warp() first"
        if self.dense:
            head = _head_following(self.reference, self.skin.vertices, self.unit)
        else:
            head = self.reference.warped(ScaledWarp(self.warp, self.unit))
        head.standard_to_scan = np.linalg.inv(self.to_final)
        assert self.surface is not None, "initial_landmarks() sets it"
        self.surface_final = surface = self.surface.moved(sim.apply(self.to_final, self.scan.vertices))
        self.scan_final = surface.mesh
        head.skin_fields["scan_distance"] = metrics.skin_scan_distance(head.skin, surface)
        fitted = head.skin_landmark_positions()
        on_scan = partial.with_data(surface, np.array([fitted[n] for n in self.names]))
        head.landmark_status = {n: "placed" if n in self.given else ("refined" if on_scan[k] else "mid-air")
                                for k, n in enumerate(self.names)}
        head.metadata = dict(head.metadata)
        head.metadata["fit"] = {"iterations": self.iterations, "pairs": int(self.meshes.accepted.sum()),
                                "median_mm": self.distances[-1]["median_mm"], "p95_mm": self.distances[-1]["p95_mm"],
                                "initialisation": "landmarks" if self.placed else "automatic",
                                "scale_known": bool(self.scale_known), "dense": bool(self.dense)}
        if self.anchors:                      # found on the scan's own relief (automatic fits): for the record
            head.metadata["fit"]["anchors"] = ", ".join(n for n in self.names if n in self.anchors)
        self.head = head
        self.steps("final_warp", "head rebuilt (skull, muscles)")

    def self_check(self) -> None:
        """The confidence from independent evidence (confidence.py), kept in the head's metadata."""
        assert self.head is not None and self.surface_final is not None, "final_head() first"
        check = FitAssessment(self.head, self.reference, self.surface_final, alignment=self.alignment,
                              placed=self.given, unit_doubted=self.unit_doubted, relative_scale=self.rel_scale)
        self.confidence = check.run()
        self.head.metadata["fit"].update(confidence_metadata(self.confidence))
        self.steps("self_check", self.confidence.summary())

    def _distances(self) -> tuple[dict, np.ndarray]:
        assert self.skin is not None, "initial_warp() sets it"
        d, ok = metrics.scan_to_skin(self.points, self.point_normals, self.skin)
        d = d * self.unit
        return metrics.summary(d, ok), np.where(ok, d, np.nan)


def confidence_metadata(conf: FitConfidence) -> dict:
    """The flat head-metadata fields of a confidence (the head file, the case and the report read them)."""
    return {"confidence": conf.score, "confidence_threshold": conf.threshold,
            "confidence_mark": conf.mark, "low_confidence_accepted": bool(conf.accepted_low),
            "face_coverage": conf.coverage, "mid_air_landmarks": ", ".join(conf.mid_air),
            "partial_face": conf.partial,
            "confidence_reasons": "; ".join(c.reason for c in conf.failing())}


def fit_head(scan: Mesh, reference, landmarks: dict | None = None, iterations: int = 3, progress=None,
             cancel=None, *, scale_known: bool = True, smoothing: float = SMOOTHING,
             sample_points: int = 20000, dense: bool = True) -> FitResult:
    """Fit ``reference`` (a HeadModel) to ``scan`` (mm; any frame); ``landmarks``: name → (3,) on the scan.

    ``scale_known=False`` when the scan's unit is unknown (the size is then estimated from the fit).
    ``dense=False`` skips the dense correspondence stage (the skin is then the refinement's TPS image).
    Returns a FitResult whose head keeps the reference skin's topology and carries ``standard_to_scan``;
    ``result.confidence`` is the self-check (a low one is for the caller to refuse or mark).
    """
    return HeadFit(scan, reference, landmarks, iterations, progress, cancel, scale_known=scale_known,
                   smoothing=smoothing, sample_points=sample_points, dense=dense).run()
