"""Automatic initialisation: symmetry plane, facial profile, region fits and the first landmark set.

Synthetic scans come from the reference head (truth known); the rvcg scans (7 landmark files: ex r/l, en r/l,
prn, ch r/l) are used when ../shared is present."""
from __future__ import annotations

import csv

import numpy as np
import pytest
from fitting_synth import face_scan, random_pose, smooth_warp, truth_landmarks
from scipy.spatial.transform import Rotation

from workbench.core.fitting import fit as fitmod
from workbench.core.fitting import profile
from workbench.core.fitting.align import Alignment, align_scan, face_pose
from workbench.core.fitting.predict import SNAP_MM, reference_landmarks, snap
from workbench.core.fitting.regions import eye_opening_faces, propose_landmarks
from workbench.core.fitting.surface import Surface
from workbench.core.fitting.symmetry import face_samples, find_symmetry
from workbench.core.geometry import similarity as sim
from workbench.core.geometry.mesh import Mesh

RVCG7 = ["ex_r", "en_r", "en_l", "ex_l", "prn", "ch_r", "ch_l"]
EX_DEFECT = ("known defect (docs/reference-head.md 'Known defects'): the automatic proposal of ex (fitting/regions.py) "
             "lies 5.7 / 6.2 mm from the human ex on the rvcg dummyhead (build 1.6; on a reference-made scan 3.0 / "
             "5.5 mm since the eye openings' hidden skin left the smoothed normals)")


@pytest.fixture(scope="module")
def ref():
    from workbench.core.reference.heads import load_reference

    return load_reference()


@pytest.fixture(scope="module")
def setup(ref):
    names, pos, normals = reference_landmarks(ref)
    face = np.array([n.split("_")[0] in fitmod.FACE_LANDMARKS for n in names])
    return Surface(ref.skin), fitmod.face_mask(ref), names, pos, normals, face


def propose(setup, scan: Mesh, unit_known=True):
    """The automatic pose and first landmark set (name → position in the scan's frame, confidence)."""
    from workbench.core.reference.heads import load_reference

    ref_surf, mask, names, pos, normals, face = setup
    surf = Surface(fitmod._check_scan(scan), orient=True)

    def evidence(affine):
        inv = np.linalg.inv(affine)
        moved, moved_n = fitmod._through(inv, pos[face], normals[face])
        return float(snap(moved, moved_n, surf, SNAP_MM * sim.scale_of(inv))[1].mean())

    a = align_scan(surf, ref_surf, mask, 1.0 if unit_known else None, landmarks=evidence,
                   reference_landmarks=dict(zip(names, pos)),
                   hidden_faces=eye_opening_faces(load_reference()))      # the setup's reference, as fit does
    p, ok, _, conf = propose_landmarks(a, a.affine, names, pos, normals, surf, SNAP_MM / a.scale)
    return a, dict(zip(names, p)), dict(zip(names, conf))


def turned(yaw=0.0, pitch=0.0, roll=0.0, scale=1.0, shift=(0.0, 0.0, 0.0)) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = scale * Rotation.from_euler("yxz", [yaw, pitch, roll], degrees=True).as_matrix()
    m[:3, 3] = shift
    return m


@pytest.fixture(scope="module")
def symmetric_scan(ref):
    """The reference's own (symmetric) face, noisy, with holes, back of the head cropped: truth frame = identity."""
    return face_scan(ref.skin, seed=4, holes=4)


def test_mirror_icp_finds_the_symmetry_plane_from_a_turned_guess(symmetric_scan):
    surf = Surface(symmetric_scan, orient=True)
    guess = turned(yaw=7.0, roll=-5.0, shift=(4.0, 0.0, 0.0))          # the rough pose is off in yaw and roll
    pts, nrm = face_samples(surf, guess)
    sym = find_symmetry(surf, guess, pts, nrm)
    # the true plane x = 0 seen in the guessed frame: its normal is the guess's rotation of +x
    true_n = guess[:3, :3] @ [1.0, 0.0, 0.0]
    angle = np.degrees(np.arccos(abs(sym.normal @ true_n)))
    assert angle < 1.0, angle
    assert abs(sym.offset - guess[:3, 3] @ true_n) < 1.0
    assert sym.residual_mm < 0.5 and sym.support > 0.8
    # moving the plane onto x = 0 undoes the yaw and roll but leaves the pitch alone
    fixed = sym.to_midplane() @ guess
    assert np.allclose(fixed[:3, :3] @ [1.0, 0.0, 0.0], [1.0, 0.0, 0.0], atol=0.02)


def test_profile_registration_fixes_pitch_scale_and_shift(ref, setup, symmetric_scan):
    ref_surf, _, names, pos, _, _ = setup
    surf = Surface(symmetric_scan, orient=True)
    rough = turned(pitch=14.0, scale=1.12, shift=(0.0, 9.0, -6.0))     # what a whole-surface ICP can leave
    a = Alignment(rough, 1.0, 1.0, 1.0, searched=1)
    face_pose(surf, a, profile.reference_profile(ref_surf, dict(zip(names, pos))))
    m = a.scan_to_std
    angle = np.degrees(Rotation.from_matrix(m[:3, :3] / sim.scale_of(m)).magnitude())
    assert angle < 2.0 and abs(sim.scale_of(m) - 1.0) < 0.03, (angle, sim.scale_of(m))
    assert np.linalg.norm(sim.apply(m, pos[[names.index("prn")]])[0] - pos[names.index("prn")]) < 2.0
    assert a.profile_mm < 0.5


