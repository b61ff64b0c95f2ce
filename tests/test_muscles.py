"""The 24 muscles painted on the reference head: table, symmetry, placement, shape under the skin, warps."""
from __future__ import annotations

import json

import numpy as np
import pytest

from workbench.core.errors import HeadShopError, InputError, LandmarkError
from workbench.core.model.muscles import (
    ATTACH_RADIUS_MM,
    MUSCLE_NAMES,
    MUSCLES,
    SETTINGS,
    load_table,
    mirror_name,
    muscle_by_name,
    paint_muscles,
    rebuild_muscles,
    sphincter_centre_line,
)

KNOWN = "known defect of the calibrated heads (build 1.5, docs/reference-head.md 'Known defects'): "


@pytest.fixture(scope="module")
def ref():
    from workbench.core.reference.heads import load_reference, reference_head_path

    try:
        reference_head_path("f")
    except HeadShopError:
        pytest.skip("the reference head asset resources/reference/reference_f.head is not built yet")
    return load_reference("f")


@pytest.fixture(scope="module")
def painted(ref):
    head = ref.copy()
    head.muscles = paint_muscles(head)
    return head


def _by_name(head) -> dict:
    return {m.name: m for m in head.muscles}


def _scale(head) -> float:
    lm = head.skin_landmark_positions()
    a, b = SETTINGS["width_scale"]["landmarks"]
    return float(np.linalg.norm(lm[a] - lm[b])) / SETTINGS["width_scale"]["reference_mm"]


# -- the table ------------------------------------------------------------------------------------------------
def test_table_has_24_uniquely_named_muscles():
    assert len(MUSCLES) == 24 and len(set(MUSCLE_NAMES)) == 24
    kinds = {s["name"]: s["kind"] for s in MUSCLES}
    assert {n for n, k in kinds.items() if k == "sphincter"} == {
        "orbicularis_oculi_r", "orbicularis_oculi_l", "orbicularis_oris_upper", "orbicularis_oris_lower"}
    for name in MUSCLE_NAMES:  # every bilateral muscle has its partner
        assert mirror_name(name) in MUSCLE_NAMES
    assert {s["bone"] for s in MUSCLES if s["name"].startswith(("mentalis", "depressor"))} == {"mandible"}


def test_docs_describe_every_muscle():
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "muscles.md").read_text(encoding="utf-8")
    for name in {n[:-2] if n[-2:] in ("_r", "_l") else n for n in MUSCLE_NAMES}:
        assert f"`{name}`" in text, name


def test_table_rejects_weights_that_do_not_sum_to_one(tmp_path):
    from workbench.core.model.muscles import TABLE
    from workbench.core.paths import resource_path

    raw = json.loads(resource_path(*TABLE).read_text(encoding="utf-8"))
    raw["muscles"][0]["origin"] = {"ft_r": 0.5, "v": 0.2}
    bad = tmp_path / "muscles.json"
    bad.write_text(json.dumps(raw))
    with pytest.raises(InputError, match="sum to 1"):
        load_table(bad)
    bad.write_text("{ not json")
    with pytest.raises(InputError, match="not valid JSON"):
        load_table(bad)


# -- painting -------------------------------------------------------------------------------------------------
def test_paint_gives_all_muscles_with_consistent_arrays(painted):
    assert [m.name for m in painted.muscles] == list(MUSCLE_NAMES)
    for m in painted.muscles:
        assert len(m.grid) == m.rows * m.cols
        assert m.fibres.shape == (m.rows, m.cols, 3) and np.isfinite(m.fibres).all()
        assert m.origin.shape == (m.cols, 3)
        assert len(m.insertion) == len(m.insertion_weights) > 0
        assert len(np.unique(m.insertion)) == len(m.insertion)
        assert (m.insertion_weights > 0).all() and (m.insertion_weights <= 1).all()
        assert m.insertion_weights.max() > 0.5
        for other in m.merged_with:  # merging is mutual
            assert m.name in _by_name(painted)[other].merged_with


