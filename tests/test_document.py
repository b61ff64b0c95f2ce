"""The case document: commands with undo/redo and audit log, events, case file round trip, refusals, autosave."""
from __future__ import annotations

import zipfile

import numpy as np
import pytest

from workbench.core.errors import HeadFileError, InputError, LandmarkError
from workbench.core.io.headfile import load_head, save_head
from workbench.document import (
    ApplyOutcome,
    Case,
    CommandStack,
    DeleteLandmark,
    LockLandmark,
    MoveLandmark,
    Outcome,
    PlacedLandmark,
    PlaceLandmark,
    SetLandmarks,
    SetParameter,
    head_sha256,
    open_case,
    save_case,
)
from workbench.document import autosave as autosave_mod
from workbench.document.recent import add_recent, recent_files


@pytest.fixture(autouse=True)
def _config(tmp_path, monkeypatch):
    monkeypatch.setenv("HEADSHOP_CONFIG_DIR", str(tmp_path / "config"))


def _grown(head, scale: float):
    """The head with its skin scaled about the centroid: a stand-in for an aged head with known geometry."""
    v = head.skin.vertices
    c = v.mean(axis=0)
    return head.with_skin_vertices(c + (v - c) * scale)


def _full_case(reference_head) -> Case:
    case = Case.from_head(reference_head, "reference")
    stack = CommandStack(case)
    stack.push(PlaceLandmark("prn", [1.0, 2.0, 3.0]))
    stack.push(PlaceLandmark("n", [4.0, 5.0, 6.0], status="mid-air"))
    stack.push(LockLandmark("n"))
    stack.push(SetParameter("age", 7))
    stack.push(SetParameter("target_ages", [12, 5, 12]))
    stack.push(SetParameter("aging.puffiness", 0.05))
    stack.push(SetParameter("info.case_number", "2026-0042"))
    stack.push(SetParameter("info.notes", "Zoë: scan taken 2016; left ear occluded"))
    stack.push(ApplyOutcome(Outcome("age", _grown(reference_head, 1.1), {"to_age": 12.0, "from_age": 7.0},
                                    {"head": head_sha256(reference_head)}, {"measurements": [{"id": "n-gn"}]})))
    return case


def test_commands_undo_redo_restore_every_state_and_log_each_step(reference_head):
    case = Case.from_head(reference_head, "reference")
    stack = CommandStack(case)
    seen = []
    case.events.connect(lambda e: seen.append(e.kind))
    stack.push(PlaceLandmark("prn", [1, 2, 3]))
    stack.push(MoveLandmark("prn", [1, 2, 9]))
    assert case.landmarks["prn"].position.tolist() == [1, 2, 9]
    stack.push(LockLandmark("prn"))
    assert case.landmarks["prn"].state == "locked"
    with pytest.raises(LandmarkError, match="locked"):
        MoveLandmark("prn", [0, 0, 0]).do(case)
    with pytest.raises(LandmarkError, match="locked"):
        DeleteLandmark("prn").do(case)
    assert case.landmarks["prn"].position.tolist() == [1, 2, 9]   # the refused move changed nothing
    stack.undo()                                                     # unlock
    stack.push(DeleteLandmark("prn"))
    assert "prn" not in case.landmarks
    stack.undo()
    assert case.landmarks["prn"].position.tolist() == [1, 2, 9] and not case.landmarks["prn"].locked
    stack.undo()                                                     # move
    assert case.landmarks["prn"].position.tolist() == [1, 2, 3]
    stack.undo()                                                     # place
    assert case.landmarks == {}
    stack.redo()
    assert case.landmarks["prn"].position.tolist() == [1, 2, 3]
    assert "landmarks" in seen and "audit" in seen and case.dirty
    ops = [e.operation for e in case.audit]
    assert ops[0] == "new case" and ops.count("undo") == 4
    assert [e.operation for e in case.audit.effective()] == ["new case", "place landmark"]
    assert all(e.software.startswith("Head Shop ") and e.time.endswith("Z") for e in case.audit)


def test_set_landmarks_keeps_locked_ones_and_undoes_in_one_step(reference_head):
    case = Case.from_head(reference_head)
    stack = CommandStack(case)
    stack.push(PlaceLandmark("prn", [1, 1, 1]))
    stack.push(LockLandmark("prn"))
    stack.push(SetLandmarks([PlacedLandmark("prn", [9, 9, 9], "predicted"),
                             PlacedLandmark("sn", [2, 2, 2], "predicted")], source="predict", replace=True))
    assert case.landmarks["prn"].position.tolist() == [1, 1, 1]
    assert case.landmarks["sn"].state == "predicted"
    names, pts = case.landmark_array(statuses=("predicted",))
    assert names == ["sn"] and pts.tolist() == [[2, 2, 2]]
    stack.undo()
    assert list(case.landmarks) == ["prn"]


