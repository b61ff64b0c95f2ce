"""Fitting the reference head to scans: synthetic scans from the reference head (truth known), bad input."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from fitting_synth import GIVEN, HELD_OUT, face_scan, random_pose, smooth_warp, truth_landmarks

from workbench.core.errors import Cancelled, InputError, LandmarkError
from workbench.core.fitting import dense, fit_head, metrics, predict_landmarks
from workbench.core.fitting import featuremesh as fm
from workbench.core.fitting.predict import (
    AFFINE_LANDMARKS,
    landmark_warp_from,
    patch_affine,
    patch_match,
    reference_landmarks,
)
from workbench.core.fitting.surface import Surface
from workbench.core.geometry.mesh import Mesh, unique_edges


@pytest.fixture(scope="module")
def ref():
    from workbench.core.reference.heads import load_reference

    return load_reference()


@pytest.fixture(scope="module")
def synthetic(ref):
    warp = smooth_warp(ref, seed=0)
    truth, skin = truth_landmarks(ref, warp)
    return truth, skin, face_scan(skin, seed=0)


@pytest.fixture(scope="module")
def fitted(ref, synthetic):
    truth, _, scan = synthetic
    seen = []
    result = fit_head(scan, ref, landmarks={n: truth[n] for n in GIVEN}, progress=lambda f, m: seen.append(f))
    return result, seen


def _errors(head, truth, names, to_scan=np.eye(4)):
    pos = head.skin_landmark_positions()
    s = head.standard_to_scan
    out = []
    for n in names:
        p = pos[n] @ s[:3, :3].T + s[:3, 3]
        t = truth[n] @ to_scan[:3, :3].T + to_scan[:3, 3]
        out.append(np.linalg.norm(p - t) / np.cbrt(np.linalg.det(to_scan[:3, :3])))
    return np.array(out)


def test_subdivision_and_flips_keep_a_consistent_surface():
    # an octahedron: closed, outward; after 1-to-3 split + flips every edge still has two opposite uses
    v = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1.0]])
    t = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    new, mids = fm.subdivide(t, len(v))
    assert new.shape == (24, 3) and list(mids) == list(range(6, 14))
    flipped = fm.flip_old_edges(new)
    edges = flipped[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    directed = {tuple(e) for e in edges}
    assert len(directed) == len(edges) and all((b, a) in directed for a, b in directed)
    # no edge between two old vertices survives: √3 subdivision flipped them all
    assert not any(a < 6 and b < 6 for a, b in edges)
    centres = np.vstack([v, v[t].mean(1) * 1.2])
    n = fm.filtered_normals(centres, flipped)
    assert ((n * centres[flipped].mean(1)).sum(1) > 0).all()       # still outward


def test_fit_with_landmarks_transfers_held_out_landmarks(ref, synthetic, fitted):
    truth, _, scan = synthetic
    result, seen = fitted
    err = _errors(result.head, truth, HELD_OUT)
    # measured 0.47 / 1.35 mm with the joint landmark fit (before it 0.58 / 1.97; no patch matching 1.99 / 4.19).
    # Over seeds 0-7 the worst is under 2 mm on 6 (2.82 and 2.18 mm on seeds 1 and 4), see fitting.md
    assert np.median(err) < 0.8 and err.max() < 2.0, dict(zip(HELD_OUT, err.round(2)))
    d = result.distances
    assert d[-1]["median_mm"] < 0.5 and d[-1]["median_mm"] < d[0]["median_mm"]
    assert result.pairs_per_iteration[0] > 60 and result.pairs_per_iteration == sorted(result.pairs_per_iteration)
    # topology of the reference skin is kept, nothing folded
    assert result.head.skin.faces.shape == ref.skin.faces.shape and (result.head.skin.faces == ref.skin.faces).all()
    assert metrics.flipped_triangles(ref.skin, result.head.skin) == 0
    assert seen == sorted(seen) and seen[-1] == 1.0
    sd = result.head.skin_fields["scan_distance"]
    assert sd.shape == (ref.skin.n_vertices,) and np.isnan(sd).any() and np.nanmedian(sd) < 0.5
    assert result.head.landmark_status["prn"] == "placed" and result.head.landmark_status["ex_r"] == "refined"


def test_iteration_records_hold_feature_meshes(fitted):
    result, _ = fitted
    r0, r1 = result.iterations[0], result.iterations[1]
    assert len(r1.triangles) == 3 * len(r0.triangles)
    assert r0.barycentric.shape == (len(r0.triangles), 3) and np.allclose(r0.barycentric.sum(1), 1)
    accepted = np.isfinite(r0.displacement)
    assert r0.accepted_new == accepted.sum() > 0
    assert len(result.convergence) == 3 and result.convergence[-1] < result.convergence[0] * 2


def test_predict_landmarks_snaps_or_leaves_in_mid_air(ref, synthetic):
    truth, _, scan = synthetic
    placed = {n: truth[n] for n in ("ex_r", "ex_l", "prn", "sto")}
    pred = predict_landmarks(ref, placed, scan)
    status = pred.status_dict()
    assert all(status[n] == "placed" for n in placed)
    assert status["op"] == "mid-air" and status["v"] in ("mid-air", "predicted")   # no scan at the back
    on = [n for n in ("n", "sn", "pg", "ch_r", "al_l") if status[n] == "predicted"]
    assert len(on) >= 4
    err = np.array([np.linalg.norm(pred.as_dict()[n] - truth[n]) for n in on])
    assert np.median(err) < 5.0
    # three landmarks: a similarity; adding a fourth changes (improves) the prediction
    three = predict_landmarks(ref, {n: truth[n] for n in ("ex_r", "ex_l", "prn")}, scan)
    e3 = np.linalg.norm(three.as_dict()["pg"] - truth["pg"])
    e4 = np.linalg.norm(predict_landmarks(ref, {n: truth[n] for n in ("ex_r", "ex_l", "prn", "pg")},
                                          scan).as_dict()["pg"] - truth["pg"])
    assert e4 < 1e-6 < e3


def test_automatic_fit_in_any_pose_and_unit(ref, synthetic):
    truth, _, scan = synthetic
    posed, m = random_pose(scan, seed=2, scale=0.001)             # metres, turned, moved
    result = fit_head(posed, ref, scale_known=False)
    err = _errors(result.head, truth, HELD_OUT + ("prn", "n", "sto"), m)
    assert np.median(err) < 5.0, dict(zip(HELD_OUT, err.round(1)))
    assert abs(np.cbrt(np.linalg.det(result.head.standard_to_scan[:3, :3])) - 0.001) < 1e-4
    assert result.distances[-1]["median_mm"] < 1.0


def test_bad_scans_are_refused(ref):
    with pytest.raises(InputError, match="empty"):
        fit_head(Mesh(np.zeros((0, 3)), np.zeros((0, 3))), ref)
    bad = ref.skin.copy()
    bad.vertices[5] = np.nan
    with pytest.raises(InputError, match="NaN"):
        fit_head(bad, ref)
    import trimesh

    box = trimesh.creation.box([150, 210, 180]).subdivide().subdivide().subdivide()
    with pytest.raises(InputError, match="does not look like a head"):
        fit_head(Mesh(box.vertices, box.faces), ref)


def test_bad_landmarks_are_refused(ref, synthetic):
    truth, _, scan = synthetic
    good = {n: truth[n] for n in GIVEN}
    with pytest.raises(LandmarkError, match="far from the scan"):
        fit_head(scan, ref, landmarks={**good, "prn": truth["prn"] + [0, 0, 80]})
    with pytest.raises(LandmarkError, match="same position"):
        fit_head(scan, ref, landmarks={**good, "sn": truth["prn"]})
    swapped = {**good, "zy_r": truth["zy_l"], "zy_l": truth["zy_r"], "go_r": truth["go_l"], "go_l": truth["go_r"]}
    with pytest.raises(LandmarkError, match="contradict"):
        fit_head(scan, ref, landmarks=swapped)
    with pytest.raises(LandmarkError, match="not skin landmarks"):
        fit_head(scan, ref, landmarks={**good, "nasion": truth["n"]})
    with pytest.raises(LandmarkError, match="at least 3"):
        fit_head(scan, ref, landmarks={"prn": truth["prn"], "n": truth["n"]})


def test_cancel_stops_between_stages(ref, synthetic):
    truth, _, scan = synthetic
    calls = []

    def cancel():
        calls.append(1)
        return len(calls) >= 3

    with pytest.raises(Cancelled):
        fit_head(scan, ref, landmarks={n: truth[n] for n in GIVEN}, cancel=cancel)
    assert len(calls) == 3


def test_wrong_unit_is_warned(ref, synthetic):
    truth, _, scan = synthetic
    big = Mesh(scan.vertices * 10, scan.faces)                      # "mm" that are really tenths of mm
    result = fit_head(big, ref, landmarks={n: truth[n] * 10 for n in GIVEN}, iterations=0)
    assert any("unit is probably wrong" in w for w in result.warnings)


def test_wrong_unit_without_landmarks_falls_back_to_a_free_scale(ref, synthetic):
    _, _, scan = synthetic
    big = Mesh(scan.vertices * 10, scan.faces)                      # stated mm, really tenths of mm
    result = fit_head(big, ref, iterations=0)
    assert any("unit is probably wrong" in w for w in result.warnings)
    # the head keeps the reference's size and the transform carries the factor 10 back onto the scan
    assert abs(np.cbrt(np.linalg.det(result.head.standard_to_scan[:3, :3])) - 10.0) < 1.0


def _in_scan_frame(head):
    s = head.standard_to_scan
    return head.skin.vertices @ s[:3, :3].T + s[:3, 3]


def test_dense_stage_puts_the_skin_on_the_true_surface(ref, synthetic, fitted):
    _, truth_skin, scan = synthetic
    result, _ = fitted
    skin = _in_scan_frame(result.head)
    seen = np.isfinite(result.head.skin_fields["scan_distance"])        # vertices where the scan has data
    d = Surface(truth_skin).closest(skin)[2]
    # the refinement's TPS alone leaves ~0.4 / 1.7 mm (docs/performance.md); measured 0.04 / 0.2 mm
    assert np.median(d[seen]) < 0.15 and np.percentile(d[seen], 95) < 0.6, np.percentile(d[seen], [50, 95])
    assert result.distances[-1]["median_mm"] < 0.5 * result.distances[-2]["median_mm"]
    assert result.dense.accepted.sum() > 0.6 * seen.sum()
    fitted_skin = ref.skin.with_vertices(skin)
    assert metrics.flipped_triangles(ref.skin, fitted_skin) == 0
    assert metrics.self_intersections(fitted_skin) <= metrics.self_intersections(ref.skin)
    # same vertices, same order: every reference vertex is still the same place on the head (the truth skin is
    # the reference skin warped, so vertex k must land near truth vertex k, not just anywhere on the surface)
    assert np.median(np.linalg.norm(skin - truth_skin.vertices, axis=1)[seen]) < 2.0


def _before_the_ears(ref) -> np.ndarray:
    """Skin vertices 20 mm or more in front of the tragions: the face. On the calibrated head a vertex behind the
    left helix has no scan point of its own while its neighbours on the helix do, and the dense stage follows
    the ear's fold there (1.1 mm against the neighbours' mean); the smoothness asked for is the face's."""
    return ref.skin.vertices[:, 2] > ref.skin_landmark_positions()["t_r"][2] + 20.0