def test_reference_asset_carries_the_painted_muscles(ref, painted):
    if not ref.muscles:
        pytest.skip("the reference asset was built without muscles")
    stale = "the asset's muscles differ from resources/muscles; rebuild it: python tools/build_reference_head.py"
    assert [m.name for m in ref.muscles] == list(MUSCLE_NAMES), stale
    for a, b in zip(ref.muscles, painted.muscles):
        assert (a.kind, a.bone, a.rows, a.cols, a.depth, a.merged_with) == \
            (b.kind, b.bone, b.rows, b.cols, b.depth, b.merged_with), (a.name, stale)
        # 1e-4 mm: painting casts rays in float32 (a few ulps at 50 mm; 2e-5 mm between open3d versions)
        assert np.allclose(a.grid.positions(ref.skin), b.grid.positions(painted.skin), atol=1e-4), (a.name, stale)
        assert np.array_equal(a.insertion, b.insertion), (a.name, stale)
        assert np.allclose(a.fibres, b.fibres, atol=1e-4), (a.name, stale)


@pytest.mark.parametrize("sex", ["f", pytest.param("m", marks=pytest.mark.xfail(strict=True, reason=KNOWN + (
    "the fitted bones are less symmetric than build 1.0's, and the male's muscles differ up to 1.7 mm between "
    "the sides (the female's 0.87 mm on build 1.5, 1.2 on 1.4)")))])
def test_bilateral_muscles_are_mirror_images(sex, painted):
    from workbench.core.reference.heads import load_reference

    head = painted if sex == "f" else load_reference(sex)     # the bundled muscles are the painted ones
    muscles = _by_name(head)
    mirror = np.array([-1.0, 1.0, 1.0])
    for name, m in muscles.items():
        if not name.endswith("_r"):
            continue
        other = muscles[mirror_name(name)]
        right = m.grid.positions(head.skin)
        left = other.grid.positions(head.skin)
        assert np.abs(right * mirror - left).max() < 1.0, name
        assert np.abs(m.fibres * mirror - other.fibres).max() < 1.0, name
        assert (m.fibres[..., 0] < 0.5).all() and (other.fibres[..., 0] > -0.5).all(), name  # own side
    for name in ("orbicularis_oris_upper", "orbicularis_oris_lower"):  # midline rings mirror onto themselves
        f = muscles[name].fibres
        assert np.abs(f * mirror - f[:, ::-1]).max() < 1.0, name


def test_paint_is_deterministic(ref, painted):
    again = paint_muscles(ref.copy())
    for a, b in zip(painted.muscles, again):
        assert np.array_equal(a.grid.triangles, b.grid.triangles) and np.array_equal(a.fibres, b.fibres)
        assert np.array_equal(a.insertion, b.insertion) and np.array_equal(a.insertion_weights, b.insertion_weights)


def test_paint_needs_the_layout_landmarks(ref):
    head = ref.copy()
    keep = [i for i, n in enumerate(head.skin_landmarks.names) if n != "zy_r"]
    from workbench.core.model.head import LandmarkSet

    ls = head.skin_landmarks
    head.skin_landmarks = LandmarkSet([ls.names[i] for i in keep], ls.points.subset(keep), [ls.meshes[i] for i in keep])
    with pytest.raises(LandmarkError, match="zy_r"):
        paint_muscles(head)


# -- anatomy: each muscle where an anatomist expects it -------------------------------------------------------
def _ends(m):
    """Mean of the origin row and of the insertion row of a linear muscle's fibres."""
    return m.fibres[0].mean(0), m.fibres[-1].mean(0)


