"""`headshop fit` end to end on a synthetic scan, and the real scans (skipped without ../shared)."""
from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from fitting_synth import GIVEN, face_scan, smooth_warp, truth_landmarks

from workbench.cli import main


@pytest.fixture(scope="module")
def scan_files(tmp_path_factory):
    from workbench.core.io.landmark_io import LandmarkFile, write_landmarks
    from workbench.core.io.meshio import write_mesh
    from workbench.core.reference.heads import load_reference

    ref = load_reference()
    truth, skin = truth_landmarks(ref, smooth_warp(ref, seed=1))
    scan = face_scan(skin, seed=1)
    d = tmp_path_factory.mktemp("fit")
    # the scan in centimetres, shifted: exports must come back in the same frame and unit
    scan_cm = scan.with_vertices(scan.vertices / 10.0 + [5.0, 0.0, 0.0])
    write_mesh(scan_cm, d / "scan.ply")
    write_landmarks(LandmarkFile(list(GIVEN), np.array([truth[n] / 10.0 + [5.0, 0, 0] for n in GIVEN])),
                    d / "lm.csv")
    return d, truth


def test_cli_fit_writes_head_and_exports_in_scan_units(scan_files):
    from workbench.core.io.headfile import load_head
    from workbench.core.io.meshio import read_mesh

    d, truth = scan_files
    rc = main(["fit", str(d / "scan.ply"), "--landmarks", str(d / "lm.csv"), "--units", "cm", "-o", str(d / "h.head"),
               "--export-skin", str(d / "skin.ply"), "--export-skull", str(d / "skull.ply"),
               "--export-landmarks", str(d / "out.csv"), "--metrics", str(d / "m.json"), "--quiet"])
    assert rc == 0
    head = load_head(d / "h.head")
    assert head.skin_fields["scan_distance"].shape == (head.skin.n_vertices,)
    skin, _ = read_mesh(d / "skin.ply", units="mm")       # numbers as written: centimetres, scan frame
    m = head.standard_to_scan                              # standard frame (mm) → scan frame (mm)
    assert np.allclose(skin.vertices, (head.skin.vertices @ m[:3, :3].T + m[:3, 3]) / 10.0, atol=1e-5)
    # the fitted skin overlays the scan in the scan's own frame and unit: close to the true skin there
    scan, _ = read_mesh(d / "scan.ply", units="mm")
    from workbench.core.fitting.surface import Surface

    assert np.median(Surface(scan).closest(skin.vertices)[2]) < 0.1      # cm
    skull, _ = read_mesh(d / "skull.ply", units="mm")
    assert skull.n_vertices == head.skull.n_vertices + head.mandible.n_vertices
    rows = list(csv.DictReader(open(d / "out.csv")))
    assert {r["layer"] for r in rows} == {"skin", "skull"} and len(rows) == 60 + 22
    prn = next(r for r in rows if r["name"] == "prn")
    assert np.allclose([float(prn[a]) for a in "xyz"], truth["prn"] / 10.0 + [5, 0, 0], atol=0.05)
    mj = json.loads((d / "m.json").read_text())
    m = mj
    assert m["scan_to_skin"]["final"]["median_mm"] < 0.5 and len(m["iterations"]) == 3
    assert m["iterations"][2]["pairs_total"] > m["iterations"][0]["pairs_total"]


def test_cli_refuses_bad_output_before_work(scan_files, capsys):
    d, _ = scan_files
    rc = main(["fit", str(d / "scan.ply"), "-o", str(d / "missing" / "h.head"), "--quiet"])
    assert rc == 1 and "does not exist" in capsys.readouterr().err
    rc = main(["fit", str(d / "scan.ply"), "-o", str(d / "h2.head"), "--metrics", str(d / "m.txt"), "--quiet"])
    assert rc == 1 and not (d / "h2.head").exists()


def test_real_dummyhead_fits_automatically(scans_dir):
    from workbench.core.fitting import fit_head
    from workbench.core.io.meshio import read_mesh
    from workbench.core.reference.heads import load_reference

    scan, report = read_mesh(scans_dir / "rvcg" / "dummyhead.obj")
    result = fit_head(scan, load_reference(), scale_known=not report.arbitrary)
    assert result.distances[-1]["median_mm"] < 0.8
    rows = list(csv.DictReader(open(scans_dir / "rvcg" / "dummyhead_landmarks.csv")))
    truth = np.array([[float(r[a]) for a in "xyz"] for r in rows])
    pos = result.head.skin_landmark_positions()
    s = result.head.standard_to_scan
    names = ["ex_r", "en_r", "en_l", "ex_l", "prn", "ch_r", "ch_l"]
    fit = np.array([pos[n] for n in names]) @ s[:3, :3].T + s[:3, 3]
    err = np.linalg.norm(fit - truth, axis=1)
    assert np.median(err) < 10.0 and err[:4].max() < 10.0, dict(zip(names, err.round(1)))   # a wrong pose: 20+ mm
