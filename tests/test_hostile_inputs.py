"""Readers refuse what they cannot read, naming the file (issue 16 items 2 and 3): cut and miscounted ASCII
meshes, hostile glTF, overflowing coordinates, huge VTK counts, and hostile head and case zips."""
from __future__ import annotations

import base64
import io
import json
import struct
import subprocess
import sys
import warnings
import zipfile

import numpy as np
import pytest

from workbench.core.errors import HeadFileError, MeshReadError
from workbench.core.geometry.mesh import Mesh
from workbench.core.io.headfile import load_head, save_head
from workbench.core.io.meshio import read_mesh, write_mesh


@pytest.fixture(scope="module")
def skin():
    from workbench.core.reference.heads import load_reference

    return load_reference("f").skin


def _ascii(skin, file_type: str) -> bytes:
    out = skin.to_trimesh().export(file_type=file_type, **({"encoding": "ascii"} if file_type == "ply" else {}))
    return out.encode() if isinstance(out, str) else out


def _refused(path, *words, opener=read_mesh, error=MeshReadError):
    """``opener(path)`` raises ``error`` naming the file and saying each of ``words``; returns the message."""
    with pytest.raises(error) as info:
        opener(path)
    message = str(info.value)
    assert str(path) in message, message
    for w in words:
        assert w in message, message
    return message


# ---------------------------------------------------------------- ASCII PLY and OFF


@pytest.mark.parametrize("suffix", ["ply", "off"])
@pytest.mark.parametrize("keep", [0.9, 0.5])
def test_ascii_mesh_cut_anywhere_is_refused(tmp_path, skin, suffix, keep):
    data = _ascii(skin, suffix)
    path = tmp_path / f"cut.{suffix}"
    path.write_bytes(data[: int(len(data) * keep)])
    _refused(path, "lines follow", "truncated")


@pytest.mark.parametrize("suffix", ["ply", "off"])
def test_ascii_mesh_cut_mid_line_is_refused(tmp_path, skin, suffix):
    data = _ascii(skin, suffix).rstrip()
    last = data.rfind(b" ")
    path = tmp_path / f"midline.{suffix}"
    path.write_bytes(data[:last])                         # the last face line loses its last corner
    _refused(path, "faces line" if suffix == "off" else "face line", "has 3 values", "truncated")


@pytest.mark.parametrize("suffix", ["ply", "off"])
def test_header_declaring_fewer_faces_than_follow_is_refused(tmp_path, skin, suffix):
    data = _ascii(skin, suffix).decode()
    n = len(skin.faces)
    text = (data.replace(f"element face {n}", f"element face {n - 100}", 1) if suffix == "ply"
            else data.replace(f"{len(skin.vertices)} {n} 0", f"{len(skin.vertices)} {n - 100} 0", 1))
    assert text != data
    path = tmp_path / f"fewer.{suffix}"
    path.write_text(text)
    _refused(path, f"{n - 100}", f"but {len(skin.vertices) + n} lines follow")


def test_whole_ascii_meshes_still_read(tmp_path, skin):
    for suffix in ("ply", "off"):
        path = tmp_path / f"whole.{suffix}"
        path.write_bytes(_ascii(skin, suffix))
        mesh, _ = read_mesh(path)
        assert mesh.n_faces == skin.n_faces and mesh.n_vertices == skin.n_vertices


# ---------------------------------------------------------------- coordinates, STL, VTK


@pytest.mark.parametrize("suffix", ["ply", "obj", "stl"])
def test_overflowing_coordinates_are_refused_not_zero_size(tmp_path, skin, suffix):
    v = skin.vertices.copy()
    v[0] = [1e308, -1e308, 0.0] if suffix != "stl" else [3e38, -3e38, 0.0]     # STL is single precision
    path = write_mesh(Mesh(v, skin.faces), tmp_path / f"huge.{suffix}")
    message = _refused(path)
    assert "zero size" not in message and ("beyond" in message or "far from all the others" in message)


def test_bit_flipped_binary_stl_is_refused_or_read_whole(tmp_path, skin):
    path = write_mesh(skin, tmp_path / "s.stl")
    raw = path.read_bytes()
    # A flipped exponent bit of the first triangle's first x (-32 mm): x 65536 (2e6) or x 2^64 (6e20).
    for bit, words in ((0x08, "far from all the others"), (0x20, "beyond ±1e+12 file units")):
        flipped = bytearray(raw)
        flipped[84 + 12 + 3] ^= bit
        (tmp_path / "exp.stl").write_bytes(bytes(flipped))
        _refused(tmp_path / "exp.stl", words)
    count = bytearray(raw)
    count[80:84] = struct.pack("<I", 0xFFFFFFFF)         # a flipped triangle count
    (tmp_path / "count.stl").write_bytes(bytes(count))
    _refused(tmp_path / "count.stl", "declares 4294967295 triangles")
    (tmp_path / "cut.stl").write_bytes(raw[:-7])
    _refused(tmp_path / "cut.stl", "truncated")


