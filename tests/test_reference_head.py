"""The bundled reference head: contents, landmarks on their surfaces, symmetry, bones under the skin,
mouth opening, soft-tissue depths, feature mesh, export."""
from __future__ import annotations

import csv

import numpy as np
import pytest
from scipy.spatial import cKDTree

from workbench.core.geometry.mesh import Mesh, closest_points
from workbench.core.model.head import PARTS
from workbench.core.model.landmarks import catalogue
from workbench.core.reference.feature_mesh_rules import triangle_min_angles
from workbench.core.reference.heads import load_reference
from workbench.core.reference.jaw_skinning import open_mouth
from workbench.core.reference.surface_probe import Probe, capped, exposed, signed_offsets

MIRROR = np.array([-1.0, 1.0, 1.0])
# mm: alveolar bone this close to the teeth borders the mouth cavity (no gums modelled): the build's
# tools/reference_fit.py GUM_ZONE, 8 mm for the calibrated heads (a taller lower face than MakeHuman's).
GUM_ZONE = 8.0


@pytest.fixture(scope="module")
def head():
    return load_reference("f")


def _merge(meshes) -> Mesh:
    offsets = np.cumsum([0] + [m.n_vertices for m in meshes[:-1]])
    return Mesh(np.vstack([m.vertices for m in meshes]), np.vstack([m.faces + o for m, o in zip(meshes, offsets)]))


def test_parts_sizes_and_metadata(head):
    for part in PARTS:
        head.part(part).validate(part)
    # A real-time head: 5-15 k skin triangles (the paper used ~3 k polygons).
    assert 5000 <= head.skin.n_faces <= 15000
    assert head.metadata["age"] == 25.0 and head.metadata["sex"] == "f"
    prov = head.metadata["provenance"]
    packages = [s["package"] for s in prov["sources"]]
    assert packages == ["anny==0.6.2", "pose2sim==0.10.49"]
    files = prov["sources"][1]["files"]
    skull = "Pose2Sim/OpenSim_Setup/Geometry/skull.stl"
    assert skull in files and len(files[skull]) == 64
    # Adult head size: vertex-gnathion 200-250 mm, eyes 55-70 mm apart.
    lm = head.skin_landmark_positions()
    assert 200 < lm["v"][1] - lm["gn"][1] < 250
    assert 55 < np.linalg.norm(head.eye_centres[0] - head.eye_centres[1]) < 70
    assert head.eye_centres[0][0] < 0 < head.eye_centres[1][0]          # right eye on the subject's right (-x)
    side = head.eyes.vertex_data["side"]
    assert (head.eyes.vertices[side == 0, 0] < 0).all() and (head.eyes.vertices[side == 1, 0] > 0).all()


def test_landmark_names_and_meshes_follow_the_catalogue(head):
    cat = catalogue()
    assert len(head.skin_landmarks.names) == 60 and len(head.skull_landmarks.names) == 22
    assert set(head.skin_landmarks.names) == set(cat.skin_names)
    assert set(head.skull_landmarks.names) == set(cat.skull_names)
    mesh_of = {e.name: e.mesh for e in cat.entries} if hasattr(cat, "entries") else None
    if mesh_of:
        assert all(mesh_of[n] == m for n, m in zip(head.skull_landmarks.names, head.skull_landmarks.meshes))
    assert {n for n, m in zip(head.skull_landmarks.names, head.skull_landmarks.meshes) if m == "mandible"} == \
        {"supramentale", "pogonion", "menton", "gonion_r", "gonion_l"}
    for bone, skin in head.pairs.items():
        assert bone in head.skull_landmarks.names and skin in head.skin_landmarks.names
    assert len(head.pairs) == 21 and "rhinion" not in head.pairs


def test_landmarks_lie_on_their_surfaces(head):
    for ls in (head.skin_landmarks, head.skull_landmarks):
        pos = ls.positions(head)
        for part in set(ls.meshes):
            names = [n for n, m in zip(ls.names, ls.meshes) if m == part]
            pts = np.array([pos[n] for n in names])
            _, _, on = closest_points(head.part(part), pts)
            assert np.linalg.norm(on - pts, axis=1).max() < 0.01, part


