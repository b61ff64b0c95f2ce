"""Fit the reference head to a raw scan (paper §6): pose, landmarks, feature-mesh refinement, dense
correspondence (dense.py), final warp of the whole head."""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from workbench.core.errors import Cancelled, InputError, LandmarkError
from workbench.core.fitting import dense as dense_stage
from workbench.core.fitting import metrics
from workbench.core.fitting.align import Alignment, align_scan
from workbench.core.fitting.predict import SNAP_MM, LandmarkPrediction, predict_landmarks, reference_landmarks, snap
from workbench.core.fitting.refine import FeatureMeshes, IterationRecord, refine_once
from workbench.core.fitting.regions import propose_landmarks
from workbench.core.fitting.surface import Surface
from workbench.core.geometry import similarity as sim
from workbench.core.geometry.mesh import Mesh
from workbench.core.geometry.warp import SimilarityWarp, ThinPlateSpline

# TPS smoothing λ (mm): a little relaxation so one slightly wrong pair cannot pull a spike into the skin.
SMOOTHING = 0.5
FAR_MM = 30.0             # a placed landmark farther than this from the scan is a mistake, not "mid-air"
CONTRADICT_MM = 30.0      # a placed landmark this far from where the others put it is contradictory
SCALE_WARN = (0.6, 1.6)   # head size relative to the reference beyond which the stated unit is doubted
# A scan is refused as "not a head" when the pose fit leaves this median distance (mm) or covers less face.
NOT_HEAD_MEDIAN_MM, NOT_HEAD_EVIDENCE = 4.0, 0.6   # calibrated: heads 0.77-0.82, bare skull 0.45 (docs/fitting.md)
FACE_LANDMARKS = {"ex", "en", "prn", "ch", "sn", "n", "g", "ls", "li", "sto", "al", "pg", "c'", "se", "sbal", "ac"}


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


def face_mask(reference) -> np.ndarray:
    """Skin faces of the face region: in front of the ears, above the chin (used to judge coverage)."""
    pos = reference.skin_landmark_positions()
    c = reference.skin.vertices[reference.skin.faces].mean(1)
    z0 = np.mean([pos[n][2] for n in ("t_r", "t_l") if n in pos]) if "t_r" in pos else np.median(c[:, 2])
    y0 = pos["gn"][1] if "gn" in pos else np.percentile(c[:, 1], 15)
    return (c[:, 2] > z0) & (c[:, 1] > y0)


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


def _auto_pose(reference, scan: Surface, scale_known: bool) -> Alignment:
    ref = Surface(reference.skin)
    names, ref_pos, ref_n = reference_landmarks(reference)
    face = np.array([n.split("_")[0] in FACE_LANDMARKS for n in names])

    def evidence(affine: np.ndarray) -> float:
        inv = np.linalg.inv(affine)
        moved, moved_n = _through(inv, ref_pos[face], ref_n[face])
        return float(snap(moved, moved_n, scan, SNAP_MM * sim.scale_of(inv))[1].mean())

    a = align_scan(scan, ref, face_mask(reference), unit_mm=1.0 if scale_known else None, landmarks=evidence,
                   reference_landmarks=dict(zip(names, ref_pos)))
    if a.face_evidence < NOT_HEAD_EVIDENCE or a.median_mm > NOT_HEAD_MEDIAN_MM:
        raise NotAHead(f"this does not look like a head scan: the best alignment with the reference head "
                       f"leaves a median distance of {a.median_mm:.1f} mm and only {a.face_evidence:.0%} of the "
                       "face landmarks (eyes, nose, mouth) find a matching surface. Check that the file is a head "
                       "or face surface (not a skull or an object), or place landmarks (--landmarks) to fit it "
                       "anyway.")
    return a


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