def test_vtp_declaring_a_huge_count_is_refused_before_vtk_allocates(tmp_path, skin):
    """Today's VTK aborts the process (std::bad_alloc, exit 134); run in a child so an abort fails the test."""
    pytest.importorskip("vtkmodules")
    from vtkmodules.util.numpy_support import numpy_to_vtk, numpy_to_vtkIdTypeArray
    from vtkmodules.vtkCommonCore import vtkPoints
    from vtkmodules.vtkCommonDataModel import vtkCellArray, vtkPolyData
    from vtkmodules.vtkIOXML import vtkXMLPolyDataWriter

    poly = vtkPolyData()
    pts = vtkPoints()
    pts.SetData(numpy_to_vtk(skin.vertices))
    poly.SetPoints(pts)
    cells = vtkCellArray()
    cells.SetData(numpy_to_vtkIdTypeArray(np.arange(0, 3 * skin.n_faces + 1, 3)),
                  numpy_to_vtkIdTypeArray(skin.faces.reshape(-1).astype(np.int64)))
    poly.SetPolys(cells)
    w = vtkXMLPolyDataWriter()
    w.SetFileName(str(tmp_path / "ok.vtp"))
    w.SetInputData(poly)
    w.SetDataModeToAscii()
    w.Write()
    text = (tmp_path / "ok.vtp").read_text()
    assert f'NumberOfPoints="{skin.n_vertices}"' in text
    bad = tmp_path / "huge.vtp"
    bad.write_text(text.replace(f'NumberOfPoints="{skin.n_vertices}"', 'NumberOfPoints="999999999999"'))
    legacy = tmp_path / "huge.vtk"
    legacy.write_text("# vtk DataFile Version 3.0\nx\nASCII\nDATASET POLYDATA\nPOINTS 4000000000 float\n0 0 0\n")
    code = ("import sys\nfrom workbench.core.io.meshio import read_mesh\nfrom workbench.core.errors import "
            "MeshReadError\nfor p in sys.argv[1:]:\n    try:\n        read_mesh(p)\n    except MeshReadError as e:\n"
            "        print('refused:', e)\n")
    run = subprocess.run([sys.executable, "-c", code, str(bad), str(legacy)], capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    lines = run.stdout.strip().splitlines()
    assert len(lines) == 2, run.stdout
    assert str(bad) in lines[0] and 'NumberOfPoints="999999999999"' in lines[0]
    assert str(legacy) in lines[1] and "POINTS 4000000000" in lines[1]
    assert read_mesh(tmp_path / "ok.vtp")[0].n_faces == skin.n_faces


# ---------------------------------------------------------------- glTF


def _gltf(tmp_path, name="t.gltf", uri=None, byte_offset=0, view_offset=0):
    verts = np.array([[0, 0, 0], [0.2, 0, 0], [0, 0.2, 0]], np.float32)
    idx = np.array([0, 1, 2], np.uint32)
    blob = verts.tobytes() + idx.tobytes()
    doc = {"asset": {"version": "2.0"},
           "buffers": [{"byteLength": len(blob),
                        "uri": uri or "data:application/octet-stream;base64," + base64.b64encode(blob).decode()}],
           "bufferViews": [{"buffer": 0, "byteOffset": view_offset, "byteLength": 36},
                           {"buffer": 0, "byteOffset": 36, "byteLength": 12}],
           "accessors": [{"bufferView": 0, "byteOffset": byte_offset, "componentType": 5126, "count": 3,
                          "type": "VEC3"},
                         {"bufferView": 1, "componentType": 5125, "count": 3, "type": "SCALAR"}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}]}
    path = tmp_path / name
    path.write_text(json.dumps(doc))
    return path


def test_gltf_negative_byte_offsets_are_refused(tmp_path):
    assert read_mesh(_gltf(tmp_path))[0].n_faces == 1
    _refused(_gltf(tmp_path, "acc.gltf", byte_offset=-12), "accessor 0's byteOffset is -12")
    _refused(_gltf(tmp_path, "view.gltf", view_offset=-4), "bufferView 0's byteOffset is -4")