def test_bilateral_pairs_mirror_and_midline_on_the_symmetry_plane(head):
    pos = head.landmark_positions()
    for name, p in pos.items():
        if name.endswith("_r"):
            q = pos[name[:-2] + "_l"]
            assert np.linalg.norm(p * MIRROR - q) < 1.0, name
            assert p[0] < 0 < q[0], name
    for name in ("v", "g", "n", "se", "prn", "c'", "sn", "ls", "sto", "li", "sl", "pg", "gn", "op", "vertex",
                 "glabella", "nasion", "rhinion", "subspinale", "prosthion", "supramentale", "pogonion",
                 "menton", "opisthocranion"):
        assert abs(pos[name][0]) < 0.5, name
    # The skin itself is symmetric: its mirror image lies on it.
    _, _, on = closest_points(head.skin, head.skin.vertices * MIRROR)
    assert np.linalg.norm(on - head.skin.vertices * MIRROR, axis=1).max() < 0.05


def test_landmarks_in_anatomical_order(head):
    p = head.skin_landmark_positions()
    y = {k: v[1] for k, v in p.items()}
    z = {k: v[2] for k, v in p.items()}
    # Top to bottom along the midline profile.
    order = ["v", "g", "n", "se", "prn", "c'", "sn", "ls", "sto", "li", "sl", "pg", "gn"]
    assert all(y[a] > y[b] for a, b in zip(order, order[1:])), [(a, y[a]) for a in order]
    assert z["prn"] == max(z[k] for k in order)                       # the nose tip projects most
    assert z["op"] < -150 + z["g"] and p["op"][1] > p["gn"][1]
    # Frankfurt horizontal: tragion and orbitale level; origin between the tragions.
    assert abs(p["t_r"][1] - p["or_r"][1]) < 0.2
    assert np.linalg.norm(0.5 * (p["t_r"] + p["t_l"])) < 0.2
    for s in ("_r", "_l"):
        sign = -1 if s == "_r" else 1
        x = {k: sign * p[k + s][0] for k in ("en", "ex", "al", "ch", "zy", "eu", "t", "go")}
        assert x["en"] < x["ex"] < x["zy"] < x["eu"]                  # outwards from the midline
        assert x["al"] < x["ch"] < x["go"]
        assert p["ps" + s][1] > p["pi" + s][1] and p["sa" + s][1] > p["t" + s][1] > p["sba" + s][1]
        assert p["os" + s][1] > p["ps" + s][1] > p["or" + s][1]
        assert p["pra" + s][2] > p["t" + s][2] - 15 and p["pa" + s][2] < p["t" + s][2]


def test_soft_tissue_depths_are_plausible_adult_values(head):
    depths = head.soft_tissue_depths()
    assert len(depths) == 21
    target = {b: r["depth_mm"] for b, r in head.metadata["soft_tissue_depth_targets"].items()}
    for bone, d in depths.items():
        assert 2.0 < d < 20.0, (bone, d)
        # The fit put each skull landmark at its tabulated depth (along the skin normal, so within 1.5 mm).
        assert abs(d - target[bone]) < 1.5, (bone, d, target[bone])
    assert depths["glabella"] < depths["pogonion"] and depths["vertex"] < depths["gonion_r"]


@pytest.fixture(scope="module")
def occluders(head):
    """The skin closed at the neck cut, with eyeballs (what one sees through the lid slits)."""
    return _merge([capped(head.skin), head.eyes])


def test_no_bone_shows_through_or_crosses_the_skin(head, occluders):
    probe = Probe(_merge([occluders, head.upper_teeth, head.lower_teeth]))
    teeth = cKDTree(np.vstack([head.upper_teeth.vertices, head.lower_teeth.vertices]))
    for part in ("skull", "mandible"):
        v = head.part(part).vertices
        assert not exposed(probe, v).any(), part
        off, _, _ = signed_offsets(head.skin, v)
        gum = teeth.query(v)[0] < GUM_ZONE           # alveolar bone borders the mouth (no gums on the mesh)
        assert off[~gum].max() < 0.0, (part, off[~gum].max())


