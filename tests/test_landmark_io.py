"""Landmark files: CSV, Slicer .mrk.json / .fcsv, MeshLab .pp: round trips, real conventions, refusals."""
from __future__ import annotations

import json

import numpy as np
import pytest

from workbench.core.errors import LandmarkError
from workbench.core.io.landmark_io import LandmarkFile, read_landmarks, write_landmarks
from workbench.core.model.landmarks import catalogue


@pytest.fixture(scope="module")
def sample():
    """The reference head's 60 skin and 22 skull landmarks plus one foreign name, with statuses."""
    from workbench.core.reference.heads import load_reference

    head = load_reference()
    skin, skull = head.skin_landmarks, head.skull_landmarks
    names = list(skin.names) + list(skull.names) + ["F-1"]
    pos = np.vstack([skin.array(head), skull.array(head), [[1.0 / 3.0, -2.0 / 7.0, 1e-7]]])
    layers = ["skin"] * len(skin.names) + ["skull"] * len(skull.names) + ["skin"]
    status = ["defined"] * (len(names) - 1) + ["undefined"]
    assert sorted(names[:-1]) == sorted(catalogue().names)
    return LandmarkFile(names, pos, layers, status)


@pytest.mark.parametrize("suffix", [".csv", ".mrk.json", ".fcsv", ".pp"])
def test_round_trip_keeps_names_positions_layers(tmp_path, sample, suffix):
    path = write_landmarks(sample, tmp_path / f"marks{suffix}")
    back = read_landmarks(path)
    assert back.names == sample.names
    assert back.layers == sample.layers
    np.testing.assert_array_equal(back.positions, sample.positions)  # repr() of floats is exact
    assert back.unknown == ["F-1"]
    assert "F-1" in back.unknown_message()
    if suffix in (".csv", ".mrk.json"):
        assert back.status == sample.status


def test_csv_layer_defaults_to_skin_and_unknown_names_are_reported(tmp_path):
    path = tmp_path / "l.csv"
    path.write_text("name,x,y,z\nn,0,10,80\nprn,0,-20,110\ngonion_r,-50,-70,10\ntr,0,90,70\n")
    lm = read_landmarks(path)
    assert lm.layers == ["skin"] * 4
    assert lm.names == ["n", "prn", "gonion_r", "tr"]
    assert lm.unknown == ["gonion_r", "tr"]
    assert "gonion_r is a skull landmark" in lm.unknown_message()
    np.testing.assert_array_equal(lm.as_dict()["prn"], [0, -20, 110])
    scaled = read_landmarks(path, scale=10.0)
    np.testing.assert_array_equal(scaled.positions, lm.positions * 10)


def test_csv_with_layer_and_extra_columns(tmp_path):
    path = tmp_path / "l.csv"
    path.write_text("# made by hand\nindex,Name,Layer,X,Y,Z,note\n"
                    "1,gonion_r,skull,-50,-70,10,a\n2,go_r,,-55,-72,12,b\n")
    lm = read_landmarks(path)
    assert lm.layers == ["skull", "skin"] and lm.unknown == []
    assert lm.layer("skull")[0] == ["gonion_r"]


def test_slicer_mrk_json_in_slicers_own_form(tmp_path):
    doc = {"@schema": "https://raw.githubusercontent.com/slicer/slicer/master/Modules/Loadable/Markups/Resources/"
                      "Schema/markups-schema-v1.0.3.json#",
           "markups": [{"type": "Fiducial", "coordinateSystem": "LPS", "coordinateUnits": "mm", "locked": False,
                        "labelFormat": "%N-%d", "controlPoints": [
                            {"id": "1", "label": "ex_r", "description": "", "associatedNodeID": "vtkMRMLModelNode4",
                             "position": [-45.2, 30.1, 60.0], "orientation": [-1, 0, 0, 0, -1, 0, 0, 0, 1],
                             "selected": True, "locked": False, "visibility": True, "positionStatus": "defined"},
                            {"id": "2", "label": "nasion", "position": [0.0, 35.0, 75.5],
                             "positionStatus": "preview"},
                            {"id": "3", "label": "F-3", "position": [1.0, 2.0, 3.0], "positionStatus": "defined"}],
                        "measurements": [], "display": {"visibility": True}}]}
    path = tmp_path / "F.mrk.json"
    path.write_text(json.dumps(doc))
    lm = read_landmarks(path)
    assert lm.names == ["ex_r", "nasion", "F-3"]
    assert lm.layers == ["skin", "skull", "skin"]  # no layer in the file: the catalogue decides
    assert lm.status == ["defined", "preview", "defined"]
    assert lm.coordinate_system == "LPS" and lm.unknown == ["F-3"]
    np.testing.assert_array_equal(lm.positions[1], [0.0, 35.0, 75.5])