def _distances(scan_std: Surface, pts, normals, skin: Mesh, unit: float) -> tuple[dict, np.ndarray]:
    d, ok = metrics.scan_to_skin(pts, normals, skin)
    d = d * unit
    return metrics.summary(d, ok), np.where(ok, d, np.nan)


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


def fit_head(scan: Mesh, reference, landmarks: dict | None = None, iterations: int = 3, progress=None,
             cancel=None, *, scale_known: bool = True, smoothing: float = SMOOTHING,
             sample_points: int = 20000, dense: bool = True) -> FitResult:
    """Fit ``reference`` (a HeadModel) to ``scan`` (mm; any frame); ``landmarks``: name → (3,) on the scan.

    ``scale_known=False`` when the scan's unit is unknown (the size is then estimated from the fit).
    ``dense=False`` skips the dense correspondence stage (the skin is then the refinement's TPS image).
    Returns a FitResult whose head keeps the reference skin's topology and carries ``standard_to_scan``.
    """
    if iterations < 0 or iterations > 6:
        raise InputError(f"iterations must be between 0 and 6; got {iterations}.")
    steps = _Steps(progress, cancel, total=5 + iterations + int(dense))
    warnings: list = []
    scan = _check_scan(scan)
    surface_raw = Surface(scan, orient=True)
    steps("prepare", "scan checked")
    # Work in the reference's size (scale-free pose: landmarks and the feature mesh then match best); the
    # head is brought to the scan's true size at the end when the unit is known.
    if landmarks:
        to_std, given = _placed_pose(reference, landmarks, surface_raw)
        alignment = None
    else:
        try:
            alignment = _auto_pose(reference, surface_raw, scale_known)
        except NotAHead:
            if not scale_known:
                raise
            alignment = _auto_pose(reference, surface_raw, False)   # the stated unit may be the mistake
            scale_known = False
            warnings.append(f"at the stated unit no head fits; with a free scale it does, at "
                            f"{1 / alignment.scale:.3g}× the reference's size: the unit is probably wrong "
                            "(check --units). The head keeps the reference's size; exports still overlay the scan.")
        to_std, given = alignment.scan_to_std, []
    rel_scale = 1.0 / sim.scale_of(to_std)                # the scan's head size relative to the reference
    to_final = np.diag([rel_scale] * 3 + [1.0]) @ to_std if scale_known else to_std
    unit = rel_scale if scale_known else 1.0              # working-frame mm → final mm
    if scale_known and not (SCALE_WARN[0] <= rel_scale <= SCALE_WARN[1]):
        warnings.append(f"the scan's head is {rel_scale:.2f}× the size of the reference head in the stated units; "
                        "the unit is probably wrong (a scan 10× off is in cm or m, not mm): check --units.")
    steps("pose", "pose found" + (" from landmarks" if landmarks else " automatically"))
    scan_std = Mesh(sim.apply(to_std, scan.vertices), surface_raw.mesh.faces, scan.name)
    surface = Surface(scan_std)
    names, ref_pos, ref_n = reference_landmarks(reference)
    if landmarks:
        placed = {n: sim.apply(to_std, np.asarray(landmarks[n], float)[None])[0] for n in given}
        pred = predict_landmarks(reference, placed, surface)
    else:  # reference landmarks through an affine refinement of the pose (a longer/wider face), then snapped
        aff = alignment.affine @ np.linalg.inv(to_std)            # working frame → reference
        pos, ok, dist, conf = propose_landmarks(alignment, aff, names, ref_pos, ref_n, surface)
        pred = LandmarkPrediction(names, pos, ["predicted" if o else "mid-air" for o in ok], dist, conf, None)
    steps("landmarks", f"{sum(s != 'mid-air' for s in pred.status)} of {len(names)} landmarks on the scan")
    pts, pfaces = surface.sample(min(sample_points, max(2000, len(scan.faces))), seed=1)
    pnorm = surface.normals[pfaces]
    warp = ThinPlateSpline(ref_pos, pred.positions, smoothing=smoothing, names=names)
    skin = reference.skin.with_vertices(warp.transform(reference.skin.vertices))
    initial_skin = skin.vertices.copy()
    dist_summary, prev = _distances(surface, pts, pnorm, skin, unit)
    distances = [dist_summary]
    steps("initial_warp", f"initial warp: median {dist_summary['median_mm']:.2f} mm")
    meshes = FeatureMeshes(np.asarray(reference.feature_mesh, np.int64), pred.positions.copy(), ref_pos.copy(),
                           np.ones(len(names), bool), np.zeros(len(names), int))
    records: list[IterationRecord] = []
    convergence = []
    for it in range(1, iterations + 1):
        f_vertices = np.where(meshes.accepted[:, None], warp.transform(np.nan_to_num(meshes.source)),
                              meshes.target)
        meshes, rec = refine_once(meshes, f_vertices, surface, skin, reference.skin, it)
        t0 = time.perf_counter()
        src, dst = meshes.pairs()
        warp, skin, lam = _warp_without_flips(reference.skin, src, dst, smoothing)
        rec.timings["warp_s"] = time.perf_counter() - t0
        rec.timings["smoothing"] = lam
        dist_summary, cur = _distances(surface, pts, pnorm, skin, unit)
        rec.timings["distance"] = dist_summary
        distances.append(dist_summary)
        both = np.isfinite(cur) & np.isfinite(prev)
        convergence.append(float(np.median(np.abs(cur[both] - prev[both]))) if both.any() else float("nan"))
        prev = cur
        records.append(rec)
        steps(f"iteration_{it}", f"iteration {it}: {rec.accepted_new} new pairs, median "
              f"{dist_summary['median_mm']:.2f} mm")
    dense_result = None
    if dense:
        fixed = np.array([names.index(n) for n in given], int)   # placed landmarks stay where they were put
        pins = (reference.skin_landmarks.points.subset(fixed), pred.positions[fixed])
        dense_result = dense_stage.dense_fit(skin, surface, reference=reference.skin, pins=pins)
        if dense_result.backed_off.all():
            warnings.append("the dense correspondence stage could not avoid folding the skin and was dropped: the "
                            "fitted skin is the feature-mesh refinement's smooth warp (less close to the scan).")
        skin = reference.skin.with_vertices(dense_result.vertices)
        dist_summary, _ = _distances(surface, pts, pnorm, skin, unit)
        distances.append(dist_summary)
        steps("dense", f"dense correspondence: median {dist_summary['median_mm']:.2f} mm")
        head = _head_following(reference, skin.vertices, unit)
    else:
        head = reference.warped(ScaledWarp(warp, unit))
    head.standard_to_scan = np.linalg.inv(to_final)
    scan_final = Mesh(sim.apply(to_final, scan.vertices), surface_raw.mesh.faces, scan.name)
    surface = Surface(scan_final)
    head.skin_fields["scan_distance"] = metrics.skin_scan_distance(head.skin, surface)
    status = {}
    fitted = head.skin_landmark_positions()
    on_scan = surface.closest(np.array([fitted[n] for n in names]))[2] <= 2.0
    for k, n in enumerate(names):
        status[n] = "placed" if n in given else ("refined" if on_scan[k] else "mid-air")
    head.landmark_status = status
    head.metadata = dict(head.metadata)
    head.metadata["fit"] = {"iterations": iterations, "pairs": int(meshes.accepted.sum()),
                            "median_mm": distances[-1]["median_mm"], "p95_mm": distances[-1]["p95_mm"],
                            "initialisation": "landmarks" if landmarks else "automatic",
                            "scale_known": bool(scale_known), "dense": bool(dense)}
    steps("final_warp", "head rebuilt (skull, muscles)")
    return FitResult(head, pred, records, distances, steps.timings, to_final, alignment, convergence, warnings,
                     scan_final, unit, initial_skin, scan_std, dense_result)
