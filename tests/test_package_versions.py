"""Every package version is recorded (issue 17 item 1): each logged step names the package set that made it, the
case keeps the versions behind it, the report prints them, and replay says when they differ from now."""
from workbench.core.reference.heads import load_reference
from workbench.document.audit import packages_of
from workbench.document.case import Case
from workbench.document.casefile import open_case
from workbench.document.commands import CommandStack, SetParameter
from workbench.document.environment import package_versions, packages_digest, version_differences
from workbench.document.saving import save_case
from workbench.report.content import identification


def test_a_saved_case_keeps_the_versions_its_steps_were_made_with(tmp_path):
    case = Case.from_head(load_reference("f"), "reference")
    CommandStack(case).push(SetParameter("age", 30.0))
    assert all(packages_of(e.software) == packages_digest() for e in case.audit)
    back = open_case(save_case(case, tmp_path / "c.hcase"))
    assert back.package_sets == {packages_digest(): package_versions()}
    versions = package_versions()
    assert {"python", "numpy", "scipy", "open3d", "vtk", "headshop"} <= set(versions)
    rows = dict(identification(back))
    assert rows["Packages (the case's steps)"] == "the same as this report's"
    assert f"numpy {versions['numpy']}" in rows["Packages (this report)"]


def test_replay_and_report_name_the_packages_that_differ():
    from workbench.document.commands import ApplyOutcome
    from workbench.document.operations import run_age
    from workbench.document.replay import replay

    case = Case.from_head(load_reference("f"), "reference")
    CommandStack(case).push(ApplyOutcome(run_age(case, 24.0), make_current=False))
    entry = case.audit.entries[-1]
    old = {**package_versions(), "numpy": "1.0.0"}
    entry.software = f"Head Shop 0.1; packages {packages_digest(old)}"
    case.package_sets[packages_digest(old)] = old
    report = replay(case)
    note = report.operations[-1].message
    assert f"numpy 1.0.0 -> {package_versions()['numpy']}" in note
    assert version_differences(old) == [f"numpy 1.0.0 -> {package_versions()['numpy']}"]
    assert "numpy 1.0.0" in dict(identification(case))["Packages (the case's steps)"]