@pytest.mark.parametrize("uri", ["../../../../etc/passwd", "/etc/passwd", "file:///etc/passwd",
                                 "..%2F..%2F..%2Fetc%2Fpasswd", "sub/../../outside.bin"])
def test_gltf_buffer_outside_the_files_folder_is_refused(tmp_path, uri):
    folder = tmp_path / "model"
    folder.mkdir()
    (tmp_path / "outside.bin").write_bytes(b"\0" * 48)
    _refused(_gltf(folder, uri=uri), "outside the file's folder")


def test_gltf_buffer_beside_the_file_is_read(tmp_path):
    verts = np.array([[0, 0, 0], [0.2, 0, 0], [0, 0.2, 0]], np.float32)
    (tmp_path / "b.bin").write_bytes(verts.tobytes() + np.array([0, 1, 2], np.uint32).tobytes())
    assert read_mesh(_gltf(tmp_path, uri="b.bin"))[0].n_vertices == 3


def test_every_mesh_refusal_names_its_file(tmp_path):
    doc = json.loads(_gltf(tmp_path).read_text())
    doc["nodes"] = [{"mesh": 0, "children": [0]}]            # a node that is its own child
    cyc = tmp_path / "cycle.gltf"
    cyc.write_text(json.dumps(doc))
    _refused(cyc, "cycle")
    doc = json.loads(_gltf(tmp_path).read_text())
    doc["accessors"][0]["sparse"] = {}
    sparse = tmp_path / "sparse.gltf"
    sparse.write_text(json.dumps(doc))
    _refused(sparse, "sparse")
    poly = tmp_path / "two.obj"
    poly.write_text("v 0 0 0\nv 100 0 0\nv 0 100 0\nf 1 2\n")
    _refused(poly, "corners")


# ---------------------------------------------------------------- head and case files


@pytest.fixture(scope="module")
def head_file(tmp_path_factory):
    from workbench.core.reference.heads import load_reference

    return save_head(load_reference("f"), tmp_path_factory.mktemp("hostile") / "good.head")


def _patch_members(src, dst, local: dict | None = None, central: dict | None = None):
    """Overwrite header fields of every member: ``{offset: (struct format, value)}`` in local and central headers."""
    data = bytearray(src.read_bytes())
    for sig, fields in ((b"PK\x03\x04", local or {}), (b"PK\x01\x02", central or {})):
        at = data.find(sig)
        while at >= 0:
            for off, (fmt, value) in fields.items():
                struct.pack_into(fmt, data, at + off, value)
            at = data.find(sig, at + 4)
    dst.write_bytes(bytes(data))
    return dst


def _refused_head(path, *words, opener=load_head):
    return _refused(path, *words, opener=opener, error=HeadFileError)


def test_encrypted_zip_is_refused(head_file, tmp_path):
    bad = _patch_members(head_file, tmp_path / "enc.head", {6: ("<H", 0x1)}, {8: ("<H", 0x1)})
    _refused_head(bad, "encrypted")


def test_unknown_compression_method_is_refused(head_file, tmp_path):
    bad = _patch_members(head_file, tmp_path / "method.head", {8: ("<H", 99)}, {10: ("<H", 99)})
    _refused_head(bad, "compression method 99")


def _zip(path, members: dict):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")                  # zipfile warns on the duplicate name we write on purpose
        with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
            for name, data in members:
                zf.writestr(name, data)
    return path


def test_manifests_deeply_nested_list_shaped_or_with_a_lone_surrogate_are_refused(tmp_path):
    deep = '{"format": "headshop-head", "version": 1, "metadata": ' + "[" * 100_000 + "]" * 100_000 + "}"
    _refused_head(_zip(tmp_path / "deep.head", [("manifest.json", deep)]), "nested")
    middling = '{"format": "headshop-head", "version": 1, "metadata": ' + "[" * 60 + "]" * 60 + "}"
    _refused_head(_zip(tmp_path / "middle.head", [("manifest.json", middling)]), "deeper than 40")
    _refused_head(_zip(tmp_path / "list.head", [("manifest.json", '["headshop-head", 1]')]), "JSON list")
    lone = '{"format": "headshop-head", "version": 1, "metadata": {"examiner": "Dr. \\ud800"}}'
    _refused_head(_zip(tmp_path / "surrogate.head", [("manifest.json", lone)]), "lone surrogate",
                  "/metadata/examiner")