def test_dense_stage_stays_smooth_where_the_scan_has_no_data(ref, synthetic, fitted):
    _, truth_skin, scan = synthetic
    result, _ = fitted
    r = result.dense
    no_data = np.isnan(result.head.skin_fields["scan_distance"])
    move = r.vertices - r.start                                          # what the dense stage added
    lap = dense.graph_laplacian(ref.skin.faces, ref.skin.n_vertices)
    rough = np.linalg.norm(lap @ move, axis=1) / np.asarray(lap.diagonal())   # move minus neighbours' mean
    no_data &= _before_the_ears(ref)
    assert no_data.sum() > 150 and rough[no_data].max() < 0.5, np.sort(rough[no_data])[-5:]
    # the holes (6 mm round) are bridged on the true surface, not pulled into them or spiked over them
    skin = _in_scan_frame(result.head)
    inside = Surface(scan).closest(truth_skin.vertices)[2] > 2.0         # truth vertices the scan lacks …
    inside &= truth_skin.vertices[:, 2] > -10.0                          # … in the face (holes, not the crop)
    d = Surface(truth_skin).closest(skin)[2]
    # measured: median 0.4, max 1.24 mm (a 6 mm hole on the nose is bridged by the smooth regulariser)
    assert inside.sum() > 10 and np.median(d[inside]) < 0.7 and d[inside].max() < 2.0, np.sort(d[inside])[-5:]


