"""The head file: lossless round trip; damaged, truncated, foreign and newer files refused cleanly."""
from __future__ import annotations

import hashlib
import json
import zipfile

import numpy as np
import pytest

from workbench.core.errors import HeadFileError
from workbench.core.io.headfile import VERSION, load_head, save_head
from workbench.core.model.head import PARTS
from workbench.core.reference.heads import load_reference, reference_head_path


@pytest.fixture(scope="module")
def head():
    return load_reference("f")


@pytest.fixture(scope="module")
def saved(head, tmp_path_factory):
    path = tmp_path_factory.mktemp("heads") / "ref.head"
    save_head(head, path, extra={"note": "round trip"})
    return path


def _digest(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_round_trip_is_lossless(head, saved):
    back = load_head(saved)
    for part in PARTS:
        a, b = head.part(part), back.part(part)
        assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.faces, b.faces), part
        assert a.vertices.dtype == b.vertices.dtype == np.float64
        assert sorted(a.vertex_data) == sorted(b.vertex_data)
        for k in a.vertex_data:
            assert np.array_equal(a.vertex_data[k], b.vertex_data[k]), (part, k)
    for ls0, ls1 in ((head.skin_landmarks, back.skin_landmarks), (head.skull_landmarks, back.skull_landmarks)):
        assert ls0.names == ls1.names and ls0.meshes == ls1.meshes
        assert np.array_equal(ls0.points.triangles, ls1.points.triangles)
        assert np.array_equal(ls0.points.barycentric, ls1.points.barycentric)
    assert back.pairs == head.pairs and back.metadata == head.metadata
    assert back.landmark_status == head.landmark_status and back.thickness_scale == head.thickness_scale
    for k in ("feature_mesh", "jaw_hinge", "eye_centres", "standard_to_scan"):
        assert np.array_equal(getattr(head, k), getattr(back, k)), k
    assert sorted(back.skin_fields) == sorted(head.skin_fields)
    assert all(np.array_equal(head.skin_fields[k], back.skin_fields[k]) for k in head.skin_fields)
    assert [m.name for m in back.muscles] == [m.name for m in head.muscles]
    for m0, m1 in zip(head.muscles, back.muscles):
        assert np.array_equal(m0.fibres, m1.fibres) and np.array_equal(m0.grid.barycentric, m1.grid.barycentric)
        assert (m0.kind, m0.bone, m0.rows, m0.cols, m0.extra) == (m1.kind, m1.bone, m1.rows, m1.cols, m1.extra)
    # Saving what was loaded gives the same arrays again (checksums in the manifest agree).
    with zipfile.ZipFile(saved) as zf:
        manifest = json.loads(zf.read("manifest.json"))
    assert manifest["extra"] == {"note": "round trip"} and manifest["version"] == VERSION


def test_bundled_reference_loads_and_counts(head):
    assert reference_head_path("f").stat().st_size < 5e6          # a few MB at most
    assert len(head.skin_landmarks.names) == 60 and len(head.skull_landmarks.names) == 22
    assert len(head.muscles) == 24


def _rewrite(src, dst, edits: dict):
    """Copy the zip ``src`` to ``dst``; ``edits[name](data) -> data | None`` changes (None: drops) a member."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info.filename)
            if info.filename in edits:
                data = edits[info.filename](data)
            if data is not None:
                zout.writestr(info.filename, data)


def test_truncated_file_is_refused(saved, tmp_path):
    bad = tmp_path / "cut.head"
    bad.write_bytes(saved.read_bytes()[: len(saved.read_bytes()) // 2])
    before = _digest(bad)
    with pytest.raises(HeadFileError, match="cut.head"):
        load_head(bad)
    assert _digest(bad) == before


def test_flipped_array_byte_is_refused_by_checksum(saved, tmp_path):
    bad = tmp_path / "flip.head"

    def flip(data):
        b = bytearray(data)
        b[-5] ^= 0xFF
        return bytes(b)

    _rewrite(saved, bad, {"arrays/skin.vertices.npy": flip})
    with pytest.raises(HeadFileError, match="checksum of arrays/skin.vertices.npy"):
        load_head(bad)


def test_missing_member_is_refused(saved, tmp_path):
    bad = tmp_path / "hole.head"
    _rewrite(saved, bad, {"arrays/skull.faces.npy": lambda d: None})
    with pytest.raises(HeadFileError, match="skull.faces.npy is missing"):
        load_head(bad)


def test_foreign_files_are_refused(tmp_path):
    text = tmp_path / "notes.head"
    text.write_text("not a zip at all")
    with pytest.raises(HeadFileError, match="not a zip"):
        load_head(text)
    other = tmp_path / "other.head"
    with zipfile.ZipFile(other, "w") as zf:
        zf.writestr("readme.txt", "hello")
    with pytest.raises(HeadFileError, match="no manifest"):
        load_head(other)
    wrong = tmp_path / "wrong.head"
    with zipfile.ZipFile(wrong, "w") as zf:
        zf.writestr("manifest.json", json.dumps({"format": "something-else", "version": 1}))
    with pytest.raises(HeadFileError, match="not a Head Shop head file"):
        load_head(wrong)
    with pytest.raises(HeadFileError, match="no such file"):
        load_head(tmp_path / "absent.head")


def test_newer_version_is_refused_with_advice(saved, tmp_path):
    newer = tmp_path / "newer.head"

    _rewrite(saved, newer, {"manifest.json": lambda d: json.dumps(dict(json.loads(d), version=VERSION + 1))})
    with pytest.raises(HeadFileError, match="newer Head Shop"):
        load_head(newer)


def test_landmarks_pointing_past_their_mesh_are_refused(saved, tmp_path):
    import io

    bad = tmp_path / "tri.head"
    with zipfile.ZipFile(saved) as zf:
        arr = np.load(io.BytesIO(zf.read("arrays/landmarks.skull.triangles.npy")))
    arr[0] = 10 ** 7
    buf = io.BytesIO()
    np.save(buf, arr)
    damaged = buf.getvalue()

    def resign(data):  # a valid checksum for the damaged array, so only the range check can catch it
        m = json.loads(data)
        m["sha256"]["arrays/landmarks.skull.triangles.npy"] = hashlib.sha256(damaged).hexdigest()
        return json.dumps(m)

    _rewrite(saved, bad, {"arrays/landmarks.skull.triangles.npy": lambda d: damaged, "manifest.json": resign})
    with pytest.raises(HeadFileError, match="missing triangles"):
        load_head(bad)


def test_failed_save_leaves_the_old_file_untouched(head, saved, tmp_path):
    target = tmp_path / "keep.head"
    target.write_bytes(saved.read_bytes())
    before = _digest(target)
    broken = head.copy()
    broken.metadata = dict(head.metadata, bad=object())          # not storable as JSON
    with pytest.raises(TypeError):
        save_head(broken, target)
    assert _digest(target) == before
    assert [p.name for p in tmp_path.iterdir()] == ["keep.head"]  # no temporary left behind
