"""A replayable case from the command line: `headshop case new`, then `--case` on age, simulate and report append
their steps to the audit log, and `headshop replay` repeats them exactly."""
import pytest

from workbench.cli import main
from workbench.document.audit import file_sha256
from workbench.document.casefile import open_case


def _ops(case):
    return [e.operation for e in case.audit]


@pytest.mark.slow
def test_case_new_age_simulate_report_then_replay_is_identical(tmp_path, capsys):
    case_path = tmp_path / "subject.hcase"
    assert main(["case", "new", "reference:m", "-o", str(case_path), "--examiner", "A. Examiner",
                 "--case-number", "2026-17"]) == 0
    case = open_case(case_path)
    assert case.sex == "m" and case.info.examiner == "A. Examiner" and case.info.case_number == "2026-17"
    assert _ops(case) == ["new case", "set parameter", "set parameter"]
    # The CASE itself as HEAD: the step works on the case's own head.
    assert main(["age", str(case_path), "--to", "10", "-o", str(tmp_path / "m10.head"),
                 "--case", str(case_path)]) == 0
    assert main(["simulate", str(case_path), "--expression", "smile", "--seconds", "0.2",
                 "--case", str(case_path)]) == 0
    pdf = tmp_path / "report.pdf"
    assert main(["report", str(case_path), "-o", str(pdf), "--no-pictures", "--quiet", "--case", str(case_path)]) == 0
    case = open_case(case_path)
    assert _ops(case)[-3:] == ["age", "simulate", "report"]
    assert 10.0 in case.aged and case.aged[10.0].age == pytest.approx(10.0)
    assert case.audit.entries[-1].outputs["file"] == file_sha256(pdf)
    capsys.readouterr()
    assert main(["replay", str(case_path)]) == 0
    out = capsys.readouterr().out
    assert "age: identical" in out and "simulate: identical" in out and "all identical" in out


@pytest.mark.slow
def test_aging_another_head_into_a_case_records_which_head(tmp_path):
    case_path = tmp_path / "c.hcase"
    assert main(["case", "new", "reference", "-o", str(case_path)]) == 0
    assert main(["age", "reference:m", "--to", "20", "--sex", "m", "-o", str(tmp_path / "a.head"),
                 "--case", str(case_path)]) == 0
    case = open_case(case_path)
    ops = _ops(case)
    assert "set head" in ops and ops[-1] == "age"
    set_head = next(e for e in case.audit if e.operation == "set head")
    assert set_head.parameters["source"] == "reference:m"
    assert case.sex == "m"                                 # the --sex given became the case's, logged
    assert any(e.operation == "set parameter" and e.parameters["key"] == "sex" for e in case.audit)


def test_case_new_from_a_scan_keeps_the_unit_and_the_subject(tmp_path, capsys):
    from fitting_synth import face_scan

    from workbench.core.io.meshio import write_mesh
    from workbench.core.reference.heads import load_reference

    scan = tmp_path / "scan.ply"
    write_mesh(face_scan(load_reference("f").skin, seed=0), scan)
    case_path = tmp_path / "s.hcase"
    assert main(["case", "new", str(scan), "-o", str(case_path), "--sex", "f", "--age", "7"]) == 0
    case = open_case(case_path)
    assert case.scan.sha256 == file_sha256(scan) and case.scan.unit_report["unit"] == "mm"
    assert case.age == 7.0 and case.reference == "reference:f"
    assert main(["case", "show", str(case_path)]) == 0
    assert "set age = 7.0" in capsys.readouterr().out


def test_case_refusals_name_what_to_do(tmp_path, capsys):
    missing = tmp_path / "none.hcase"
    assert main(["age", "reference", "--to", "10", "-o", str(tmp_path / "x.head"), "--case", str(missing)]) == 1
    assert "headshop case new" in capsys.readouterr().err
    assert not (tmp_path / "x.head").exists()
    case_path = tmp_path / "c.hcase"
    assert main(["case", "new", "reference", "-o", str(case_path)]) == 0
    assert main(["case", "new", "reference", "-o", str(case_path)]) == 1
    assert "--force" in capsys.readouterr().err
    assert main(["age", "reference", "--to", "10", "-o", str(tmp_path / "x.head"), "--case", str(case_path),
                 "--table", "a.csv", "--table", "b.csv"]) == 1
    assert "one --table" in capsys.readouterr().err
    assert main(["simulate", "reference", "--dt", "0.004", "--case", str(case_path)]) == 1
    assert "--dt" in capsys.readouterr().err
    other = tmp_path / "other.hcase"
    assert main(["report", str(other), "-o", str(tmp_path / "r.pdf"), "--case", str(case_path)]) == 1
    assert "give the case as CASE" in capsys.readouterr().err
    assert _ops(open_case(case_path)) == ["new case"]      # nothing refused reached the log


@pytest.mark.slow
def test_fit_into_a_case_then_replay_is_identical(tmp_path, capsys):
    import numpy as np
    from fitting_synth import GIVEN, face_scan, smooth_warp, truth_landmarks

    from workbench.core.io.landmark_io import LandmarkFile, write_landmarks
    from workbench.core.io.meshio import write_mesh
    from workbench.core.reference.heads import load_reference

    ref = load_reference("f")
    truth, skin = truth_landmarks(ref, smooth_warp(ref, seed=4))
    scan, lm = tmp_path / "scan.ply", tmp_path / "lm.csv"
    write_mesh(face_scan(skin, seed=4), scan)
    write_landmarks(LandmarkFile(list(GIVEN), np.array([truth[n] for n in GIVEN])), lm)
    case_path = tmp_path / "c.hcase"
    assert main(["case", "new", str(scan), "-o", str(case_path)]) == 0
    assert main(["fit", str(scan), "--landmarks", str(lm), "--iterations", "1", "-o", str(tmp_path / "f.head"),
                 "--case", str(case_path), "--quiet"]) == 0
    case = open_case(case_path)
    assert _ops(case)[-2:] == ["set landmarks", "fit"] and case.fitted is not None
    assert sorted(case.landmarks) == sorted(GIVEN)
    capsys.readouterr()
    assert main(["replay", str(case_path)]) == 0
    assert "fit: identical" in capsys.readouterr().out
    # Another scan cannot be fitted into this case.
    other = tmp_path / "other.ply"
    write_mesh(face_scan(skin, seed=5), other)
    assert main(["fit", str(other), "-o", str(tmp_path / "g.head"), "--case", str(case_path), "--quiet"]) == 1
    assert "made from another scan" in capsys.readouterr().err