def test_patch_match_recovers_a_tangential_slide(ref):
    # the scan is the reference skin slid 1.5 mm sideways: a closest-point snap sees almost nothing at the
    # corners of eyes and mouth, the matched neighbourhood finds the slide
    slide = np.array([1.5, 0.0, 0.0])
    scan = Surface(ref.skin.with_vertices(ref.skin.vertices + slide))
    names, pos, _ = reference_landmarks(ref)
    shift, trusted = patch_match(ref.skin, ref.skin.vertices, pos, scan)
    corners = [names.index(n) for n in ("en_r", "en_l", "ch_r", "ch_l", "al_r", "al_l", "prn")]
    assert trusted[corners].all()
    err = np.linalg.norm(shift[corners] - slide, axis=1)
    # measured 0.03 / 0.48 (ch_l) on the build 1.0 head, 0.02 / 0.62 on the calibrated one (its mouth corner)
    assert np.median(err) < 0.1 and err.max() < 0.7, shift[corners].round(2)
    snapped = scan.closest(pos[corners])[0] - pos[corners]
    assert np.abs(snapped[:, 0]).mean() < 0.5 * np.abs(shift[corners, 0]).mean()   # what a plain snap gets


def test_affine_patch_follows_a_stretched_mouth(ref, synthetic):
    # the synthetic warp widens the mouth: a translated patch leaves ch_l behind, an affine one follows part way
    truth, _, scan = synthetic
    surface = Surface(scan, orient=True)
    names, pos, _ = reference_landmarks(ref)
    idx = [names.index(n) for n in GIVEN]
    warp = landmark_warp_from(pos[idx], np.array([truth[n] for n in GIVEN]), list(GIVEN))
    mouth = [names.index(n) for n in AFFINE_LANDMARKS]
    pred, moved = warp.transform(pos[mouth]), warp.transform(ref.skin.vertices)
    shift, _ = patch_match(ref.skin, moved, pos[mouth], surface)
    stretched, trusted = patch_affine(ref.skin, moved, pos[mouth], pred, surface)
    true = np.array([truth[n] for n in AFFINE_LANDMARKS])
    e_t = np.linalg.norm(pred + shift - true, axis=1)
    e_a = np.linalg.norm(pred + stretched - true, axis=1)
    assert trusted.all()
    k = AFFINE_LANDMARKS.index("ch_l")
    # measured: ch_l 2.38 → 2.02 mm, mouth mean 0.69 → 0.55 mm (lower on 7 of 8 seeds)
    assert e_a[k] < e_t[k] - 0.2 and e_a.mean() < e_t.mean() - 0.08, (e_t.round(2), e_a.round(2))


