"""Exports read back with independent readers (trimesh, meshio, json, csv, xml, the GLB spec) and compared."""
from __future__ import annotations

import csv
import json
import struct
import xml.etree.ElementTree as ET

import meshio
import numpy as np
import pytest
import trimesh

from workbench.cli import main
from workbench.core.errors import InputError
from workbench.core.model.head import PARTS
from workbench.document import ApplyOutcome, Case, PlaceLandmark, SetParameter, save_case
from workbench.document.operations import run_age
from workbench.report import export_meshes, export_tables


@pytest.fixture(scope="module")
def aged_case(tmp_path_factory):
    """The reference head (25 y) aged to 12 with the real aging code, saved as a case file."""
    from workbench.core.reference.heads import load_reference

    case = Case.from_head(load_reference("f"), "reference")
    PlaceLandmark("prn", [1.5, 2.5, 3.5]).do(case)
    PlaceLandmark("n", [0.0, 30.0, 5.0], status="mid-air").do(case)
    SetParameter("aging.puffiness", 0.0).do(case)
    ApplyOutcome(run_age(case, 12.0)).do(case)
    path = save_case(case, tmp_path_factory.mktemp("case") / "aged.hcase")
    return case, path


def test_obj_with_materials_reads_back_with_trimesh(aged_case, tmp_path):
    case, path = aged_case
    assert main(["export", str(path), "--meshes", str(tmp_path / "head.obj")]) == 0
    mtl = (tmp_path / "head.mtl").read_text()
    scene = trimesh.load(tmp_path / "head.obj", process=False)
    assert sorted(scene.geometry) == sorted(PARTS)
    for part in PARTS:
        geo = scene.geometry[part]
        np.testing.assert_allclose(geo.vertices, case.head.part(part).vertices, atol=1e-6)
        np.testing.assert_array_equal(geo.faces, case.head.part(part).faces)
        kd = np.array(export_meshes.COLOURS[part])
        np.testing.assert_allclose(geo.visual.material.diffuse[:3] / 255.0, kd, atol=1 / 255)
        assert f"newmtl {part}" in mtl


@pytest.mark.parametrize("suffix", [".ply", ".stl"])
def test_ply_and_stl_one_file_per_part_read_back_with_meshio(aged_case, tmp_path, suffix):
    case, path = aged_case
    out = tmp_path / f"head{suffix}"
    assert main(["export", str(path), "--meshes", str(out), "--parts", "skin,teeth", "--head", "12"]) == 0
    head = case.aged[12.0]
    for part in ("skin", "upper_teeth", "lower_teeth"):
        m = meshio.read(tmp_path / f"head-{part}{suffix}")
        tri = m.cells_dict["triangle"]
        want = head.part(part).vertices[head.part(part).faces]
        # STL stores float32 corners per triangle; PLY keeps the vertex list: compare triangle corners.
        np.testing.assert_allclose(m.points[tri], want, atol=1e-3 if suffix == ".stl" else 1e-9)
    assert not (tmp_path / f"head-skull{suffix}").exists()


def test_glb_scene_has_named_nodes_in_metres(aged_case, tmp_path):
    case, _ = aged_case
    export_meshes.write_meshes(case.head, tmp_path / "head.glb")
    scene = trimesh.load(tmp_path / "head.glb", process=False)
    names = {scene.graph[n][1] for n in scene.graph.nodes_geometry}
    assert names == set(PARTS)
    for node in scene.graph.nodes_geometry:
        geo = scene.geometry[scene.graph[node][1]]
        np.testing.assert_allclose(geo.vertices * 1000.0, case.head.part(node).vertices, atol=1e-3)


