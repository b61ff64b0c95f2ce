"""Mesh reading and writing: the real scans, every format on files written here, units, damaged files."""
from __future__ import annotations

import base64
import json
import struct

import numpy as np
import pytest

from workbench.core.errors import InputError, MeshReadError
from workbench.core.geometry.mesh import Mesh
from workbench.core.io.meshio import read_mesh, write_mesh
from workbench.core.io.units import judge_units, parse_units


@pytest.fixture(scope="module")
def head() -> Mesh:
    """The reference head's skin and eyes as one mesh of three components (skin, right eye, left eye)."""
    from workbench.core.reference.heads import load_reference

    ref = load_reference()
    skin, eyes = ref.part("skin"), ref.part("eyes")
    return Mesh(np.vstack([skin.vertices, eyes.vertices]), np.vstack([skin.faces, eyes.faces + skin.n_vertices]),
                "reference skin + eyes")


def count_components(mesh: Mesh) -> int:
    from workbench.commands.info import components

    return components(mesh.faces, mesh.n_vertices)


# ---------------------------------------------------------------- the real scans


@pytest.mark.parametrize("rel, unit, parts", [("rvcg/dummyhead.obj", "mm", 1), ("rvcg/humface.obj", "mm", 3)])
def test_real_obj_scans_load_raw(scans_dir, rel, unit, parts):
    path = scans_dir / rel
    mesh, report = read_mesh(path)
    lines = path.read_text().splitlines()
    # Nothing merged, nothing dropped: one vertex per 'v' line, one triangle per 'f' line.
    assert mesh.n_vertices == sum(ln.startswith("v ") for ln in lines)
    assert mesh.n_faces == sum(ln.startswith("f ") for ln in lines)
    first = [float(t) for t in next(ln for ln in lines if ln.startswith("v ")).split()[1:4]]
    np.testing.assert_allclose(mesh.vertices[0], first)
    assert report.unit == unit and report.confidence == "high" and report.warning is None
    assert count_components(mesh) == parts


def test_draco_glb_matches_the_decoded_obj(scans_dir):
    folder = scans_dir / "lee-perry-smith"
    glb, report = read_mesh(folder / "LeePerrySmith.glb")
    obj, _ = read_mesh(folder / "LeePerrySmith_decoded.obj", units=report.scale_to_mm)
    assert glb.n_vertices == obj.n_vertices == 9223 and glb.n_faces == obj.n_faces == 17684
    np.testing.assert_array_equal(glb.faces, obj.faces)
    # float32 storage and the node's 1.0000001 scale: well below a micrometre per mm.
    assert np.abs(glb.vertices - obj.vertices).max() < 1e-6 * np.ptp(obj.vertices)
    # 8.6 units fits no head unit, glTF's metres included: a loud, low-confidence guess.
    assert report.confidence == "low" and report.arbitrary
    assert "arbitrary" in report.reason and "declares m" in report.reason and report.warning
    assert report.unit == "cm" and report.extent_mm.max() == pytest.approx(85.5, abs=0.1)


# ---------------------------------------------------------------- round trips through our writers


@pytest.mark.parametrize("suffix, tol", [(".obj", 1e-7), (".ply", 0.0), (".stl", 2e-5), (".glb", 2e-5)])
def test_write_read_round_trip(tmp_path, head, suffix, tol):
    path = write_mesh(head, tmp_path / f"head{suffix}")
    back, report = read_mesh(path)
    assert report.unit == ("m" if suffix == ".glb" else "mm") and report.confidence == "high"
    assert back.n_faces == head.n_faces
    if suffix == ".stl":  # STL keeps no vertex list: vertices are rebuilt from identical corners
        np.testing.assert_allclose(back.vertices[back.faces], head.vertices[head.faces], atol=tol * 300)
        assert back.n_vertices == len(np.unique(head.vertices[np.unique(head.faces)], axis=0))
    else:
        np.testing.assert_array_equal(back.faces, head.faces)
        np.testing.assert_allclose(back.vertices, head.vertices, rtol=0, atol=tol * 300)
    assert count_components(back) == count_components(head) == 3
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # no temporary files left behind
    # Another program reads the file the same way (trimesh, its own parsers; glTF in metres).
    import trimesh

    other = trimesh.load(str(path), process=False, force="mesh")
    scale = 1000.0 if suffix == ".glb" else 1.0
    assert len(other.faces) == head.n_faces
    np.testing.assert_allclose(np.ptp(other.vertices, axis=0) * scale, head.extent(), rtol=1e-6)