def test_dense_fit_backs_off_folds(ref, synthetic):
    # far too soft a regulariser makes folds; the stage must undo them locally, not return a folded skin
    _, truth_skin, scan = synthetic
    start = ref.skin.with_vertices(ref.skin.vertices * 1.02)
    r = dense.dense_fit(start, Surface(scan), reference=ref.skin, stiffness=(0.003,), bounds=(6.0,),
                        iterations=2)
    out = ref.skin.with_vertices(r.vertices)
    assert metrics.flipped_triangles(ref.skin, out) == 0
    assert metrics.self_intersections(out) <= metrics.self_intersections(start)
    assert r.vertices.shape == ref.skin.vertices.shape
    assert r.backed_off.any() and not r.backed_off.all()                # it did back off, and only locally
    # the first rounds back off the offending triangles' own vertices, not whole rings around them: measured
    # 245 of 4242 held (a ring around every fold from the first round on held 929)
    assert r.backed_off.sum() < 600, r.backed_off.sum()


def test_dense_softest_level_keeps_vertices_without_data_stiff(ref, fitted, monkeypatch):
    # the last, softest level is for the skin the scan sees; where a vertex has no counterpart of its own it stays
    # at the previous level's stiffness, so the skin there does not roughen
    result, _ = fitted
    r = result.dense
    assert dense.STIFFNESS[-1] < dense.NODATA_STIFFNESS <= dense.STIFFNESS[-2]
    lap = dense.graph_laplacian(ref.skin.faces, ref.skin.n_vertices)
    scan = Surface(result.working_scan)

    def rough(rr):
        no_data = np.isnan(metrics.skin_scan_distance(ref.skin.with_vertices(rr.vertices), scan))
        no_data &= _before_the_ears(ref)
        move = rr.vertices - rr.start
        return (np.linalg.norm(lap @ move, axis=1) / np.asarray(lap.diagonal()))[no_data].max()

    start = ref.skin.with_vertices(r.start)
    kept = dense.dense_fit(start, scan, reference=ref.skin)
    monkeypatch.setattr(dense, "NODATA_STIFFNESS", 0.0)
    soft = dense.dense_fit(start, scan, reference=ref.skin)
    # measured on build 1.4: 0.45, 0.75 without the floor; on build 1.5 (the lids' landmarks moved): 0.16, 0.24
    assert rough(kept) < 0.5 and rough(soft) > 1.3 * rough(kept), (rough(kept), rough(soft))