def _read_glb(path):
    """Parse a GLB by the spec: header, JSON chunk, BIN chunk; return (doc, accessor reader)."""
    raw = path.read_bytes()
    magic, version, total = struct.unpack_from("<4sII", raw, 0)
    assert (magic, version, total) == (b"glTF", 2, len(raw))
    jlen, jtype = struct.unpack_from("<I4s", raw, 12)
    doc = json.loads(raw[20:20 + jlen])
    blen, btype = struct.unpack_from("<I4s", raw, 20 + jlen)
    assert (jtype, btype) == (b"JSON", b"BIN\0") and jlen % 4 == 0
    blob = raw[28 + jlen:28 + jlen + blen]

    def accessor(i):
        acc = doc["accessors"][i]
        view = doc["bufferViews"][acc["bufferView"]]
        dtype = {5126: np.float32, 5125: np.uint32}[acc["componentType"]]
        width = {"VEC3": 3, "SCALAR": 1}[acc["type"]]
        data = np.frombuffer(blob, dtype, acc["count"] * width, view["byteOffset"]).reshape(-1, width)
        if "min" in acc:
            np.testing.assert_allclose(data.min(0), acc["min"], rtol=1e-6)
            np.testing.assert_allclose(data.max(0), acc["max"], rtol=1e-6)
        return data

    return doc, accessor


def test_age_series_glb_has_one_morph_target_per_age(aged_case, tmp_path):
    case, path = aged_case
    out = tmp_path / "series.glb"
    assert main(["export", str(path), "--age-series", str(out), "--parts", "skin,skull"]) == 0
    doc, accessor = _read_glb(out)
    meshes = {m["name"]: m for m in doc["meshes"]}
    assert set(meshes) == {"skin", "skull"}
    for part in ("skin", "skull"):
        prim = meshes[part]["primitives"][0]
        base = accessor(prim["attributes"]["POSITION"]).astype(float) * 1000.0
        np.testing.assert_allclose(base, case.head.part(part).vertices, atol=1e-3)
        assert meshes[part]["extras"]["targetNames"] == ["age 12"] and len(prim["targets"]) == 1
        moved = base + accessor(prim["targets"][0]["POSITION"]).astype(float) * 1000.0
        np.testing.assert_allclose(moved, case.aged[12.0].part(part).vertices, atol=2e-3)
        assert np.abs(moved - base).max() > 5.0        # a 25 → 12 year change moves the skin by millimetres
    assert len(trimesh.load(out).geometry) == 2        # and trimesh reads it as a plain scene


