"""Audit log and replay: a logged aging re-runs to an identical result; a changed result is measured in mm."""
from __future__ import annotations

import json

import numpy as np
import pytest

from workbench.cli import main
from workbench.document import (
    ApplyOutcome,
    Case,
    CommandStack,
    Outcome,
    SetParameter,
    head_sha256,
    open_case,
    save_case,
)
from workbench.document.operations import run_age
from workbench.document.replay import replay


@pytest.fixture(scope="module")
def chain_case(tmp_path_factory):
    """Reference (25 y) aged to 12, then that head aged on to 5: a two-step chain, saved."""
    from workbench.core.reference.heads import load_reference

    case = Case.from_head(load_reference("f"), "reference")
    stack = CommandStack(case)
    stack.push(SetParameter("aging.puffiness", 0.03))
    stack.push(ApplyOutcome(run_age(case, 12.0)))
    stack.push(ApplyOutcome(run_age(case, 5.0, head=case.aged[12.0])))
    path = save_case(case, tmp_path_factory.mktemp("replay") / "chain.hcase")
    return case, path


def test_audit_entries_record_parameters_and_hashes(chain_case):
    case, _ = chain_case
    ages = [e for e in case.audit if e.operation == "age"]
    assert [e.parameters["to_age"] for e in ages] == [12.0, 5.0]
    assert ages[0].parameters["puffiness"] == 0.03 and ages[0].parameters["sex"] == "f"
    assert ages[0].inputs["head"] == head_sha256(case.head)                  # aged from the reference
    assert ages[0].inputs["norm_tables"] == ages[1].inputs["norm_tables"]    # the same tables both times
    assert ages[0].outputs["head"] == head_sha256(case.aged[12.0])
    assert ages[1].inputs["head"] == ages[0].outputs["head"]                 # the chain is visible in the log
    assert all(len(h) == 64 for e in ages for h in (*e.inputs.values(), *e.outputs.values()))


def test_replay_measures_how_far_a_changed_result_is(chain_case):
    case, path = chain_case
    tampered = open_case(path)
    head = tampered.aged[5.0]
    logged = head_sha256(head)
    v = head.skin.vertices.copy()
    v[100] += [0.0, 0.3, 0.4]                                               # one vertex 0.5 mm off
    tampered.aged[5.0] = head.with_skin_vertices(v)
    # The stored result no longer matches its logged hash: replay finds it by the log, not by the file.
    entry = [e for e in tampered.audit if e.operation == "age"][1]
    assert entry.outputs["head"] == logged
    entry.outputs["head"] = head_sha256(tampered.aged[5.0])
    report = replay(tampered)
    first, second = report.operations
    assert first.status == "identical" and second.status == "differs"
    assert second.max_distance_mm == pytest.approx(0.5, abs=1e-9) and second.worst_part == "skin"
    assert not report.identical and "0.5 mm (skin)" in report.summary()


def test_undone_operation_is_not_replayed(reference_head):
    case = Case.from_head(reference_head)
    stack = CommandStack(case)
    grown = reference_head.with_skin_vertices(reference_head.skin.vertices * 0.9)
    stack.push(ApplyOutcome(Outcome("age", grown, {"to_age": 12.0}, {"head": head_sha256(reference_head)})))
    assert [o.status for o in replay(case).operations] == ["failed"]      # its parameters are incomplete
    stack.undo()
    assert case.aged == {} and [e.operation for e in case.audit][-1] == "undo"
    assert replay(case).operations == []


def test_replay_of_a_saved_case_is_identical_cli_and_json(chain_case, tmp_path, capsys):
    _, path = chain_case
    out = tmp_path / "replay.json"
    assert main(["replay", str(path), "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["identical"] is True
    assert [(o["operation"], o["status"], o["max_distance_mm"]) for o in data["operations"]] == [
        ("age", "identical", 0.0), ("age", "identical", 0.0)]
    text = capsys.readouterr().out
    assert text.count("identical (SHA-256 matches)") == 2 and "replay: all identical" in text


def test_replay_of_a_changed_input_head_says_so(chain_case):
    case, path = chain_case
    other = open_case(path)
    entry = [e for e in other.audit if e.operation == "age"][0]
    entry.inputs["head"] = "0" * 64                                          # an input nobody has
    second = [e for e in other.audit if e.operation == "age"][1]
    second.inputs["norm_tables"] = "f" * 64                                  # as if a table file had changed
    report = replay(other)
    assert report.operations[0].status == "skipped"
    assert "not stored in the case" in report.operations[0].message
    # The second step starts from the stored 12-year head named in the log, so it still reproduces, and the
    # changed norm tables are named.
    assert report.operations[1].status == "identical"
    assert "norm tables differ" in report.operations[1].message and "norm tables differ" in report.summary()


def test_simulated_expression_replays_identically(reference_head):
    from workbench.document.operations import run_simulation

    case = Case.from_head(reference_head)
    stack = CommandStack(case)
    stack.push(SetParameter("simulation.expression", "smile"))
    stack.push(SetParameter("simulation.seconds", 0.2))
    outcome = run_simulation(case)
    moved = np.linalg.norm(outcome.head.skin.vertices - reference_head.skin.vertices, axis=1).max()
    assert moved > 0.5                                                       # the smile moved the skin
    stack.push(ApplyOutcome(outcome))
    assert case.head is outcome.head
    entry = case.audit.effective()[-1]
    assert entry.operation == "simulate" and entry.parameters["expression"] == "smile"
    report = replay(case)
    assert [(o.operation, o.status) for o in report.operations] == [("simulate", "identical")]