def test_dense_solve_reuses_its_ordering(ref):
    # every system of one skin has the regulariser's sparsity: the first factorisation's ordering serves the next
    n = ref.skin.n_vertices
    rng = np.random.default_rng(1)
    reg = 0.03 * dense.regulariser(unique_edges(ref.skin.faces), n, np.ones(n))
    x0 = ref.skin.vertices
    b = sp.csr_matrix((0, n))
    order = {}
    for _k in range(2):
        w = rng.random(n) * (rng.random(n) < 0.7)
        target = x0 + rng.normal(0, 2.0, x0.shape)
        plain = dense._solve(reg, w, target, b, np.zeros(0), np.zeros((0, 3)), x0)
        kept = dense._solve(reg, w, target, b, np.zeros(0), np.zeros((0, 3)), x0, order)
        assert "perm" in order and np.allclose(kept, plain, atol=1e-8)
        assert np.abs(plain - x0).max() > 0.5                           # a real solve, not the start back


def test_dense_fit_without_any_data_returns_its_start(ref, synthetic):
    # a scan far from the skin gives no data term at all: the regulariser alone must leave the skin where it is
    # (its tiny diagonal pulled towards the origin and moved the whole skin by minus its mean, ~39 mm)
    _, _, scan = synthetic
    far = Surface(scan.with_vertices(scan.vertices + 500.0))
    r = dense.dense_fit(ref.skin, far, reference=ref.skin)
    assert not r.accepted.any() and np.abs(ref.skin.vertices.mean(0)).max() > 5.0
    tol = 1e-8 * np.abs(ref.skin.vertices).max()               # round-off of a solve over ~100 mm coordinates
    assert np.abs(r.vertices - ref.skin.vertices).max() < tol, np.abs(r.vertices - ref.skin.vertices).max()


def test_dense_folds_count_a_failed_solve(ref):
    x = ref.skin.vertices.copy()
    normals = ref.skin.face_normals()
    assert not dense._folds(normals, normals, ref.skin.faces, x).any()
    x[7] = np.nan
    bad = dense._folds(normals, normals, ref.skin.faces, x)
    assert bad.sum() == (ref.skin.faces == 7).any(1).sum() > 0


