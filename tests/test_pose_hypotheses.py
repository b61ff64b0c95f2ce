"""Pose hypotheses ranked by relief evidence (hypotheses.py, align.py): face masks, half faces and the SIMPOP
faces in random poses land in the right pose; the ranking (hypotheses, margin) is present and ordered.

Synthetic scans come from the reference head (truth known); the SIMPOP faces (MeshMonk's simulated masks) are
used when ../shared is present, their truth being the five template landmarks carried by vertex numbering."""
from __future__ import annotations

import numpy as np
import pytest
from fitting_synth import face_scan, random_pose, smooth_warp, truth_landmarks
from scipy.spatial.transform import Rotation

from workbench.core.fitting import fit as fitmod
from workbench.core.fitting import hypotheses as hyp
from workbench.core.fitting.align import align_scan
from workbench.core.fitting.predict import SNAP_MM, reference_landmarks, snap
from workbench.core.fitting.regions import propose_landmarks
from workbench.core.fitting.surface import Surface
from workbench.core.geometry import similarity as sim
from workbench.core.geometry.mesh import Mesh, barycentric_of

FIVE = ["en_r", "en_l", "prn", "ch_r", "ch_l"]


@pytest.fixture(scope="module")
def ref():
    from workbench.core.reference.heads import load_reference

    return load_reference()


@pytest.fixture(scope="module")
def setup(ref):
    names, pos, normals = reference_landmarks(ref)
    face = np.array([n.split("_")[0] in fitmod.FACE_LANDMARKS for n in names])
    return Surface(ref.skin), fitmod.face_mask(ref), names, pos, normals, face


def pose(setup, scan: Mesh):
    """The automatic pose of ``scan`` (unit mm) as fit_head searches it."""
    ref_surf, mask, names, pos, normals, face = setup
    surf = Surface(fitmod._check_scan(scan), orient=True)

    def evidence(affine):
        inv = np.linalg.inv(affine)
        moved, moved_n = fitmod._through(inv, pos[face], normals[face])
        return float(snap(moved, moved_n, surf, SNAP_MM * sim.scale_of(inv))[1].mean())

    a = align_scan(surf, ref_surf, mask, 1.0, landmarks=evidence, reference_landmarks=dict(zip(names, pos)))
    a.surface = surf
    return a


def landmark_errors(setup, a, truth: dict, to_scan: np.ndarray) -> np.ndarray:
    """Distance (mm) of the first landmark proposals at the pose (FIVE) from the truth (both in the scan)."""
    _, _, names, pos, normals, _ = setup
    got, *_ = propose_landmarks(a, a.affine, names, pos, normals, a.surface, SNAP_MM / a.scale)
    got = got[[names.index(n) for n in FIVE]]
    true = sim.apply(to_scan, np.array([truth[n] for n in FIVE]))
    return np.linalg.norm(got - true, axis=1)


def assert_ranking(a) -> None:
    """Hypotheses present, best first, distinct; the winner is the first; margin = the gap to the second."""
    h = a.hypotheses
    assert len(h) >= 1
    ev = [x.evidence for x in h]
    assert ev == sorted(ev, reverse=True)
    assert np.allclose(h[0].scan_to_std, a.scan_to_std)
    for i in range(len(h)):
        for j in range(i + 1, len(h)):
            assert not hyp.same_pose(h[i].scan_to_std, h[j].scan_to_std)
    assert a.margin == pytest.approx(ev[0] - (ev[1] if len(ev) > 1 else 0.0))
    assert a.margin >= 0.0


@pytest.fixture(scope="module")
def warped(ref):
    truth, skin = truth_landmarks(ref, smooth_warp(ref, seed=2))
    return truth, skin


def mask_of(skin: Mesh, truth: dict) -> Mesh:
    """A face mask like the SIMPOP ones: in front of the ears, from above the brows to below the chin."""
    c = skin.vertices[skin.faces].mean(1)
    keep = ((c[:, 2] > truth["t_r"][2] + 10.0) & (c[:, 1] > truth["gn"][1] - 8.0)
            & (c[:, 1] < truth["g"][1] + 35.0))
    return face_scan(Mesh(skin.vertices, skin.faces[keep]), seed=3, holes=2, crop_z=-1e9)


def test_relief_is_highest_at_the_nose_tip_and_negative_at_the_inner_eye_corners(setup):
    ref_surf, mask, names, pos, _, _ = setup
    rel = hyp.relief(ref_surf, hyp.NOSE_MM, mask=mask)
    top = rel.points[np.argmax(np.where(rel.reliable, rel.values, -np.inf))]
    assert np.linalg.norm(top - pos[names.index("prn")]) < 12.0
    near = rel.tree.query(pos[[names.index("en_r"), names.index("en_l")]])[1]
    assert (rel.values[near] < 0).all()
    # the nose-tip starts: the first puts the scan's most prominent point on the reference's nose tip
    start = hyp.nose_starts(ref_surf, 1.0, pos[names.index("prn")])[0]
    assert np.linalg.norm(sim.apply(start, top[None])[0] - pos[names.index("prn")]) < 12.0