def test_midline_profile_of_the_reference_is_its_outer_face(ref, setup):
    ref_surf, _, names, pos, _, _ = setup
    shape = profile.reference_profile(ref_surf, dict(zip(names, pos)))
    # the nose tip is the most forward point, the profile runs brow to chin, no point inside the mouth
    assert abs(shape.yz[:, 1].max() - pos[names.index("prn")][2]) < 1.0
    lips = np.abs(shape.yz[:, 0] - pos[names.index("sto")][1]) < 3.0
    assert shape.yz[lips, 1].min() > pos[names.index("sto")][2] - 4.0
    gaps = np.linalg.norm(np.diff(shape.yz, axis=0), axis=1)
    assert np.median(gaps) < 1.5


@pytest.fixture(scope="module")
def synthetic(ref):
    truth, skin = truth_landmarks(ref, smooth_warp(ref, seed=1))
    return truth, face_scan(skin, seed=1)


def test_synthetic_scan_in_random_pose_and_unit(setup, synthetic):
    truth, scan = synthetic
    errors = []
    for seed, unit in ((3, 0.001), (8, 0.1)):                           # metres, centimetres; unit unknown
        posed, m = random_pose(scan, seed=seed, scale=unit)
        a, pos, conf = propose(setup, posed, unit_known=False)
        back = np.linalg.inv(m)
        err = np.array([np.linalg.norm(sim.apply(back, pos[n][None])[0] - truth[n]) for n in RVCG7])
        assert err.max() < 5.5 and np.median(err) < 3.5, dict(zip(RVCG7, err.round(1)))
        assert abs(a.scale * unit - 1.0) < 0.1                     # the size is found
        assert min(conf[n] for n in ("prn", "ch_r", "ch_l")) > 0.3 and np.median([conf[n] for n in RVCG7]) > 0.3
        errors.append(err)
    assert np.abs(errors[0] - errors[1]).max() < 1.0             # the same answer in any pose and unit


def test_confidence_drops_where_the_scan_has_no_surface(setup, synthetic):
    truth, scan = synthetic
    centres = scan.vertices[scan.faces].mean(1)
    holed = Mesh(scan.vertices, scan.faces[np.linalg.norm(centres - truth["ch_r"], axis=1) > 14.0])
    _, pos, conf = propose(setup, holed)
    assert conf["ch_r"] < 0.05 < 0.3 < conf["ch_l"]
    assert np.linalg.norm(pos["ch_l"] - truth["ch_l"]) < 4.0


@pytest.fixture(scope="module")
def rvcg(scans_dir):
    from workbench.core.io.meshio import read_mesh

    out = {}
    for stem in ("humface", "dummyhead"):
        scan, _ = read_mesh(scans_dir / "rvcg" / f"{stem}.obj")
        rows = list(csv.DictReader(open(scans_dir / "rvcg" / f"{stem}_landmarks.csv")))
        out[stem] = scan, np.array([[float(r[a]) for a in "xyz"] for r in rows])
    return out


@pytest.mark.parametrize("stem", ["humface", pytest.param("dummyhead", marks=pytest.mark.xfail(strict=True,
                                                                                          reason=EX_DEFECT))])
def test_rvcg_automatic_landmarks_within_5_mm_in_any_pose(setup, rvcg, stem):
    scan, true = rvcg[stem]
    a, pos, conf = propose(setup, scan)
    err = np.linalg.norm(np.array([pos[n] for n in RVCG7]) - true, axis=1)
    assert err.max() < 4.5 and np.median(err) < 3.0, dict(zip(RVCG7, err.round(1)))
    assert err[RVCG7.index("prn")] < 2.0 and conf["prn"] > 0.5        # the nose tip is found on the scan
    assert err[-2:].max() < 3.5                                         # mouth corners: the pits of the lips
    assert a.face_evidence >= fitmod.NOT_HEAD_EVIDENCE and a.median_mm < fitmod.NOT_HEAD_MEDIAN_MM
    posed, m = random_pose(scan, seed=5, scale=0.1)                   # centimetres, turned, unit unknown
    _, pos2, _ = propose(setup, posed, unit_known=False)
    back = np.linalg.inv(m)
    err2 = np.linalg.norm(sim.apply(back, np.array([pos2[n] for n in RVCG7])) - true, axis=1)
    assert np.abs(err2 - err).max() < 1.5, dict(zip(RVCG7, err2.round(1)))


def test_the_eye_corners_normals_leave_out_the_skin_inside_the_eye_openings(ref):
    """The skin inside the eye openings (socket lining, the lids' inner faces) is no scan's: with it, ex's
    smoothed normal pointed 56° down, onto the lower lid, and the proposal landed there; without it, it points
    out and forward, as the face around the outer canthus does."""
    from workbench.core.fitting.regions import smoothed_normals

    hidden = eye_opening_faces(ref)
    centres = ref.skin.vertices[ref.skin.faces[hidden]].mean(1)
    near_eye = np.min([np.linalg.norm(centres - c, axis=1) for c in ref.eye_centres], axis=0)
    assert 100 < hidden.sum() < 0.15 * len(hidden) and near_eye.max() < 20.0     # the openings only (~500 a side)
    surf = Surface(ref.skin)
    ex = np.array([ref.skin_landmark_positions()[n] for n in ("ex_r", "ex_l")])
    plain, outer = smoothed_normals(surf, ex), smoothed_normals(surf, ex, hidden=hidden)
    assert (plain[:, 1] < -0.7).all()                                  # the opening's skin turned it downwards
    assert (outer[:, 0] * [-1.0, 1.0] > 0.5).all() and (outer[:, 2] > 0.4).all() and (outer[:, 1] > -0.6).all()