def test_skull_follows_the_dense_skin_at_the_paired_landmarks(ref, fitted):
    # §6 step 6: the skull is re-fitted so the skin–skull depths hold at the paired landmarks
    head = fitted[0].head
    sk0, sb0 = ref.skin_landmark_positions(), ref.skull_landmark_positions()
    sk1, sb1 = head.skin_landmark_positions(), head.skull_landmark_positions()
    d0 = np.array([np.linalg.norm(sk0[ref.pairs[b]] - sb0[b]) for b in ref.pairs])
    d1 = np.array([np.linalg.norm(sk1[ref.pairs[b]] - sb1[b]) for b in ref.pairs])
    # the synthetic warp (±3 mm, 5 % anisotropic scale) changes depths by its local stretch: measured ratio
    # 0.92–1.15, at most 2.1 mm (subspinale); a skull left behind would be off by the skin's 3–8 mm motion
    assert 0.85 < (d1 / d0).min() and (d1 / d0).max() < 1.2 and np.abs(d1 - d0).max() < 3.0
    moved = np.array([np.linalg.norm(sb1[b] - sb0[b]) for b in ref.pairs])
    skin_moved = np.array([np.linalg.norm(sk1[ref.pairs[b]] - sk0[ref.pairs[b]]) for b in ref.pairs])
    assert np.abs(moved - skin_moved).max() < 3.0 and np.median(moved) > 2.0
    # the skin of the head file is exactly the dense result (scaled to the scan's size), muscles rebuilt on it
    r = fitted[0]
    assert np.allclose(head.skin.vertices, r.dense.vertices * r.working_to_final)


def test_dense_fit_keeps_going_past_a_triangle_already_over_in_its_start(ref, synthetic):
    # a start with a triangle turned over (the TPS never gives one, but a caller may): the stage cannot undo it,
    # and it must not take it for a fold it made, back off everything and drop itself
    _, truth_skin, scan = synthetic
    v = truth_skin.vertices.copy()
    i = int(np.argmin(v[:, 2]))                                          # back of the head: no scan there
    fan = ref.skin.faces[(ref.skin.faces == i).any(1)][0]
    j = int(fan[fan != i][0])                                            # a neighbour of it
    v[i] = v[j] + 0.5 * (v[j] - v[i])                                    # pushed across a neighbour
    start = ref.skin.with_vertices(v)
    over = metrics.flipped_triangles(ref.skin, start)
    r = dense.dense_fit(start, Surface(scan), reference=ref.skin)
    # measured: 2 over in the start, 2 after, none backed off (before: all 4242 backed off, the stage dropped)
    assert over > 0 and not r.backed_off.all() and r.accepted.sum() > 1000
    assert metrics.flipped_triangles(ref.skin, ref.skin.with_vertices(r.vertices)) <= over


def test_dense_fit_skips_only_queries_beyond_the_bound(ref, fitted, monkeypatch):
    # distances certainly beyond a step's bound are not queried again; that must change nothing
    result, _ = fitted
    start, scan = ref.skin.with_vertices(result.dense.start), Surface(result.working_scan)
    asked = []
    real = dense._counterparts
    monkeypatch.setattr(dense, "_counterparts", lambda p, *a, **k: asked.append(len(p)) or real(p, *a, **k))
    skipping = dense.dense_fit(start, scan, reference=ref.skin)
    monkeypatch.setattr(dense, "QUERY_MARGIN", np.inf)                  # every vertex queried every step
    everything = dense.dense_fit(start, scan, reference=ref.skin)
    steps = len(asked) // 2
    assert np.allclose(skipping.vertices, everything.vertices, atol=1e-9)
    assert (skipping.accepted == everything.accepted).all()
    # measured here 3609 of 3818 vertices queried after the first step (the crop is near the face); on the
    # rvcg humface face scan 2.1k of 3.9k, and on Lee Perry-Smith 10.5k of the 20k scan samples (shoulders)
    assert sum(asked[1:steps]) < sum(asked[steps + 1:]), asked


def test_dense_fit_on_a_scan_of_only_edges_says_so(ref):
    # five triangles are all hole border: nothing to sample; a clear message, not numpy's NaN-probability error
    tiny = Mesh(ref.skin.vertices, ref.skin.faces[:5], "tiny scan")
    with pytest.raises(InputError, match="no triangle area to sample"):
        dense.dense_fit(ref.skin, Surface(tiny), reference=ref.skin)
