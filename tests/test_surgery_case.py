"""Surgery as a step of a case: `headshop surgery ... --case CASE` records the plan, `headshop replay` repeats it."""
import json
import subprocess

import pytest

from workbench.cli import main
from workbench.document.audit import head_sha256
from workbench.document.casefile import open_case


@pytest.mark.slow
def test_surgery_recorded_in_a_case_replays_identical(tmp_path, capsys):
    case_path = tmp_path / "patient.hcase"
    assert main(["case", "new", "reference", "-o", str(case_path)]) == 0
    before = open_case(case_path).head
    out = tmp_path / "operated.head"
    metrics_path = tmp_path / "m.json"
    assert main(["surgery", "reference", "--mandible-advance", "6", "--genioplasty-advance", "3", "-o", str(out),
                 "--metrics", str(metrics_path), "--case", str(case_path)]) == 0
    case = open_case(case_path)
    entry = case.audit.entries[-1]
    assert entry.operation == "surgery"
    assert entry.parameters["mandible_advance"] == 6.0 and entry.parameters["genioplasty_advance"] == 3.0
    assert entry.parameters["maxilla_advance"] == 0.0 and entry.parameters["autorotation"] is True
    assert entry.inputs["head"] == head_sha256(before)             # the reference the case was made around
    assert entry.outputs["head"] == head_sha256(case.head)         # the operated head is the current head
    # the chin came forward by about the advance, in the case's head as in the written one
    dz = case.head.skin_landmark_positions()["pg"][2] - before.skin_landmark_positions()["pg"][2]
    assert 7.0 < dz < 9.5
    assert "surgery_change_mm" in case.head.skin_fields
    assert json.loads(metrics_path.read_text())["plan"]["mandible_advance"] == 6.0
    capsys.readouterr()
    assert main(["replay", str(case_path)]) == 0
    text = capsys.readouterr().out
    assert "surgery: identical" in text and "all identical" in text

    # The report shows the step: the landmark and measurement changes, and before/after pictures.
    from workbench.report.content import gather
    from workbench.report.pdf import build_report

    landmarks, measurements = gather(case).surgery
    rows = {r[0]: r for r in landmarks.rows if r[1] == "skin"}
    assert float(rows["pg"][4]) == pytest.approx(dz, abs=0.06) and "mandible advance 6 mm" in landmarks.note
    assert float(landmarks.rows[0][5]) >= float(landmarks.rows[-1][5])           # largest move first
    changes = {r[0]: float(r[3]) for r in measurements.rows}
    assert changes and all(abs(c) >= 0.1 for c in changes.values())
    pdf = build_report(case, tmp_path / "report.pdf")
    text = subprocess.run(["pdftotext", "-layout", str(pdf), "-"], check=True, capture_output=True,
                          text=True).stdout
    assert f"Surgery #{entry.id}: landmark changes" in text and f"Surgery #{entry.id}: measurement changes" in text
    assert f"surgery #{entry.id}: before, right profile" in text
    assert f"surgery #{entry.id}: after, right profile" in text
    assert f"surgery #{entry.id}: skin change" in text


def test_surgery_into_a_missing_case_is_refused_before_any_work(tmp_path, capsys):
    out = tmp_path / "operated.head"
    assert main(["surgery", "reference", "--mandible-advance", "6", "-o", str(out),
                 "--case", str(tmp_path / "none.hcase")]) == 1
    assert "headshop case new" in capsys.readouterr().err and not out.exists()
