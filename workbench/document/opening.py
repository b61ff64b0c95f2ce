"""What File ▸ Open and `headshop gui PATH` open, as a case: the reference head, a case file, a head file or a scan."""
from __future__ import annotations

from pathlib import Path

from workbench.core.errors import HeadShopError
from workbench.document.autosave import recover as recover_autosave
from workbench.document.case import Case
from workbench.document.casefile import is_case_or_head_file, load_case, open_case
from workbench.document.operations import read_scan

# Head Shop's own files by name: a damaged one is reported as damaged, not as a mesh nobody can read.
HEAD_SHOP_SUFFIXES = (".hcase", ".head")


def is_reference(spec) -> bool:
    """``reference`` or ``reference:f|m``: the bundled head, as the README and every command accept it."""
    text = str(spec)
    return text == "reference" or text.startswith("reference:")


def open_document(spec, *, recover: bool = False) -> Case:
    """The case behind ``spec``: a new case around the bundled reference head (``reference``, ``reference:m``),
    a case file (its autosave with ``recover``), a new case around a head file, or a new case from a scan mesh.
    The scan of a case made from a scan is read; ``load_scan_mesh`` reads the scan a case file names."""
    if is_reference(spec):
        case = load_case(str(spec))
        case.dirty = False
        return case
    path = Path(spec)
    if not path.is_file():
        raise HeadShopError(f"{path}: no such file.")
    if path.suffix.lower() in HEAD_SHOP_SUFFIXES or is_case_or_head_file(path):
        return recover_autosave(path) if recover else open_case(path)
    return case_from_scan(path)


def case_from_scan(path, units: str = "auto") -> Case:
    """A new (unsaved) case from a scan mesh, with the unit the reader assumed and the scan read."""
    from workbench.core.io.meshio import read_mesh

    mesh, report = read_mesh(path, units=units)
    case = Case.from_scan(path, {"requested": units, "unit": report.unit, "scale_to_mm": report.scale_to_mm,
                                 "confidence": report.confidence, "reason": report.reason,
                                 "warning": report.warning or ""})
    case.scan_mesh = mesh
    case.dirty = True
    return case


def load_scan_mesh(case: Case) -> None:
    """Read the case's (first) scan into ``case.scan_mesh`` when it has one not read yet; raises when unreadable."""
    if case.scan is not None and case.scan_mesh is None:
        case.scan_mesh = read_scan(case.scan.path, units=str(case.scan.unit_report.get("requested", "auto")))


def opened_message(spec, case: Case) -> str:
    """The status line after opening ``spec``: whose head it is, and the unit assumed for its scan."""
    if is_reference(spec):
        return f"Reference head ({_subject(case)})"
    text = f"Opened {Path(spec).name}" + (f" ({_subject(case)})" if case.head is not None else "")
    report = case.scan.unit_report if case.scan is not None else {}
    if not report:
        return text
    # a scan named by a head file carries the fit's unit record (unit_confidence), a new case the reader's
    confidence = report.get("confidence") or report.get("unit_confidence")
    text += f" — unit {report.get('unit')} assumed" + (f" ({confidence})" if confidence else "")
    return text + (f"; {report['warning']}" if report.get("warning") else "")


def _subject(case: Case) -> str:
    sex = "female" if case.sex == "f" else "male"
    return sex if case.age is None else f"{sex}, {case.age:g} years"