def test_bad_parameters_are_refused_before_anything_changes(reference_head):
    case = Case.from_head(reference_head)
    n = len(case.audit)
    for key, value in (("sex", "x"), ("age", -3), ("target_ages", [5, 300]), ("aging.puffiness", 0.5),
                       ("aging.samples", -1), ("colour", 1)):
        with pytest.raises(InputError):
            SetParameter(key, value)
    assert len(case.audit) == n and case.sex == "f"


def test_failing_listener_does_not_stop_the_edit(reference_head):
    case = Case.from_head(reference_head)
    got = []
    case.events.connect(lambda e: 1 / 0)
    case.events.connect(got.append)
    PlaceLandmark("prn", [0, 0, 1]).do(case)
    assert "prn" in case.landmarks and any(e.kind == "landmarks" for e in got)


def test_case_round_trip_keeps_every_field_and_head(reference_head, tmp_path):
    case = _full_case(reference_head)
    path = save_case(case, tmp_path / "a.hcase")
    assert not case.dirty and case.path == path
    back = open_case(path)
    assert not back.dirty and back.path == path
    assert head_sha256(back.head) == head_sha256(case.head)
    assert list(back.aged) == [12.0] and head_sha256(back.aged[12.0]) == head_sha256(case.aged[12.0])
    np.testing.assert_array_equal(back.aged[12.0].skin.vertices, case.aged[12.0].skin.vertices)
    assert back.landmarks["n"].to_json() == case.landmarks["n"].to_json() == {
        "name": "n", "position": [4.0, 5.0, 6.0], "status": "mid-air", "locked": True}
    assert (back.age, back.target_ages, back.aging.puffiness) == (7.0, [5.0, 12.0], 0.05)
    assert back.info.notes == "Zoë: scan taken 2016; left ear occluded"
    assert back.aging_metrics[12.0] == {"measurements": [{"id": "n-gn"}]}
    assert [e.to_json() for e in back.audit] == [e.to_json() for e in case.audit]
    # The case file is a head file: any headshop command reading heads reads its current head.
    assert head_sha256(load_head(path)) == head_sha256(case.head)
    assert path in recent_files()


def test_a_head_used_in_two_roles_is_stored_once(reference_head, tmp_path):
    case = Case.from_head(reference_head)
    ApplyOutcome(Outcome("fit", reference_head, {})).do(case)      # fitted is also the current head
    path = save_case(case, tmp_path / "f.hcase")
    names = zipfile.ZipFile(path).namelist()
    assert not any(n.startswith("heads/") for n in names)
    back = open_case(path)
    assert back.fitted is back.head


def test_head_file_opens_as_untitled_case(reference_head, tmp_path):
    head = _grown(reference_head, 0.9)
    head.metadata["age"] = 12.0
    save_head(head, tmp_path / "h.head")
    case = open_case(tmp_path / "h.head")
    assert case.path is None and case.age == 12.0 and head_sha256(case.head) == head_sha256(head)
    assert case.sources[0].path.endswith("h.head") and len(case.sources[0].sha256) == 64
    with pytest.raises(HeadFileError, match="Save As"):
        save_case(case)


