"""Honest scale (issue 15 item 4): a head whose size was estimated says so in measure, age, their JSON and the
report, and a size z-score beyond ±4 comes with a warning naming its likely causes."""
import json

from workbench.cli import main
from workbench.core.geometry.warp import SimilarityWarp
from workbench.core.io.headfile import save_head
from workbench.core.reference.heads import load_reference
from workbench.document.case import Case
from workbench.report.content import identification


def _estimated_head(tmp_path, shrink: float = 1.0):
    head = load_reference("f")
    if shrink != 1.0:
        pts = head.skin.vertices[:50]
        head = head.warped(SimilarityWarp(pts, pts * shrink))
    head.metadata = {**head.metadata, "fit": {"scale_known": False, "iterations": 3}}
    path = tmp_path / "h.head"
    save_head(head, path)
    return head, path


def test_measure_and_its_json_say_the_scale_was_estimated(tmp_path, capsys):
    _, path = _estimated_head(tmp_path)
    assert main(["measure", str(path), "--json", str(tmp_path / "m.json")]) == 0
    assert "SCALE ESTIMATED" in capsys.readouterr().err
    doc = json.loads((tmp_path / "m.json").read_text())
    assert doc["scale_estimated"] is True and all(m["scale_estimated"] for m in doc["measurements"])


def test_a_size_beyond_four_sd_is_warned_with_its_likely_causes(tmp_path, capsys):
    _, path = _estimated_head(tmp_path, shrink=0.7)
    assert main(["measure", str(path)]) == 0
    err = capsys.readouterr().err
    assert "beyond ±4 SD" in err and "the estimated scale" in err


def test_age_and_the_report_carry_the_mark(tmp_path, capsys):
    head, path = _estimated_head(tmp_path)
    assert main(["age", str(path), "--to", "20", "-o", str(tmp_path / "a.head"), "--metrics",
                 str(tmp_path / "a.json"), "--no-shape-prior"]) == 0
    assert "SCALE ESTIMATED" in capsys.readouterr().err
    assert json.loads((tmp_path / "a.json").read_text())["scale_estimated"] is True
    assert dict(identification(Case.from_head(head, str(path))))["Scale"].startswith("ESTIMATED")
    assert dict(identification(Case.from_head(load_reference("f"), "reference")))["Scale"] == "known"