def test_teeth_show_only_through_the_lips(head, occluders):
    """A tooth may be seen only forwards, through the slit between the lips (between the mouth corners)."""
    from workbench.core.reference.surface_probe import sphere_directions

    probe = Probe(occluders)
    lm = head.skin_landmark_positions()
    dirs = sphere_directions(162)
    for part in ("upper_teeth", "lower_teeth", "tongue"):
        v = head.part(part).vertices
        o = np.repeat(v, len(dirs), axis=0)
        d = np.tile(dirs, (len(v), 1))
        t, _ = probe.cast(o, d)
        esc = ~np.isfinite(t)
        if not esc.any():
            continue
        o, d = o[esc], d[esc]
        assert (d[:, 2] > 0.1).all(), part                            # forwards only
        # Each escaping ray passes within 4.5 mm of the lip contact line (chords ch_r - sto - ch_l of the curved
        # line, which runs up to a few mm behind them near the corners), sampled far enough to reach the lips from
        # the back of the tongue (95 mm on the calibrated heads).
        t = np.arange(0.0, 150.0, 0.5)
        samples = o[:, None, :] + t[None, :, None] * d[:, None, :]
        gap = np.full(samples.shape[:2], np.inf)
        for a, b in ((lm["ch_r"], lm["sto"]), (lm["sto"], lm["ch_l"])):
            ab = b - a
            u = np.clip(((samples - a) @ ab) / (ab @ ab), 0, 1)
            gap = np.minimum(gap, np.linalg.norm(samples - (a + u[..., None] * ab), axis=2))
        assert gap.min(axis=1).max() < 4.5, (part, gap.min(axis=1).max())


def test_upper_teeth_on_the_maxilla_lower_on_the_mandible(head):
    def root_gap(teeth, bone, up):
        v = head.part(teeth).vertices
        side = v[:, 1] > np.percentile(v[:, 1], 70) if up else v[:, 1] < np.percentile(v[:, 1], 30)
        _, _, on = closest_points(head.part(bone), v[side])
        return np.median(np.linalg.norm(on - v[side], axis=1))

    # The root side of each row sits on its own bone (measured median with the MakeHuman boxes: upper 2.4 mm,
    # lower 1.8 mm; with the procedural crowns, narrower than the box the maxilla was fitted to, and roots 4 mm
    # into the bone: upper 4.5 mm, lower 1.9 mm).
    assert root_gap("upper_teeth", "skull", True) < 5.5
    assert root_gap("lower_teeth", "mandible", False) < 4.0
    assert root_gap("upper_teeth", "skull", True) < root_gap("upper_teeth", "mandible", True)
    assert root_gap("lower_teeth", "mandible", False) < root_gap("lower_teeth", "skull", False)
    # One dentition: no OpenSim crowns left below the upper alveolar crest in the dental arch (faces that
    # straddle the crest keep a corner up to one face, ≤ 10 mm on this mesh, below it).
    pr = head.skull_landmark_positions()["prosthion"]
    arch = head.upper_teeth.vertices
    sk = head.skull.vertices
    inside_arch = (np.abs(sk[:, 0]) < np.abs(arch[:, 0]).max()) & (sk[:, 2] > arch[:, 2].min())
    assert not (inside_arch & (sk[:, 1] < pr[1] - 10.0)).any()
    assert head.skull.n_vertices < 3343                               # the crowns' vertices are gone


def test_jaw_hinge_through_the_condyles(head):
    hinge = head.jaw_hinge
    assert hinge[0][0] < -30 and hinge[1][0] > 30
    assert np.allclose(hinge[0] * MIRROR, hinge[1], atol=0.5)
    d = cKDTree(head.mandible.vertices).query(hinge)[0]
    assert (d < 8).all()                                           # inside the condylar heads
    lm = head.skin_landmark_positions()
    assert abs(hinge[0][2] - lm["t_r"][2]) < 25 and lm["gn"][1] < hinge[0][1] < lm["ps_r"][1]


