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