def test_landmarks_in_four_formats_read_back_independently(aged_case, tmp_path):
    case, path = aged_case
    pos = case.head.landmark_positions()
    names = case.head.skin_landmarks.names + case.head.skull_landmarks.names
    for suffix in (".csv", ".mrk.json", ".fcsv", ".pp"):
        assert main(["export", str(path), "--landmarks", str(tmp_path / f"lm{suffix}")]) == 0
    with open(tmp_path / "lm.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    got = {r["name"]: [float(r["x"]), float(r["y"]), float(r["z"])] for r in rows}
    mrk = json.loads((tmp_path / "lm.mrk.json").read_text())
    points = mrk["markups"][0]["controlPoints"]
    with open(tmp_path / "lm.fcsv", newline="") as fh:
        fcsv = [r for r in csv.reader(fh) if r and not r[0].startswith("#")]
    pp = ET.parse(tmp_path / "lm.pp").getroot().findall("point")
    assert [r["name"] for r in rows] == names == [p["label"] for p in points] == [r[11] for r in fcsv] \
        == [p.get("name") for p in pp]
    assert {r["layer"] for r in rows} == {"skin", "skull"} and len(names) == 82
    # Slicer's files hold the standard frame (x left, y up, z forward) as LPS: L = x, P = -z, S = y.
    assert mrk["markups"][0]["coordinateSystem"] == "LPS"
    assert "# CoordinateSystem = LPS" in (tmp_path / "lm.fcsv").read_text()
    for k, n in enumerate(names):
        x, y, z = pos[n]
        np.testing.assert_allclose(got[n], pos[n], atol=1e-6)
        np.testing.assert_allclose(points[k]["position"], [x, -z, y], atol=1e-6)
        np.testing.assert_allclose([float(v) for v in fcsv[k][1:4]], [x, -z, y], atol=1e-6)
        np.testing.assert_allclose([float(pp[k].get(c)) for c in "xyz"], pos[n], atol=1e-6)
    # Read back, the Slicer files give the standard frame again.
    from workbench.core.io.landmark_io import read_landmarks

    for suffix in (".mrk.json", ".fcsv"):
        back = read_landmarks(tmp_path / f"lm{suffix}")
        np.testing.assert_allclose(back.positions, [pos[n] for n in names], atol=1e-6)


def test_scan_landmarks_keep_their_status(aged_case, tmp_path):
    case, _ = aged_case
    out = export_tables.write_landmark_file(export_tables.scan_landmark_file(case), tmp_path / "scan.csv")
    with open(out, newline="") as fh:
        rows = {r["name"]: r for r in csv.DictReader(fh)}
    assert rows["n"]["status"] == "mid-air" and rows["prn"]["status"] == "placed"
    assert [float(rows["prn"][c]) for c in "xyz"] == [1.5, 2.5, 3.5]


def test_measurement_csv_matches_the_aging_step(aged_case, tmp_path):
    case, path = aged_case
    out = tmp_path / "m.csv"
    assert main(["export", str(path), "--measurements", str(out)]) == 0
    with open(out, newline="") as fh:
        rows = list(csv.DictReader(fh))
    logged = case.aging_metrics[12.0]["measurements"]
    assert len(rows) == len(logged) > 10
    by_id = {m["id"]: m for m in logged}
    checked = 0
    for r in rows:
        m = by_id[r["id"]]
        if m.get("achieved") is not None and m.get("target") is not None:
            assert float(r["error"]) == pytest.approx(m["achieved"] - m["target"], abs=1e-9)
            assert float(r["value"]) == pytest.approx(m["current"])
            checked += 1
    assert checked > 10


def test_png_has_the_requested_size_and_shows_a_head(aged_case, tmp_path):
    from PIL import Image

    case, path = aged_case
    out = tmp_path / "face.png"
    assert main(["export", str(path), "--png", str(out), "--size", "320x240", "--view", "right"]) == 0
    img = np.asarray(Image.open(out).convert("RGB")).astype(float)
    assert img.shape == (240, 320, 3)
    non_white = (img.min(axis=2) < 240).mean()
    assert 0.05 < non_white < 0.9                       # a head fills part of the frame, not all or nothing


def test_turntable_gif_has_every_frame(aged_case, tmp_path):
    import imageio.v3 as iio

    from workbench.report.export_media import write_turntable

    case, _ = aged_case
    out = write_turntable(case.head, tmp_path / "turn.gif", size=(96, 96), frames=4)
    frames = iio.imread(out, index=None)
    assert frames.shape[0] == 4 and frames.shape[1:3] == (96, 96)
    assert np.abs(frames[0].astype(float) - frames[1].astype(float)).mean() > 1.0   # it turns


def test_interrupted_export_leaves_the_old_file(aged_case, tmp_path, monkeypatch):
    case, _ = aged_case
    out = tmp_path / "head.obj"
    out.write_text("old content\n")
    calls = {"n": 0}
    real = np.savetxt

    def failing(*a, **k):
        calls["n"] += 1
        if calls["n"] == 3:
            raise OSError(28, "No space left on device")
        return real(*a, **k)

    monkeypatch.setattr(np, "savetxt", failing)
    with pytest.raises(OSError):
        export_meshes.write_obj_scene(case.head, out)
    assert out.read_text() == "old content\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["head.mtl", "head.obj"]


def test_bad_export_requests_are_clear_errors(aged_case, tmp_path):
    case, path = aged_case
    with pytest.raises(InputError, match="does not exist"):
        export_meshes.write_meshes(case.head, tmp_path / "nowhere" / "a.obj")
    with pytest.raises(InputError, match="unknown head part"):
        export_meshes.parse_parts("skin,ears")
    with pytest.raises(InputError, match=".obj, .ply, .stl or .glb"):
        export_meshes.write_meshes(case.head, tmp_path / "a.fbx")
    assert main(["export", str(path), "--head", "40", "--meshes", str(tmp_path / "x.obj")]) == 1
    assert main(["export", str(path)]) == 1
    assert not (tmp_path / "x.obj").exists()


def test_one_bad_output_stops_the_export_before_any_file(aged_case, tmp_path, capsys):
    case, path = aged_case
    rc = main(["export", str(path), "--meshes", str(tmp_path / "head.ply"),
               "--landmarks", str(tmp_path / "missing" / "lm.csv")])
    assert rc == 1 and "--landmarks" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_animation_glb_has_a_morph_target_per_frame(aged_case, tmp_path):
    case, path = aged_case
    out = tmp_path / "smile.glb"
    assert main(["export", str(path), "--animation", str(out), "--expression", "smile", "--seconds", "0.2"]) == 0
    doc, accessor = _read_glb(out)
    prim = doc["meshes"][0]["primitives"][0]
    base = accessor(prim["attributes"]["POSITION"]).astype(float)
    scale = 1000.0 if np.ptp(base[:, 1]) < 1.0 else 1.0          # metres (glTF) or mm, whichever it wrote
    np.testing.assert_allclose(base * scale, case.head.skin.vertices, atol=2e-3)
    assert len(prim["targets"]) == 6                              # 0.2 s at 30 frames/s after the rest frame
    last = accessor(prim["targets"][-1]["POSITION"]).astype(float) * scale
    assert np.linalg.norm(last, axis=1).max() > 0.5               # the smile moves the skin
    assert doc.get("animations")                                  # and plays as an animation


def test_age_video_gif_morphs_between_the_ages(aged_case, tmp_path):
    import imageio.v3 as iio

    from workbench.commands.export import age_heads
    from workbench.report.export_media import write_age_video

    case, _ = aged_case
    out = write_age_video(age_heads(case), tmp_path / "ages.gif", size=(96, 96))
    frames = iio.imread(out, index=None)
    assert frames.shape[0] >= 8 and frames.shape[1:3] == (96, 96)       # GIF merges the held frames
    assert np.abs(frames[0].astype(float) - frames[-1].astype(float)).mean() > 0.5   # 25 y and 12 y differ


def test_scan_frame_export_applies_standard_to_scan(aged_case, tmp_path):
    from workbench.core.io.headfile import save_head

    case, _ = aged_case
    head = case.head.copy()
    c, s = np.cos(0.3), np.sin(0.3)
    head.standard_to_scan = np.array([[0.1 * c, 0, 0.1 * s, 5.0], [0, 0.1, 0, -2.0], [-0.1 * s, 0, 0.1 * c, 1.0],
                                      [0, 0, 0, 1]])                       # a scan in cm, turned 17°
    save_head(head, tmp_path / "h.head")
    assert main(["export", str(tmp_path / "h.head"), "--frame", "scan", "--meshes", str(tmp_path / "s.ply"),
                 "--parts", "skin", "--landmarks", str(tmp_path / "s.csv")]) == 0
    m = meshio.read(tmp_path / "s.ply")
    m4 = head.standard_to_scan
    np.testing.assert_allclose(m.points, head.skin.vertices @ m4[:3, :3].T + m4[:3, 3], atol=1e-9)
    with open(tmp_path / "s.csv", newline="") as fh:
        prn = next(r for r in csv.DictReader(fh) if r["name"] == "prn")
    want = head.landmark_positions()["prn"] @ m4[:3, :3].T + m4[:3, 3]
    np.testing.assert_allclose([float(prn[k]) for k in "xyz"], want, atol=1e-6)