def test_linear_muscles_run_in_their_anatomical_directions(painted):
    lm = painted.skin_landmark_positions()
    mus = _by_name(painted)
    s = _scale(painted)
    for side, sign in (("r", -1.0), ("l", 1.0)):
        o, i = _ends(mus[f"zygomaticus_major_{side}"])
        assert sign * (o[0] - i[0]) > 15 * s and o[1] - i[1] > 20 * s         # from the cheekbone down-medially
        assert np.linalg.norm(mus[f"zygomaticus_major_{side}"].fibres[-1, 1] - lm[f"ch_{side}"]) < 15 * s
        o, i = _ends(mus[f"risorius_{side}"])
        assert sign * (o[0] - i[0]) > 15 * s and abs(o[1] - i[1]) < abs(o[0] - i[0])  # mostly horizontal
        for name in ("levator_labii_superioris", "levator_labii_superioris_alaeque_nasi", "zygomaticus_minor",
                     "frontalis"):
            o, i = _ends(mus[f"{name}_{side}"])
            assert o[1] - i[1] > 10 * s, name                                 # pulls upwards
        for name in ("depressor_anguli_oris", "depressor_labii_inferioris"):
            o, i = _ends(mus[f"{name}_{side}"])
            assert i[1] - o[1] > 10 * s, name                                 # pulls downwards
        o, i = _ends(mus[f"mentalis_{side}"])
        assert o[1] > i[1] and i[1] < lm["sl"][1]                             # incisive fossa -> chin skin
        o, i = _ends(mus[f"corrugator_supercilii_{side}"])
        assert sign * (i[0] - o[0]) > 8 * s                                   # medial origin, lateral insertion
        brows = mus[f"frontalis_{side}"].fibres
        assert (brows[..., 1] > lm[f"ps_{side}"][1]).all()                   # the whole frontalis above the eye
        assert (brows[..., 1] > lm["n"][1]).all()


def test_sphincters_ring_the_eyes_and_mouth(painted):
    lm = painted.skin_landmark_positions()
    mus = _by_name(painted)
    s = _scale(painted)
    for k, side in enumerate(("r", "l")):
        m = mus[f"orbicularis_oculi_{side}"]
        centre, direction = sphincter_centre_line(m)
        assert np.linalg.norm(centre[:2] - painted.eye_centres[k][:2]) < 12 * s
        ring = m.fibres[0]
        assert ring[:, 1].max() > lm[f"ps_{side}"][1] + 8 * s and ring[:, 1].min() < lm[f"pi_{side}"][1] - 5 * s
        assert direction[2] > 0.5
    up, low = mus["orbicularis_oris_upper"], mus["orbicularis_oris_lower"]
    assert up.fibres[..., 1].mean() > lm["sto"][1] > low.fibres[..., 1].mean()
    for m in (up, low):
        centre, direction = sphincter_centre_line(m)
        assert np.linalg.norm(centre[[0, 1]] - lm["sto"][[0, 1]]) < 8 * s
        assert centre[2] < lm["sto"][2] and direction[2] > 0.5 and abs(direction[0]) < 1e-3
        assert m.extra["centre_line_mm"][0] < 0 < m.extra["centre_line_mm"][1]
    with pytest.raises(InputError):
        sphincter_centre_line(mus["risorius_r"])


def test_each_lip_ring_keeps_to_its_own_lip(painted):
    """Between the mouth corners the upper ring moves only the upper lip and the lower ring only the lower one (on
    the build 1.3 heads the 6 mm radius alone gave the upper ring 49 vertices of the lower lip), and at the corners
    (the modiolus) both still attach."""
    lm = painted.skin_landmark_positions()
    mus = _by_name(painted)
    for name, sign in (("orbicularis_oris_upper", 1.0), ("orbicularis_oris_lower", -1.0)):
        m = mus[name]
        p = painted.skin.vertices[m.insertion]
        fissure = np.interp(p[:, 0], [lm["ch_r"][0], lm["sto"][0], lm["ch_l"][0]],
                            [lm["ch_r"][1], lm["sto"][1], lm["ch_l"][1]])
        between = (p[:, 0] > lm["ch_r"][0]) & (p[:, 0] < lm["ch_l"][0])
        assert (sign * (p[between, 1] - fissure[between]) >= -0.25).all(), name
        assert between.sum() > 100, name
        for corner in ("ch_r", "ch_l"):
            assert np.linalg.norm(p - lm[corner], axis=1).min() < 3.0, (name, corner)