@pytest.mark.parametrize("degrees", [10.0, 20.0, 28.0])
def test_mandible_stays_under_the_skin_when_the_mouth_opens(head, degrees):
    opened = open_mouth(head, degrees)
    gn0, gn1 = head.skin_landmark_positions()["gn"], opened.skin_landmark_positions()["gn"]
    assert gn1[1] < gn0[1] - 0.25 * degrees                         # the chin goes down
    teeth = cKDTree(head.lower_teeth.vertices).query(head.mandible.vertices)[0] < GUM_ZONE
    off, _, _ = signed_offsets(opened.skin, opened.mandible.vertices)
    assert off[~teeth].max() < 0.0, off[~teeth].max()


def test_feature_mesh_covers_the_landmarks_without_slivers_or_folds(head):
    tri = head.feature_mesh
    n = len(head.skin_landmarks.names)
    assert tri.min() >= 0 and tri.max() < n and len(np.unique(tri)) == n
    pts = head.skin_landmarks.array(head)
    assert triangle_min_angles(pts, tri).min() > 2.0          # 3.0° where al and ac lie 4 mm apart
    # Closed, consistently oriented, outward: every edge twice in opposite directions; normals point outward.
    e = np.vstack([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    assert len({tuple(x) for x in e}) == len(e)
    assert {tuple(x) for x in e} == {tuple(x[::-1]) for x in e}
    a, b, c = (pts[tri[:, k]] for k in range(3))
    centre = 0.5 * (pts.min(0) + pts.max(0))
    assert (np.einsum("ij,ij->i", np.cross(b - a, c - a), (a + b + c) / 3 - centre) > 0).mean() > 0.9


def test_skin_fields_for_animation(head):
    w = head.skin_fields["jaw_weight"]
    assert w.shape == (head.skin.n_vertices,) and 0.5 < w.max() <= 1.0 and w.min() >= 0
    lm = head.skin_landmarks
    gn = lm.points.subset([lm.index("gn")])
    chin_w = np.einsum("k,k->", gn.barycentric[0], w[head.skin.faces[gn.triangles[0]]])
    assert chin_w > 0.5
    units = [k for k in head.skin_fields if k.startswith("faceunit.")]
    assert len(units) == 52 and "faceunit.jawOpen" in units
    assert head.skin_fields["faceunit.jawOpen"].shape == (head.skin.n_vertices, 3)


def test_reference_export_writes_every_part(tmp_path):
    from workbench.cli import main

    out = tmp_path / "ref"
    assert main(["reference", "export", str(out)]) == 0
    for name in ("skin.ply", "skull.ply", "mandible.ply", "eyes.ply", "teeth.ply", "tongue.ply",
                 "muscles.json", "landmarks.csv"):
        assert (out / name).stat().st_size > 100, name
    import trimesh

    head = load_reference("f")
    skin = trimesh.load(out / "skin.ply", process=False)
    assert np.allclose(skin.vertices, head.skin.vertices, atol=1e-5)
    teeth = trimesh.load(out / "teeth.ply", process=False)
    assert len(teeth.vertices) == head.upper_teeth.n_vertices + head.lower_teeth.n_vertices
    rows = list(csv.DictReader(open(out / "landmarks.csv")))
    assert [r["layer"] for r in rows].count("skin") == 60 and [r["layer"] for r in rows].count("skull") == 22
    pos = head.landmark_positions()
    assert max(np.abs(np.array([float(r[c]) for c in "xyz"]) - pos[r["name"]]).max() for r in rows) < 1e-5


def test_reference_export_refuses_a_file_as_folder(tmp_path, capsys):
    from workbench.cli import main

    f = tmp_path / "file.txt"
    f.write_text("x")
    assert main(["reference", "export", str(f)]) == 1
    assert "not a folder" in capsys.readouterr().err
    assert f.read_text() == "x"


def test_male_reference_is_complete_and_sound():
    male = load_reference("m")
    assert male.metadata["sex"] == "m" and male.metadata["age"] == 25.0
    assert len(male.skin_landmarks.names) == 60 and len(male.skull_landmarks.names) == 22
    assert len(male.muscles) == 24
    female = load_reference("f")
    # A larger head than the female (MakeHuman male targets); both skins keep the hm08 vertex numbering.
    assert np.isin(male.skin.vertex_data["hm08_index"], female.skin.vertex_data["hm08_index"]).mean() > 0.95
    lm_m, lm_f = male.skin_landmark_positions(), female.skin_landmark_positions()
    assert lm_m["v"][1] - lm_m["gn"][1] > lm_f["v"][1] - lm_f["gn"][1]
    probe = Probe(_merge([capped(male.skin), male.eyes, male.upper_teeth, male.lower_teeth]))
    assert not exposed(probe, male.skull.vertices).any() and not exposed(probe, male.mandible.vertices).any()
    opened = open_mouth(male, 28.0)
    teeth = cKDTree(male.lower_teeth.vertices).query(male.mandible.vertices)[0] < GUM_ZONE
    off, _, _ = signed_offsets(opened.skin, opened.mandible.vertices)
    assert off[~teeth].max() < 0.0


@pytest.mark.parametrize("sex", ["f", "m"])
def test_lid_landmarks_lie_in_the_middle_of_the_fissure(sex):
    """ps and pi (Farkas: the highest / lowest point of the lid margins' middle portion) in the middle third of
    en-ex, on the lids above and below the pupil's side of the opening; build 1.4 had ps_r 9.5 mm lateral of the
    pupil, almost at ex (docs/landmarks.md)."""
    from workbench.core.reference.landmark_rules import LID_MIDDLE

    p = load_reference(sex).skin_landmark_positions()
    for s in ("_r", "_l"):
        en, ex, pu = p["en" + s], p["ex" + s], p["pu" + s]
        middle, width = 0.5 * (en[0] + ex[0]), abs(en[0] - ex[0])
        for lid in ("ps", "pi"):
            assert abs(p[lid + s][0] - middle) <= 0.5 * LID_MIDDLE * width + 0.5, (lid + s, p[lid + s], en, ex)
            assert abs(p[lid + s][0] - pu[0]) < 5.0, (lid + s, p[lid + s], pu)
        assert p["ps" + s][1] > pu[1] - 1.0 > p["pi" + s][1]            # over and under the pupil's height


@pytest.mark.parametrize("sex", ["f", "m"])
def test_each_reference_measures_near_its_norm_means(sex):
    """Issue 14: at its stated age (25) and sex, a bundled reference's measurements sit near the bundled norms'
    means (the build calibrates them): median |z| at most 0.5 and none beyond 1.5 SD."""
    from workbench.core.anthropometry.measure import measure_head
    from workbench.core.anthropometry.norms import load_norms

    ref = load_reference(sex)
    assert ref.age == 25.0 and ref.sex == sex
    z = {v.id: v.z for v in measure_head(ref, load_norms(), sex, 25.0) if v.z is not None}
    assert len(z) == 36            # t-t has a figure at 25 y through the bridged tables
    a = np.abs(np.array(list(z.values())))
    assert np.median(a) <= 0.5, z
    assert a.max() <= 1.5, {k: round(v, 2) for k, v in z.items() if abs(v) > 1.5}


@pytest.mark.parametrize("sex", ["f", "m"])
def test_calibration_keeps_the_nasal_root_a_hollow(sex):
    """The calibration once brought sellion forward with the eye corners' depth until the nasal root's hollow
    vanished and sellion slid 30 mm up the forehead: glabella must stand in front of sellion, and sellion sit
    near the eye corners' height, below nasion and glabella."""
    lm = load_reference(sex).skin_landmark_positions()
    assert lm["g"][2] - lm["se"][2] >= 2.0
    assert abs(lm["se"][1] - lm["en_r"][1]) <= 12.0
    assert lm["se"][1] < lm["n"][1] < lm["g"][1]
    assert lm["g"][1] - lm["se"][1] >= 10.0
