"""Nothing switches mode behind the user's back (issue 16 item 5): `fit --landmarks FILE` with a file that holds no
known skin landmark is refused, instead of quietly becoming an automatic fit."""
import pytest

from workbench.cli import main

EMPTY = {
    "empty.fcsv": "# Markups fiducial file version = 4.11\n# CoordinateSystem = LPS\n"
                  "# columns = id,x,y,z,ow,ox,oy,oz,vis,sel,lock,label,desc,associatedNodeID\n",
    "nopoints.pp": '<!DOCTYPE PickedPoints>\n<PickedPoints>\n <DocumentData>\n  <DataFileName name="s.ply"/>\n'
                   ' </DocumentData>\n</PickedPoints>\n',
    "unknown.csv": "name,x,y,z\nfoo,0,0,0\nbar,1,1,1\nbaz,2,2,2\n",
}


@pytest.mark.parametrize("name", sorted(EMPTY))
def test_a_landmark_file_without_known_skin_landmarks_is_refused(tmp_path, capsys, name):
    from fitting_synth import face_scan

    from workbench.core.io.meshio import write_mesh
    from workbench.core.reference.heads import load_reference

    scan = tmp_path / "s.ply"
    write_mesh(face_scan(load_reference("f").skin, seed=0), scan)
    (tmp_path / name).write_text(EMPTY[name])
    out = tmp_path / "out.head"
    code = main(["fit", str(scan), "--landmarks", str(tmp_path / name), "-o", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 1
    assert name in err and ("no skin landmark" in err or "no landmark" in err or "empty" in err)
    assert not out.exists()


@pytest.mark.slow
def test_a_misspelt_name_is_reported_once_and_the_fit_goes_on_without_it(tmp_path, capsys):
    import numpy as np
    from fitting_synth import GIVEN, face_scan, smooth_warp, truth_landmarks

    from workbench.core.io.landmark_io import LandmarkFile, write_landmarks
    from workbench.core.io.meshio import write_mesh
    from workbench.core.reference.heads import load_reference

    ref = load_reference("f")
    truth, skin = truth_landmarks(ref, smooth_warp(ref, seed=4))
    write_mesh(face_scan(skin, seed=4), tmp_path / "s.ply")
    names = ["pnr" if n == "prn" else n for n in GIVEN]
    write_landmarks(LandmarkFile(names, np.array([truth[n] for n in GIVEN])), tmp_path / "lm.csv")
    assert main(["fit", str(tmp_path / "s.ply"), "--landmarks", str(tmp_path / "lm.csv"), "--iterations", "0",
                 "-o", str(tmp_path / "out.head"), "--quiet"]) == 0
    err = capsys.readouterr().err
    assert "pnr: did you mean prn" in err and "error" not in err
    assert (tmp_path / "out.head").is_file()
