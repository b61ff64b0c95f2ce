"""One rule for every export (issue 17 item 5): the scan's own frame and units by default, the standard frame in
mm with --frame standard, and the true unit in every mesh header; a fit's and an aging's exports overlay."""
import numpy as np
import pytest
from fitting_synth import GIVEN, face_scan, smooth_warp, truth_landmarks

from workbench.cli import main


@pytest.fixture(scope="module")
def fitted_in_cm(tmp_path_factory):
    from workbench.core.io.landmark_io import LandmarkFile, write_landmarks
    from workbench.core.io.meshio import write_mesh
    from workbench.core.reference.heads import load_reference

    ref = load_reference("f")
    truth, skin = truth_landmarks(ref, smooth_warp(ref, seed=2))
    d = tmp_path_factory.mktemp("frames")
    scan = face_scan(skin, seed=2)
    write_mesh(scan.with_vertices(scan.vertices / 10.0 + [5.0, 0.0, 0.0]), d / "scan.ply")   # cm, shifted
    write_landmarks(LandmarkFile(list(GIVEN), np.array([truth[n] / 10.0 + [5.0, 0, 0] for n in GIVEN])),
                    d / "lm.csv")
    assert main(["fit", str(d / "scan.ply"), "--landmarks", str(d / "lm.csv"), "--units", "cm", "--iterations",
                 "0", "-o", str(d / "fit.head"), "--export-skin", str(d / "fit_skin.ply"), "--quiet"]) == 0
    return d


def _header(path) -> str:
    return path.read_bytes().split(b"end_header")[0].decode("ascii", "replace")


@pytest.mark.slow
def test_fit_and_age_exports_share_the_scan_frame_and_say_its_unit(fitted_in_cm):
    from workbench.core.io.meshio import read_mesh

    d = fitted_in_cm
    assert "units: cm" in _header(d / "fit_skin.ply")
    assert main(["age", str(d / "fit.head"), "--to", "24", "-o", str(d / "a.head"),
                 "--export-skin", str(d / "aged_skin.ply"), "--no-shape-prior"]) == 0
    assert "units: cm" in _header(d / "aged_skin.ply")
    fit_skin, _ = read_mesh(d / "fit_skin.ply", units="mm")     # the numbers as written
    aged_skin, _ = read_mesh(d / "aged_skin.ply", units="mm")
    # 25 -> 24 years changes a head by a few mm: both exports lie in the same frame (cm, shifted by 5 cm).
    gap = np.linalg.norm(fit_skin.vertices - aged_skin.vertices, axis=1)
    assert np.median(gap) < 0.3 and np.allclose(fit_skin.vertices.mean(0), aged_skin.vertices.mean(0), atol=0.5)
    assert main(["age", str(d / "fit.head"), "--to", "24", "-o", str(d / "b.head"), "--frame", "standard",
                 "--export-skin", str(d / "std_skin.ply"), "--no-shape-prior"]) == 0
    assert "units: mm" in _header(d / "std_skin.ply")
    std, _ = read_mesh(d / "std_skin.ply", units="mm")
    assert np.ptp(std.vertices, axis=0).max() > 5 * np.ptp(aged_skin.vertices, axis=0).max()   # mm, not cm


def test_a_head_without_a_scan_exports_in_the_standard_frame_in_mm(tmp_path):
    from workbench.core.io.meshio import read_mesh
    from workbench.core.reference.heads import load_reference

    assert main(["age", "reference", "--to", "24", "-o", str(tmp_path / "a.head"),
                 "--export-skin", str(tmp_path / "s.ply"), "--no-shape-prior"]) == 0
    skin, _ = read_mesh(tmp_path / "s.ply", units="mm")
    ref = load_reference("f")
    assert "units: mm" in _header(tmp_path / "s.ply")
    assert abs(np.ptp(skin.vertices[:, 1]) - np.ptp(ref.skin.vertices[:, 1])) < 10.0


@pytest.mark.slow
def test_simulate_exports_follow_the_same_rule(fitted_in_cm):
    from workbench.core.io.meshio import read_mesh

    d = fitted_in_cm
    assert main(["simulate", str(d / "fit.head"), "--expression", "neutral", "--seconds", "0.1",
                 "--export-skin", str(d / "sim_skin.ply")]) == 0
    assert "units: cm" in _header(d / "sim_skin.ply")
    fit_skin, _ = read_mesh(d / "fit_skin.ply", units="mm")
    sim_skin, _ = read_mesh(d / "sim_skin.ply", units="mm")
    assert np.median(np.linalg.norm(fit_skin.vertices - sim_skin.vertices, axis=1)) < 0.1      # cm