def _corrupt(path, tmp_path, how):
    raw = path.read_bytes()
    if how == "truncated":
        return raw[: len(raw) // 2]
    out = tmp_path / "tmp.zip"
    with zipfile.ZipFile(path) as src, zipfile.ZipFile(out, "w") as dst:
        for info in src.infolist():
            data = src.read(info.filename)
            if how == "newer" and info.filename == "manifest.json":
                data = data.replace(b'"version": 1', b'"version": 99', 1)
            if how == "bitflip" and info.filename == "arrays/skin.vertices.npy":
                data = data[:-1] + bytes([data[-1] ^ 0xFF])
            dst.writestr(info, data)
    return out.read_bytes()


@pytest.mark.parametrize("how, message", [("truncated", "not a zip|damaged"), ("newer", "newer Head Shop"),
                                          ("bitflip", "checksum")])
def test_damaged_or_newer_case_is_refused_and_left_untouched(reference_head, tmp_path, how, message):
    good = save_case(_full_case(reference_head), tmp_path / "good.hcase")
    bad = tmp_path / "bad.hcase"
    bad.write_bytes(_corrupt(good, tmp_path, how))
    before = bad.read_bytes()
    with pytest.raises(HeadFileError, match=message):
        open_case(bad)
    assert bad.read_bytes() == before
    assert not autosave_mod.autosave_path(bad).exists()


def test_interrupted_save_leaves_the_old_file_and_no_temporary(reference_head, tmp_path, monkeypatch):
    case = _full_case(reference_head)
    path = save_case(case, tmp_path / "a.hcase")
    before = path.read_bytes()
    PlaceLandmark("sn", [0, 0, 0]).do(case)
    calls = {"n": 0}
    real = zipfile.ZipFile.writestr

    def failing(self, *a, **k):
        calls["n"] += 1
        if calls["n"] == 5:
            raise OSError(28, "No space left on device")
        return real(self, *a, **k)

    monkeypatch.setattr(zipfile.ZipFile, "writestr", failing)
    with pytest.raises(OSError, match="No space"):
        save_case(case)
    assert path.read_bytes() == before and case.dirty
    assert sorted(p.name for p in tmp_path.iterdir() if p.is_file()) == ["a.hcase"]


def test_unwritable_folder_gives_a_clear_error(reference_head, tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        save_case(Case.from_head(reference_head), tmp_path / "missing" / "a.hcase")


def test_autosave_is_recovered_and_removed_by_save(reference_head, tmp_path):
    case = _full_case(reference_head)
    path = save_case(case, tmp_path / "a.hcase")
    assert autosave_mod.autosave(case) is None              # clean: nothing to autosave
    PlaceLandmark("sn", [7, 7, 7]).do(case)
    side = autosave_mod.autosave(case)
    assert side == tmp_path / "a.hcase.autosave" and case.dirty and case.path == path
    assert autosave_mod.find_recovery(path) == side
    rec = autosave_mod.recover(path)
    assert rec.path == path and rec.dirty and rec.landmarks["sn"].position.tolist() == [7, 7, 7]
    assert "sn" not in open_case(path).landmarks              # the case file itself was not touched
    save_case(rec)
    assert not side.exists() and autosave_mod.find_recovery(path) is None


def test_untitled_autosave_lands_in_config_folder(reference_head, tmp_path):
    case = Case.from_head(reference_head)
    PlaceLandmark("prn", [1, 1, 1]).do(case)
    side = autosave_mod.autosave(case)
    assert side.parent == tmp_path / "config" / "autosave"
    rec = autosave_mod.recover(side)
    assert rec.path is None and "prn" in rec.landmarks
    save_case(rec, tmp_path / "named.hcase")
    assert not side.exists()


def test_recent_files_most_recent_first_without_duplicates(tmp_path):
    files = [tmp_path / f"c{i}.hcase" for i in range(12)]
    for f in files:
        f.write_bytes(b"x")
        add_recent(f)
    add_recent(files[3])
    got = recent_files()
    assert got[0] == files[3].resolve() and len(got) == 10 and len(set(got)) == 10
    files[11].unlink()
    assert files[11].resolve() not in recent_files()


def test_case_from_a_scan_round_trips_before_any_head(reference_head, tmp_path):
    from workbench.core.io.meshio import write_mesh
    from workbench.document.audit import file_sha256

    scan = write_mesh(reference_head.skin, tmp_path / "scan.ply")
    case = Case.from_scan(scan, {"unit": "mm", "confidence": "high"})
    PlaceLandmark("prn", [0.5, -20.0, 100.0]).do(case)
    back = open_case(save_case(case, tmp_path / "s.hcase"))
    assert back.head is None and back.fitted is None
    assert back.scan.sha256 == file_sha256(scan) and back.scan.unit_report == {"unit": "mm", "confidence": "high"}
    assert back.landmarks["prn"].position.tolist() == [0.5, -20.0, 100.0]
    assert back.audit.entries[0].inputs == {"scan": file_sha256(scan)}


def test_head_file_from_headshop_fit_opens_with_its_fit_and_scan(reference_head, tmp_path):
    from workbench.core.io.meshio import write_mesh
    from workbench.document.audit import file_sha256

    write_mesh(reference_head.skin, tmp_path / "scan.ply")
    head = reference_head
    # The metadata `headshop fit` writes (workbench/commands/fit.py): its figures and the scan's name.
    head.metadata.update({"fit": {"iterations": 3, "median_mm": 0.42, "p95_mm": 1.7},
                          "scan": {"file": "scan.ply", "unit": "mm", "unit_confidence": "high"},
                          "history": [{"operation": "age", "from": 25.0, "to": 12.0, "sex": "f"}]})
    save_head(head, tmp_path / "fitted.head")
    case = open_case(tmp_path / "fitted.head")
    assert case.fitted is case.head and case.fit_metrics == {"iterations": 3, "median_mm": 0.42, "p95_mm": 1.7}
    assert case.scan.path == str((tmp_path / "scan.ply").resolve())
    assert case.scan.sha256 == file_sha256(tmp_path / "scan.ply") and case.scan.unit_report["unit"] == "mm"
    recorded = [e for e in case.audit if e.operation == "age (recorded in the head file)"]
    assert recorded and recorded[0].parameters == {"from": 25.0, "to": 12.0, "sex": "f"}
    assert not recorded[0].replayable