def test_table_rejects_an_unknown_lip(tmp_path):
    from workbench.core.model.muscles import TABLE
    from workbench.core.paths import resource_path

    raw = json.loads(resource_path(*TABLE).read_text(encoding="utf-8"))
    ring = next(m for m in raw["muscles"] if m["name"] == "orbicularis_oris_upper")
    ring["lip"] = "middle"
    bad = tmp_path / "muscles.json"
    bad.write_text(json.dumps(raw))
    with pytest.raises(InputError, match="lip"):
        load_table(bad)


# -- shape from the space under the skin ----------------------------------------------------------------------
def _inside(mesh, points) -> np.ndarray:
    """Inside a surface open only at the neck: an odd number of crossings on most of four upward/sideways rays."""
    votes = np.zeros(len(points), int)
    for d in ([0, 0, 1.0], [0, 1.0, 0], [1.0, 0, 0], [-1.0, 0, 0]):
        dirs = np.tile(d, (len(points), 1))
        _, ray, _ = mesh.ray.intersects_location(points, dirs, multiple_hits=True)
        votes += np.bincount(ray, minlength=len(points)) % 2
    return votes >= 3


def _assert_fibres_between_skin_and_bone(head):
    skin = head.skin.to_trimesh()
    bones = {b: head.part(b).to_trimesh() for b in ("skull", "mandible")}
    outside = [m.grid.positions(head.skin) + 2.0 * (m.grid.positions(head.skin) - m.fibres.reshape(-1, 3))
               / np.linalg.norm(m.grid.positions(head.skin) - m.fibres.reshape(-1, 3), axis=1)[:, None]
               for m in head.muscles]
    assert not _inside(skin, np.concatenate(outside)).any()            # the check itself tells outside apart
    for m in head.muscles:
        f = m.fibres.reshape(-1, 3)
        p = m.grid.positions(head.skin)
        depth = np.linalg.norm(p - f, axis=1)
        assert (depth > 0).all() and (depth < 30.0).all(), m.name
        assert (_inside(skin, f)).all(), m.name                         # inside the skin, not in a cavity
        d = (f - p) / depth[:, None]
        for bone in bones.values():                                    # no bone between skin and fibre
            loc, ray, _ = bone.ray.intersects_location(p, d, multiple_hits=False)
            hit = np.linalg.norm(loc - p[ray], axis=1)
            assert (hit >= depth[ray] - 0.05).all(), m.name


def test_fibres_lie_under_the_skin_and_not_inside_the_bone(painted):
    _assert_fibres_between_skin_and_bone(painted)


def test_fibres_follow_a_landmark_warp(painted):
    """A TPS warp (wider, shorter face, fuller cheeks): rebuilt fibres stay between the new skin and bone."""
    from workbench.core.geometry.warp import ThinPlateSpline

    src = painted.skin_landmarks.array(painted)
    tgt = src * [1.08, 0.95, 1.0] + [0.0, 0.0, 3.0] * np.exp(-((src[:, 1] + 30.0) / 30.0) ** 2)[:, None]
    warped = painted.warped(ThinPlateSpline(src, tgt, names=painted.skin_landmarks.names))
    _assert_fibres_between_skin_and_bone(warped)
    for m, w in zip(painted.muscles, warped.muscles):
        assert np.array_equal(m.grid.triangles, w.grid.triangles)       # the painted grid is carried, not redone
        assert w.fibres[..., 0].std() > m.fibres[..., 0].std() * 1.01 or m.fibres[..., 0].std() < 1.0, m.name


def test_origins_are_on_their_bone(painted):
    import trimesh

    for m in painted.muscles:
        bone = painted.part(m.bone).to_trimesh()
        _, dist, _ = trimesh.proximity.closest_point(bone, m.origin)
        assert dist.max() < 0.01, m.name
        assert np.linalg.norm(m.origin - m.fibres[0], axis=1).max() < 40.0, m.name