def test_two_manifests_are_refused(head_file, tmp_path):
    with zipfile.ZipFile(head_file) as zf:
        members = [(i.filename, zf.read(i.filename)) for i in zf.infolist()]
    forged = json.dumps({"format": "headshop-head", "version": 1})
    _refused_head(_zip(tmp_path / "two.head", members + [("manifest.json", forged)]), "holds manifest.json twice")


def test_zip_bombs_are_refused_before_reading(head_file, tmp_path):
    zeros = b"\0" * (4 << 20)                                   # 4 MiB that deflate to 4 KiB
    bomb = _zip(tmp_path / "ratio.head", [("manifest.json", "{}"), ("arrays/skin.vertices.npy", zeros)])
    _refused_head(bomb, "times its stored size", "zip bomb")
    # A central directory that claims 2 GiB for a member is refused before a byte is inflated.
    big = _patch_members(head_file, tmp_path / "claims.head", central={24: ("<I", 0x7FFFFFF0)})
    _refused_head(big, "would unpack to", "zip bomb")


def test_infinite_vertex_and_nan_barycentric_are_refused(head_file, tmp_path):
    import hashlib

    def rewrite(name, edit, out):
        with zipfile.ZipFile(head_file) as zf:
            members = {i.filename: zf.read(i.filename) for i in zf.infolist()}
        arr = edit(np.load(io.BytesIO(members[name])))
        buf = io.BytesIO()
        np.save(buf, arr)
        members[name] = buf.getvalue()
        manifest = json.loads(members["manifest.json"])
        manifest["sha256"][name] = hashlib.sha256(members[name]).hexdigest()
        manifest.pop("integrity")
        members["manifest.json"] = json.dumps(manifest).encode()
        return _zip(out, list(members.items()))

    def inf(v):
        v = v.copy()
        v[3, 1] = np.inf
        return v

    def nan(b):
        b = b.copy()
        b[0, 0] = np.nan
        return b

    _refused_head(rewrite("arrays/skull.vertices.npy", inf, tmp_path / "inf.head"), "skull.vertices.npy",
                  "NaN or infinite")
    _refused_head(rewrite("arrays/landmarks.skin.barycentric.npy", nan, tmp_path / "nan.head"),
                  "landmarks.skin.barycentric.npy", "NaN or infinite")


def test_case_file_fields_are_checked_against_the_schema(tmp_path, monkeypatch):
    from workbench.core.io.headfile import with_integrity
    from workbench.core.reference.heads import load_reference
    from workbench.document import Case, open_case, save_case

    monkeypatch.setenv("HEADSHOP_CONFIG_DIR", str(tmp_path / "config"))
    good = save_case(Case.from_head(load_reference("f"), "reference"), tmp_path / "good.hcase")
    with zipfile.ZipFile(good) as zf:
        members = {i.filename: zf.read(i.filename) for i in zf.infolist()}

    def forged(name, edit):
        manifest = json.loads(members["manifest.json"])
        edit(manifest["case"])
        rest = {k: v for k, v in members.items() if k != "manifest.json"}
        return _zip(tmp_path / name, [("manifest.json", json.dumps(with_integrity(manifest, rest)))]
                    + list(rest.items()))

    _refused_head(forged("long.hcase", lambda c: c["info"].update(case_number="X" * 20_000)),
                  "case.info.case_number is 20000 characters long (at most 200)", opener=open_case)
    _refused_head(forged("list.hcase", lambda c: c.update(landmark_sets=[1, 2])),
                  "case.landmark_sets is list, expected an object", opener=open_case)
    _refused_head(forged("heads.hcase", lambda c: c["heads"].update(current="../../etc/")),
                  "case.heads.current", opener=open_case)
    _refused_head(forged("age.hcase", lambda c: c.update(age=float("inf"))), "case.age", opener=open_case)


def test_a_case_that_opening_would_refuse_is_not_saved(tmp_path, monkeypatch):
    from workbench.core.reference.heads import load_reference
    from workbench.document import Case, SetParameter, save_case

    monkeypatch.setenv("HEADSHOP_CONFIG_DIR", str(tmp_path / "config"))
    case = Case.from_head(load_reference("f"), "reference")
    SetParameter("info.case_number", "X" * 20_000).do(case)
    with pytest.raises(HeadFileError, match=r"cannot save .*long.hcase: case.info.case_number is 20000 characters"):
        save_case(case, tmp_path / "long.hcase")
    assert not (tmp_path / "long.hcase").exists()