def test_failed_write_leaves_nothing(tmp_path, head, monkeypatch):
    from workbench.core.io.registry import registry

    target = tmp_path / "head.obj"
    target.write_text("old content")
    writer = registry().writer_for(target)

    def broken(mesh, path):
        path.write_text("half a mesh")
        raise OSError("disk full")

    monkeypatch.setattr(writer, "func", broken)
    with pytest.raises(OSError):
        write_mesh(head, target)
    assert target.read_text() == "old content" and [p.name for p in tmp_path.iterdir()] == ["head.obj"]
    with pytest.raises(InputError, match="no writer"):
        write_mesh(head, tmp_path / "head.xyz")
    with pytest.raises(InputError, match="does not exist"):
        write_mesh(head, tmp_path / "missing" / "head.obj")


# ---------------------------------------------------------------- formats written independently here


def test_obj_polygons_negative_indices_and_colours(tmp_path):
    path = tmp_path / "quad.obj"
    path.write_text("# hand written\nmtllib x.mtl\no part\nv 0 0 0 1 0 0\nv 100 0 0 0 1 0\nv 100 150 0 0 0 1\n"
                    "v 0 150 0 1 1 1\nv 50 75 120 0 0 0\nvt 0 0\nvn 0 0 1\nusemtl skin\n"
                    "f 1/1/1 2/1/1 3/1/1 4/1/1\nf -1 -4 -3\nl 1 2\n")
    mesh, report = read_mesh(path)
    np.testing.assert_array_equal(mesh.faces, [[0, 1, 2], [0, 2, 3], [4, 1, 2]])
    np.testing.assert_array_equal(mesh.vertex_data["color"][1], [0, 1, 0])
    assert report.unit == "mm" and mesh.vertices[4, 2] == 120


def test_ascii_ply_with_mixed_polygons_and_off(tmp_path):
    ply = tmp_path / "poly.ply"
    ply.write_text("ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty float y\n"
                   "property float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n"
                   "0 0 0\n150 0 0\n150 200 0\n0 200 0\n75 100 90\n4 0 1 2 3\n3 1 4 2\n")
    mesh, _ = read_mesh(ply)
    assert mesh.n_vertices == 5 and mesh.n_faces == 3
    assert {tuple(sorted(f)) for f in mesh.faces.tolist()} == {(0, 1, 2), (0, 2, 3), (1, 2, 4)}
    off = tmp_path / "quad.off"
    off.write_text("OFF\n# comment\n5 2 0\n0 0 0\n15 0 0\n15 20 0\n0 20 0\n7.5 10 9\n4 0 1 2 3\n3 1 4 2\n")
    mesh, report = read_mesh(off)
    assert mesh.n_vertices == 5 and mesh.n_faces == 3 and report.unit == "cm"
    np.testing.assert_allclose(mesh.vertices[4], [75, 100, 90])


def test_vtk_legacy_and_xml_polydata(tmp_path, head):
    import pyvista as pv

    cells = np.hstack([np.full((head.n_faces, 1), 3), head.faces]).ravel()
    poly = pv.PolyData(head.vertices / 1000.0, cells)  # metres
    for suffix in (".vtk", ".vtp"):
        poly.save(tmp_path / f"head{suffix}")
        mesh, report = read_mesh(tmp_path / f"head{suffix}")
        assert report.unit == "m" and report.confidence == "high"
        np.testing.assert_array_equal(mesh.faces, head.faces)
        np.testing.assert_allclose(mesh.vertices, head.vertices, atol=1e-9)
    quads = pv.PolyData(np.array([[0, 0, 0], [150, 0, 0], [150, 200, 0], [0, 200, 0.0]]), [4, 0, 1, 2, 3])
    quads.save(tmp_path / "quad.vtp")
    assert read_mesh(tmp_path / "quad.vtp")[0].n_faces == 2


def _glb(doc: dict, binary: bytes) -> bytes:
    js = json.dumps(doc).encode()
    js += b" " * (-len(js) % 4)
    binary += b"\0" * (-len(binary) % 4)
    body = struct.pack("<II", len(js), 0x4E4F534A) + js + struct.pack("<II", len(binary), 0x004E4942) + binary
    return struct.pack("<III", 0x46546C67, 2, 12 + len(body)) + body