def test_insertion_vertices_lie_at_the_insertion_end(painted):
    s = _scale(painted)
    for m in painted.muscles:
        v = painted.skin.vertices[m.insertion]
        grid = m.grid.positions(painted.skin).reshape(m.rows, m.cols, 3)
        strong = m.insertion_weights > 0.5
        d_all = np.linalg.norm(v[:, None] - grid.reshape(1, -1, 3), axis=2).min(1)
        assert (d_all <= ATTACH_RADIUS_MM * s + 1e-6).all(), m.name
        if m.kind == "linear":
            d_ins = np.linalg.norm(v[strong][:, None] - grid[-1][None], axis=2).min(1)
            d_org = np.linalg.norm(v[strong][:, None] - grid[0][None], axis=2).min(1)
            assert (d_ins < d_org).all(), m.name
            assert d_ins.max() < 0.5 * np.linalg.norm(grid[-1].mean(0) - grid[0].mean(0)) + 1.0, m.name


def test_rebuild_is_deterministic_and_idempotent(painted):
    head = painted.copy()
    before = [m.fibres.copy() for m in head.muscles]
    rebuild_muscles(head)
    for a, m in zip(before, head.muscles):
        assert np.array_equal(a, m.fibres), m.name


def _scale_warp(factor, centre):
    """An exact uniform scale about ``centre`` as the project's similarity warp."""
    from workbench.core.geometry.warp import SimilarityWarp

    src = centre + np.eye(4, 3) * 50.0
    return SimilarityWarp(src, centre + factor * (src - centre))


def test_identity_warp_keeps_and_uniform_scale_scales_the_fibres(painted):
    centre = painted.skin.vertices.mean(0)
    same = painted.warped(_scale_warp(1.0, centre))
    big = painted.warped(_scale_warp(1.1, centre))
    for m, m_same, m_big in zip(painted.muscles, same.muscles, big.muscles):
        assert np.abs(m_same.fibres - m.fibres).max() < 1e-6, m.name
        expect = centre + 1.1 * (m.fibres - centre)
        assert np.abs(m_big.fibres - expect).max() < 0.05, m.name
        assert np.abs(m_big.origin - (centre + 1.1 * (m.origin - centre))).max() < 0.5, m.name
        assert np.array_equal(m_big.insertion, m.insertion)     # assignments stay fixed on derived heads


def test_rebuild_follows_a_thicker_tissue(painted):
    """Bones moved 2 mm back (thicker tissue in front): muscles over the forehead and maxilla sink by
    depth × 2 mm × n_z."""
    from workbench.core.model.muscles import skin_normals

    thick = painted.copy()
    for bone in ("skull", "mandible"):
        setattr(thick, bone, painted.part(bone).with_vertices(painted.part(bone).vertices - [0.0, 0.0, 2.0]))
    rebuild_muscles(thick)
    normals = skin_normals(painted.skin)
    for name in ("frontalis_r", "frontalis_l", "corrugator_supercilii_r", "levator_labii_superioris_l"):
        m, t = muscle_by_name(painted, name), muscle_by_name(thick, name)
        p = m.grid.positions(painted.skin)
        nz = np.einsum("nk,nkd->nd", m.grid.barycentric, normals[painted.skin.faces[m.grid.triangles]])[:, 2]
        d0 = np.linalg.norm(p - m.fibres.reshape(-1, 3), axis=1)
        d1 = np.linalg.norm(p - t.fibres.reshape(-1, 3), axis=1)
        front = nz > 0.8
        assert front.sum() >= 3, name
        ratio = np.median((d1 - d0)[front] / (2.0 * m.depth * nz[front]))
        assert abs(ratio - 1.0) < 0.2, (name, ratio)


def test_rebuild_refuses_inconsistent_muscle_data(painted):
    from workbench.core.geometry.mesh import SurfacePoints

    head = painted.copy()
    head.muscles[0].rows += 1
    with pytest.raises(InputError, match="inconsistent"):
        rebuild_muscles(head)
    head = painted.copy()
    m = head.muscles[3]
    m.grid = SurfacePoints(m.grid.triangles + head.skin.n_faces, m.grid.barycentric)
    with pytest.raises(InputError, match="another skin"):
        rebuild_muscles(head)