def test_slicer_fcsv_old_and_new_headers(tmp_path):
    new = tmp_path / "new.fcsv"
    new.write_text("# Markups fiducial file version = 4.11\n# CoordinateSystem = LPS\n"
                   "# columns = id,x,y,z,ow,ox,oy,oz,vis,sel,lock,label,desc,associatedNodeID\n"
                   "vtkMRMLMarkupsFiducialNode_0,-45.2,30.1,60,0,0,0,1,1,1,0,ex_r,,vtkMRMLModelNode4\n"
                   "vtkMRMLMarkupsFiducialNode_1,0,35,75.5,0,0,0,1,1,1,0,nasion,,\n")
    lm = read_landmarks(new)
    assert lm.names == ["ex_r", "nasion"] and lm.layers == ["skin", "skull"] and lm.coordinate_system == "LPS"
    old = tmp_path / "old.fcsv"
    # Slicer 4.6 style: numeric coordinate system (0 = RAS) and the same column set.
    old.write_text("# Markups fiducial file version = 4.6\n# CoordinateSystem = 0\n"
                   "# columns = id,x,y,z,ow,ox,oy,oz,vis,sel,lock,label,desc,associatedNodeID\n"
                   "vtkMRMLMarkupsFiducialNode_0,1.5,2.5,3.5,0,0,0,1,1,1,0,prn,,\n")
    lm = read_landmarks(old)
    assert lm.coordinate_system == "RAS" and lm.names == ["prn"]
    np.testing.assert_array_equal(lm.positions, [[1.5, 2.5, 3.5]])


def test_meshlab_pp_as_meshlab_writes_it(tmp_path):
    path = tmp_path / "scan_picked_points.pp"
    path.write_text("""<!DOCTYPE PickedPoints>
<PickedPoints>
 <DocumentData>
  <DateTime time="10:00:00" date="2025-01-01"/>
  <User name="someone"/>
  <DataFileName name="scan.ply"/>
  <templateName name=""/>
 </DocumentData>
 <point x="-45.2" y="30.1" z="60" active="1" name="ex_r"/>
 <point x="45.2" y="30.1" z="60" active="0" name="ex_l"/>
 <point x="0" y="-70" z="20" active="1" name="menton"/>
</PickedPoints>
""")
    lm = read_landmarks(path)
    assert lm.names == ["ex_r", "ex_l", "menton"]
    assert lm.status == ["active", "inactive", "active"]
    assert lm.layers == ["skin", "skin", "skull"] and lm.unknown == []


@pytest.mark.parametrize("name, text, message", [
    ("nan.csv", "name,x,y,z\nn,0,1,2\nprn,nan,1,2\n", "prn have missing, NaN"),
    ("blank.csv", "name,x,y,z\nn,0,1,2\nprn,,1,2\n", "prn have missing"),
    ("dup.csv", "name,x,y,z\nn,0,1,2\nprn,0,1,3\nn,4,5,6\n", "duplicate.*n \\(skin\\)"),
    ("noname.csv", "index,name_in_source,x,y,z\n1,S000,1,2,3\n", "lacks column.*name"),
    ("text.csv", "name,x,y,z\nn,zero,1,2\n", "x of 'n' is 'zero'"),
    ("short.csv", "name,x,y,z\nn,0,1\n", "fewer fields"),
    ("empty.csv", "", "empty"),
    ("layer.csv", "name,layer,x,y,z\nn,bone,0,1,2\n", "unknown layer.*bone"),
    ("bad.mrk.json", '{"markups": [{"controlPoints": [{"label": "n", "position": [0, 1', "not valid JSON"),
    ("nopos.mrk.json", '{"markups": [{"controlPoints": [{"label": "n", "positionStatus": "undefined"}]}]}',
     "'n' has no position"),
    ("foreign.mrk.json", '{"something": 1}', "no 'markups'"),
    ("trunc.fcsv", "# columns = id,x,y,z,ow,ox,oy,oz,vis,sel,lock,label,desc,associatedNodeID\nid0,1,2\n",
     "truncated"),
    ("bad.pp", "<PickedPoints><point x='1' y='2' z='3' name='n'>", "not valid XML"),
    ("wrong.pp", "<Other/>", "not <PickedPoints>"),
])
def test_bad_files_are_refused_with_the_reason(tmp_path, name, text, message):
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(LandmarkError, match=message):
        read_landmarks(path)


def test_writing_refuses_bad_data_and_leaves_no_file(tmp_path, sample):
    target = tmp_path / "out.csv"
    bad = LandmarkFile(["n", "n"], np.zeros((2, 3)))
    with pytest.raises(LandmarkError, match="duplicate"):
        write_landmarks(bad, target)
    with pytest.raises(LandmarkError, match="no landmark writer"):
        write_landmarks(sample, tmp_path / "out.txt")
    assert list(tmp_path.iterdir()) == []