def test_draco_glb_written_here_and_gltf_with_node_transform(tmp_path, head):
    import DracoPy

    blob = DracoPy.encode(head.vertices.astype(np.float32) / 1000.0, head.faces.astype(np.uint32),
                          quantization_bits=0)
    doc = {"asset": {"version": "2.0"}, "buffers": [{"byteLength": len(blob)}],
           "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": len(blob)}],
           "accessors": [{"componentType": 5125, "count": 3 * head.n_faces, "type": "SCALAR"},
                         {"componentType": 5126, "count": head.n_vertices, "type": "VEC3"}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 1}, "indices": 0, "mode": 4, "extensions": {
               "KHR_draco_mesh_compression": {"bufferView": 0, "attributes": {"POSITION": 0}}}}]}],
           "nodes": [{"mesh": 0}], "scenes": [{"nodes": [0]}], "scene": 0,
           "extensionsRequired": ["KHR_draco_mesh_compression"]}
    (tmp_path / "d.glb").write_bytes(_glb(doc, blob))
    mesh, report = read_mesh(tmp_path / "d.glb")
    assert report.unit == "m" and mesh.n_faces == head.n_faces and mesh.n_vertices == head.n_vertices
    # Draco reorders vertices: map each decoded vertex to its original and compare the triangle sets.
    from scipy.spatial import cKDTree

    dist, orig = cKDTree(head.vertices).query(mesh.vertices)
    assert dist.max() < 1e-3
    assert {tuple(sorted(f)) for f in orig[mesh.faces].tolist()} == {tuple(sorted(f)) for f in head.faces.tolist()}

    # Plain .gltf with a data: URI, interleaved-free accessors and a translated, scaled child node.
    verts = np.array([[0, 0, 0], [0.15, 0, 0], [0, 0.2, 0], [0, 0, 0.18]], dtype=np.float32)
    idx = np.array([0, 1, 2, 0, 2, 3], dtype=np.uint16)
    raw = verts.tobytes() + idx.tobytes()
    gltf = {"asset": {"version": "2.0"},
            "buffers": [{"byteLength": len(raw),
                         "uri": "data:application/octet-stream;base64," + base64.b64encode(raw).decode()}],
            "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 48},
                            {"buffer": 0, "byteOffset": 48, "byteLength": 12}],
            "accessors": [{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3"},
                          {"bufferView": 1, "componentType": 5123, "count": 6, "type": "SCALAR"}],
            "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
            "nodes": [{"children": [1], "translation": [1.0, 0, 0]}, {"mesh": 0, "scale": [2, 2, 2]}],
            "scenes": [{"nodes": [0]}]}
    (tmp_path / "t.gltf").write_text(json.dumps(gltf))
    mesh, report = read_mesh(tmp_path / "t.gltf")
    np.testing.assert_allclose(mesh.vertices, (verts * 2 + [1.0, 0, 0]) * 1000, atol=1e-3)
    np.testing.assert_array_equal(mesh.faces, [[0, 1, 2], [0, 2, 3]])


# ---------------------------------------------------------------- damaged, empty, wrong files


def _truncated(tmp_path, head, suffix, keep=0.6):
    path = write_mesh(head, tmp_path / f"full{suffix}")
    data = path.read_bytes()
    cut = tmp_path / f"cut{suffix}"
    cut.write_bytes(data[: int(len(data) * keep)])
    return cut


@pytest.mark.parametrize("case", ["empty.obj", "empty.ply", "empty.stl", "empty.off", "empty.glb", "empty.vtk",
                                  "empty.vtp", "noise.glb", "noise.ply", "noise.vtp", "cut.glb", "cut.ply",
                                  "cut.stl", "nan.obj", "points.obj", "points.ply", "index.obj", "lines.gltf",
                                  "unknown.xyz"])