def test_relief_evidence_prefers_the_true_pose_to_upside_down_and_back_of_head(setup, warped):
    ref_surf, mask, *_ = setup
    truth, skin = warped
    scan = Surface(mask_of(skin, truth), orient=True)
    judge = hyp.PoseEvidence(ref_surf, mask)
    right = judge.score(scan, np.eye(4))
    for axis in ("z", "y"):                     # upside down; facing backwards (the mask on the back of a head)
        m = np.eye(4)
        m[:3, :3] = Rotation.from_euler(axis, 180, degrees=True).as_matrix()
        wrong = judge.score(scan, m)
        assert right.score > wrong.score + 0.1, (axis, right, wrong)
    assert right.correlation > 0.6 and right.mirror > 0.8


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_face_mask_in_a_random_pose_lands_in_the_right_pose(setup, warped, seed):
    truth, skin = warped
    posed, m = random_pose(mask_of(skin, truth), seed=seed)
    a = pose(setup, posed)
    err = landmark_errors(setup, a, truth, m)
    assert np.median(err) < 5.0 and err.max() < 10.0, dict(zip(FIVE, err.round(1)))
    assert_ranking(a)


def test_half_face_in_a_random_pose_lands_in_the_right_pose(setup, warped):
    truth, skin = warped
    c = skin.vertices[skin.faces].mean(1)
    half = face_scan(Mesh(skin.vertices, skin.faces[c[:, 0] < truth["prn"][0] + 15.0]), seed=5, holes=2)
    posed, m = random_pose(half, seed=4)
    a = pose(setup, posed)
    err = landmark_errors(setup, a, truth, m)[[0, 2, 3]]     # the right side's eye and mouth corner, the tip
    assert np.median(err) < 5.0 and err.max() < 10.0, err.round(1)
    assert_ranking(a)


@pytest.fixture(scope="module")
def simpop(scans_dir):
    from workbench.core.io.meshio import read_mesh

    folder = scans_dir / "meshmonk-simpop"
    template, _ = read_mesh(folder / "Template.ply")
    five = np.loadtxt(folder / "TemplateLandmarks.csv", delimiter=",")
    faces = Surface(template).closest(five)[1]
    bary = barycentric_of(template.vertices[template.faces[faces]], five)

    def face(i: int):
        mesh, _ = read_mesh(folder / f"SIMPOP_{i:02d}.ply")
        pts = (mesh.vertices[template.faces[faces]] * bary[:, :, None]).sum(1)
        return mesh, dict(zip(FIVE, pts))

    return face


@pytest.mark.parametrize("face, seed", [(2, 1), (4, 2), (5, 0)])
def test_simpop_face_in_a_random_pose_lands_in_the_right_pose(setup, simpop, face, seed):
    """Faces that came back mangled before the relief ranking (a mask laid onto the back of the head or
    upside down): the reference's eye corners, nose tip and mouth corners land near the template's."""
    mesh, truth = simpop(face)
    posed, m = random_pose(mesh, seed=seed)
    a = pose(setup, posed)
    err = landmark_errors(setup, a, truth, m)
    assert np.median(err) < 6.0 and err.max() < 12.0, dict(zip(FIVE, err.round(1)))
    assert_ranking(a)
    assert a.margin > 0.02


def _counting_nose_poses(monkeypatch) -> list:
    from workbench.core.fitting import align

    calls: list = []
    plain = align._HypothesisSearch.nose_poses

    def counted(self, rough):
        calls.append(len(rough))
        return plain(self, rough)

    monkeypatch.setattr(align._HypothesisSearch, "nose_poses", counted)
    return calls


def test_an_evident_pose_skips_the_nose_tip_poses_and_loses_nothing(setup, warped, monkeypatch):
    """A dense face scan's corrected rough pose is evident (relief 0.6-0.7): the nose-tip poses are not searched,
    and searching them would not change the pose."""
    from workbench.core.fitting import align

    truth, skin = warped
    posed, m = random_pose(face_scan(skin, seed=1), seed=7)
    calls = _counting_nose_poses(monkeypatch)
    a = pose(setup, posed)
    assert calls == [] and a.evidence >= align._NOSE_SKIP
    assert np.median(landmark_errors(setup, a, truth, m)) < 5.0
    monkeypatch.setattr(align, "_NOSE_SKIP", 2.0)                   # never evident enough: always searched
    b = pose(setup, posed)
    assert len(calls) == 1 and np.allclose(a.scan_to_std, b.scan_to_std)


@pytest.mark.parametrize("face, seed", [(2, 1), (4, 2)])
def test_a_faint_pose_searches_the_nose_tip_poses(setup, simpop, monkeypatch, face, seed):
    """The SIMPOP masks' relief is faint (their right poses: evidence about 0.2): the nose-tip poses are searched,
    and they are what finds these two."""
    from workbench.core.fitting import align

    mesh, truth = simpop(face)
    posed, m = random_pose(mesh, seed=seed)
    calls = _counting_nose_poses(monkeypatch)
    a = pose(setup, posed)
    assert len(calls) == 1 and a.evidence < align._NOSE_SKIP
    assert np.median(landmark_errors(setup, a, truth, m)) < 6.0
    monkeypatch.setattr(align, "_NOSE_SKIP", 0.0)                   # every pose evident: never searched
    b = pose(setup, posed)
    assert np.median(landmark_errors(setup, b, truth, m)) > 6.0
