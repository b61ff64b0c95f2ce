"""Every provenance field of a report is read from the head and the case themselves: the reference each head
derives from (not the one its current sex would pick) and every norm table each aging step used."""
import pytest

from workbench.core.aging import age_head
from workbench.core.reference.heads import load_reference, reference_head_path
from workbench.document.audit import file_sha256
from workbench.document.case import Case
from workbench.report.content import inputs_section


@pytest.mark.parametrize("built_from, aged_as", [("f", "m"), ("m", "f")])
def test_the_report_names_the_reference_a_head_was_made_from(built_from, aged_as):
    aged = age_head(load_reference(built_from), 8.0, sex=aged_as).head
    case = Case.from_head(aged, "aged.head")
    assert case.reference == f"reference:{aged_as}"            # what a new fit would start from ...
    rows = inputs_section(case).rows
    refs = [r for r in rows if r[0].startswith("reference head")]
    assert len(refs) == 1                                        # ... is not what this head came from
    assert refs[0][0].startswith(f"reference head reference_{built_from} ")
    path = reference_head_path(built_from)
    assert refs[0][1:] == [str(path), file_sha256(path)]
    tables = {r[0].split()[2] for r in rows if r[0].startswith("norm table")}
    history = aged.metadata["history"][-1]
    assert tables == set(history["norms"]) and len(tables) >= 2


def test_each_logged_fit_names_its_reference():
    case = Case.from_head(load_reference("m"), "reference:m")
    case.audit.append("fit", {"reference": "reference:f", "iterations": 3})
    rows = inputs_section(case).rows
    names = sorted(r[0] for r in rows if r[0].startswith("reference head"))
    assert names == ["reference head reference_f (used by fit #2)", "reference head reference_m (used by current)"]


@pytest.mark.slow
def test_a_head_aged_with_samples_carries_its_spread_into_metrics_and_report(tmp_path, capsys):
    from workbench.cli import main
    from workbench.document.casefile import load_case
    from workbench.report.content import missing_steps
    from workbench.report.pictures import report_pictures

    out, metrics = tmp_path / "a8.head", tmp_path / "a8.json"
    assert main(["age", "reference", "--to", "8", "--samples", "4", "-o", str(out), "--metrics", str(metrics)]) == 0
    assert "spread of the aged skin over the samples" in capsys.readouterr().out
    import json

    spread = json.loads(metrics.read_text())["spread_mm"]
    assert 0 < spread["median"] <= spread["p95"] <= spread["max"]
    case = load_case(out)
    assert any("keeps its uncertainty map" in line for line in missing_steps(case))
    pictures, problems = report_pictures(case, tmp_path, size=(96, 96), views=("front",))
    maps = [p for p in pictures if p.group == "uncertainty"]
    assert not problems and len(maps) == 1
    assert maps[0].scale[1] == pytest.approx(spread["max"], rel=0.25)   # the map's range is the field's