def test_damaged_files_give_a_clear_mesh_read_error(tmp_path, head, case):
    rng = np.random.default_rng(0)
    stem, suffix = case.split(".")
    if stem == "empty":
        path = tmp_path / case
        path.write_bytes(b"")
    elif stem == "noise":
        path = tmp_path / case
        path.write_bytes(rng.integers(0, 256, 4096, dtype=np.uint8).tobytes())
    elif stem == "cut":
        path = _truncated(tmp_path, head, "." + suffix)
    else:
        path = tmp_path / case
        path.write_text({
            "nan.obj": "v 0 0 0\nv 100 0 0\nv 0 nan 0\nf 1 2 3\n",
            "points.obj": "v 0 0 0\nv 100 0 0\nv 0 100 0\n",
            "points.ply": "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                          "property float z\nend_header\n0 0 0\n100 0 0\n0 100 0\n",
            "index.obj": "v 0 0 0\nv 100 0 0\nv 0 100 0\nf 1 2 7\n",
            "lines.gltf": json.dumps({"asset": {"version": "2.0"}, "meshes": [{"primitives": [
                {"attributes": {"POSITION": 0}, "mode": 1}]}]}),
            "unknown.xyz": "1 2 3\n",
        }[case])
    with pytest.raises(MeshReadError) as info:
        read_mesh(path)
    message = str(info.value)
    assert len(message) > 30 and "Traceback" not in message
    if case.startswith(("points", "lines")):
        assert "triangle" in message
    if case == "unknown.xyz":
        assert "supported suffixes" in message and ".obj" in message


def test_missing_file(tmp_path):
    with pytest.raises(MeshReadError, match="does not exist"):
        read_mesh(tmp_path / "nothing.obj")


# ---------------------------------------------------------------- units


@pytest.mark.parametrize("unit, factor", [("mm", 1.0), ("cm", 10.0), ("dm", 100.0), ("m", 1000.0)])
@pytest.mark.parametrize("head_mm", [[150.0, 230.0, 195.0], [140.0, 180.0, 120.0], [450.0, 300.0, 260.0]])
def test_units_are_judged_from_head_size(unit, factor, head_mm):
    report = judge_units(np.array(head_mm) / factor)
    assert report.unit == unit and report.scale_to_mm == factor
    assert report.extent_mm.max() == pytest.approx(max(head_mm))
    assert report.confidence in ("high", "medium")
    assert (report.confidence == "medium") == (report.warning is not None)


def test_arbitrary_scale_is_flagged_and_overrides_are_checked():
    report = judge_units([8.55, 7.95, 5.18])
    assert report.confidence == "low" and "arbitrary" in report.warning and report.unit == "cm"
    report = judge_units([0.7, 0.6, 0.5])  # 700 mm as m (too big), 70 mm as dm (too small): m is nearer
    assert report.confidence == "low" and report.unit == "m"
    given = judge_units([150, 230, 195], units="cm")
    assert given.confidence == "given" and given.scale_to_mm == 10 and "not the size of a head" in given.warning
    assert judge_units([5.9, 9.1, 7.7], units="in").extent_mm.max() == pytest.approx(231.14)
    assert judge_units([0.15, 0.23, 0.19], units=1000).unit == "m"
    assert parse_units("auto") is None and parse_units("2.5") == ("×2.5 mm", 2.5)
    for bad in ("furlong", "-1", 0, float("nan")):
        with pytest.raises(InputError, match="unit"):
            parse_units(bad)
    # A declared unit is trusted only when it gives a head size.
    assert judge_units([0.15, 0.23, 0.19], declared="m").confidence == "high"
    assert judge_units([150, 230, 190], declared="m").unit == "mm"


def test_info_command_reports_counts_components_and_unit(tmp_path, head, capsys):
    from workbench.cli import main

    path = write_mesh(head, tmp_path / "head.ply")
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert f"vertices:   {head.n_vertices}" in out and f"triangles:  {head.n_faces}" in out
    assert f"components: {count_components(head)}" in out and "unit:       mm" in out
    assert main(["info", str(tmp_path / "nothing.obj")]) == 1
    assert "does not exist" in capsys.readouterr().err


def test_info_command_on_the_arbitrary_scale_scan(scans_dir, capsys):
    from workbench.cli import main

    assert main(["info", str(scans_dir / "lee-perry-smith" / "LeePerrySmith.glb"), "--json"]) == 0
    captured = capsys.readouterr()
    facts = json.loads(captured.out)
    assert facts["components"] == 11 and facts["confidence"] == "low" and "arbitrary" in captured.err
