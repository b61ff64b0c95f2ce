"""Surgery as a step of a case: `headshop surgery ... --case CASE` records the plan, `headshop replay` repeats it."""
import json
import subprocess

import numpy as np
import pytest
from PIL import Image

from workbench.cli import main
from workbench.document.audit import head_sha256
from workbench.document.casefile import open_case
from workbench.render.profile_overlay import AFTER_RGB, BEFORE_RGB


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

    landmarks, measurements, ratios = gather(case).surgery
    rows = {r[0]: r for r in landmarks.rows if r[1] == "skin"}
    assert float(rows["pg"][4]) == pytest.approx(dz, abs=0.06) and "mandible advance 6 mm" in landmarks.note
    assert float(landmarks.rows[0][5]) >= float(landmarks.rows[-1][5])           # largest move first
    changes = {r[0]: float(r[3]) for r in measurements.rows}
    assert changes and all(abs(c) >= 0.1 for c in changes.values())
    # the soft-to-hard ratios beside the literature's, recomputed from the heads and the logged plan
    assert [(r[0], r[1]) for r in ratios.rows] == [("mandible advance", "pg/pogonion"),
                                                   ("mandible advance", "sl/supramentale"),
                                                   ("genioplasty advance", "pg/pogonion")]
    hard = case.head.skull_landmark_positions()["pogonion"][2] - before.skull_landmark_positions()["pogonion"][2]
    assert 8.5 < hard <= 9.0 + 1e-9                                   # body 6 + chin 3 at the chin cut's edge
    assert float(ratios.rows[0][2]) == pytest.approx(dz, abs=0.01) and float(ratios.rows[0][3]) == pytest.approx(
        hard, abs=0.01)
    assert float(ratios.rows[0][4]) == pytest.approx(dz / hard, abs=0.01)
    pdf = build_report(case, tmp_path / "report.pdf")
    text = subprocess.run(["pdftotext", "-layout", str(pdf), "-"], check=True, capture_output=True,
                          text=True).stdout
    assert f"Surgery #{entry.id}: landmark changes" in text and f"Surgery #{entry.id}: measurement changes" in text
    assert f"Surgery #{entry.id}: soft-to-hard ratios" in text
    assert f"surgery #{entry.id}: before, right profile" in text
    assert f"surgery #{entry.id}: after, right profile" in text
    assert f"surgery #{entry.id}: skin change" in text
    assert f"surgery #{entry.id}: midsagittal outlines, before grey, after red" in " ".join(text.split())
    assert f"soft chin at pg {dz:+.1f} mm (+ forward)" in " ".join(text.split())
    # The outlines picture is in the PDF: grey and red lines on white, the red chin in front of the grey one.
    subprocess.run(["pdfimages", "-png", str(pdf), str(tmp_path / "im")], check=True)
    outlines = [a for a in (np.asarray(Image.open(p).convert("RGB")) for p in sorted(tmp_path.glob("im-*.png")))
                if np.all(a == AFTER_RGB, axis=2).sum() > 500]
    assert len(outlines) == 1
    image = outlines[0]
    red, grey = np.all(image == AFTER_RGB, axis=2), np.all(image == BEFORE_RGB, axis=2)
    assert grey.sum() > 100 and (image == 255).all(axis=2).mean() > 0.9
    # lips and chin: from a little under the nose tip (the grey outline's rightmost point) to 85 % (the legend below)
    body = np.flatnonzero(grey[: image.shape[0] * 85 // 100].any(axis=1))
    tip = body[np.argmax([np.flatnonzero(grey[r]).max() for r in body])]
    lower = slice(tip + image.shape[0] * 5 // 100, image.shape[0] * 85 // 100)
    assert np.flatnonzero(red[lower].any(axis=0)).max() > np.flatnonzero(grey[lower].any(axis=0)).max()
    # The command writes it too (the PDF and the case in one output set; the change map drawn inside the set).
    assert main(["report", str(case_path), "-o", str(tmp_path / "cli.pdf")]) == 0
    text = subprocess.run(["pdftotext", str(tmp_path / "cli.pdf"), "-"], check=True, capture_output=True,
                          text=True).stdout
    assert f"surgery #{entry.id}: skin change" in text and "midsagittal outlines" in text


def test_surgery_into_a_missing_case_is_refused_before_any_work(tmp_path, capsys):
    out = tmp_path / "operated.head"
    assert main(["surgery", "reference", "--mandible-advance", "6", "-o", str(out),
                 "--case", str(tmp_path / "none.hcase")]) == 1
    assert "headshop case new" in capsys.readouterr().err and not out.exists()
