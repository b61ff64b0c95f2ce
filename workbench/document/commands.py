"""Every edit of a case as a command object with ``do(case)`` / ``undo(case)``.

The GUI wraps each in a QUndoCommand (redo → do); the CLI and tests use the Qt-free ``CommandStack``.
Each ``do`` appends an entry to the audit log and each ``undo`` appends an ``undo`` entry naming it, so the
log keeps the whole history while ``AuditLog.effective()`` gives what is still in force.
"""
from __future__ import annotations

import copy
import hashlib
import json
from dataclasses import dataclass, field

import numpy as np

from workbench.core.errors import InputError, LandmarkError
from workbench.core.model.head import HeadModel
from workbench.document.audit import head_sha256
from workbench.document.case import DEFAULT_SET, SEXES, Case, PlacedLandmark, ScanInput


class Command:
    """Base: subclasses implement ``_apply``/``_revert`` and say what to log."""

    operation = "edit"
    event = "parameters"

    def __init__(self):
        self._entry_id: int | None = None

    @property
    def text(self) -> str:
        """Label for the undo menu."""
        return self.operation

    def parameters(self) -> dict:
        return {}

    def inputs(self) -> dict:
        return {}

    def outputs(self) -> dict:
        return {}

    def _apply(self, case: Case) -> None:
        raise NotImplementedError

    def _revert(self, case: Case) -> None:
        raise NotImplementedError

    def do(self, case: Case) -> None:
        self._apply(case)
        entry = case.audit.append(self.operation, self.parameters(), self.inputs(), self.outputs())
        self._entry_id = entry.id
        case.dirty = True
        case.events.emit(self.event, command=self.text)
        case.events.emit("audit", entry=entry.id)

    def undo(self, case: Case) -> None:
        self._revert(case)
        entry = case.audit.append("undo", {"operation": self.operation}, undoes=self._entry_id)
        case.dirty = True
        case.events.emit(self.event, command=f"undo {self.text}")
        case.events.emit("audit", entry=entry.id)


# -- landmarks ----------------------------------------------------------------------------------------
class _LandmarkCommand(Command):
    event = "landmarks"

    def __init__(self, name: str, set_name: str = DEFAULT_SET):
        super().__init__()
        self.name, self.set_name = name, set_name
        self._before: PlacedLandmark | None = None

    def _existing(self, case: Case) -> PlacedLandmark | None:
        return case.landmark_set(self.set_name).get(self.name)

    def _refuse_locked(self, case: Case, verb: str) -> None:
        lm = self._existing(case)
        if lm is not None and lm.locked:
            raise LandmarkError(f"landmark {self.name} is locked; unlock it before you {verb} it.")

    def _revert(self, case: Case) -> None:
        lms = case.landmark_set(self.set_name)
        if self._before is None:
            lms.pop(self.name, None)
        else:
            lms[self.name] = self._before.copy()

    def parameters(self) -> dict:
        return {"set": self.set_name, "name": self.name}


class PlaceLandmark(_LandmarkCommand):
    """Put a landmark at a position on the scan (replaces an unlocked one of the same name)."""

    operation = "place landmark"

    def __init__(self, name: str, position, status: str = "placed", set_name: str = DEFAULT_SET):
        super().__init__(name, set_name)
        self.landmark = PlacedLandmark(name, position, status)

    @property
    def text(self) -> str:
        return f"place {self.name}"

    def _apply(self, case: Case) -> None:
        self._refuse_locked(case, "place")
        before = self._existing(case)
        self._before = before.copy() if before else None
        case.landmark_set(self.set_name)[self.name] = self.landmark.copy()

    def parameters(self) -> dict:
        return {**super().parameters(), "position": self.landmark.position, "status": self.landmark.status}


class MoveLandmark(PlaceLandmark):
    """Drag an existing landmark; a moved landmark counts as placed by the examiner."""

    operation = "move landmark"

    @property
    def text(self) -> str:
        return f"move {self.name}"

    def _apply(self, case: Case) -> None:
        if self._existing(case) is None:
            raise LandmarkError(f"landmark {self.name} is not placed in set {self.set_name!r}; place it first.")
        self._refuse_locked(case, "move")
        super()._apply(case)


class DeleteLandmark(_LandmarkCommand):
    operation = "delete landmark"

    @property
    def text(self) -> str:
        return f"delete {self.name}"

    def _apply(self, case: Case) -> None:
        before = self._existing(case)
        if before is None:
            raise LandmarkError(f"landmark {self.name} is not placed in set {self.set_name!r}; nothing to delete.")
        self._refuse_locked(case, "delete")
        self._before = before.copy()
        del case.landmark_set(self.set_name)[self.name]


class LockLandmark(_LandmarkCommand):
    """Lock (or unlock) a landmark against accidental moves."""

    operation = "lock landmark"

    def __init__(self, name: str, locked: bool = True, set_name: str = DEFAULT_SET):
        super().__init__(name, set_name)
        self.locked = bool(locked)

    @property
    def text(self) -> str:
        return f"{'lock' if self.locked else 'unlock'} {self.name}"

    def _apply(self, case: Case) -> None:
        before = self._existing(case)
        if before is None:
            raise LandmarkError(f"landmark {self.name} is not placed in set {self.set_name!r}; place it first.")
        self._before = before.copy()
        after = before.copy()
        after.locked = self.locked
        case.landmark_set(self.set_name)[self.name] = after

    def parameters(self) -> dict:
        return {**super().parameters(), "locked": self.locked}


class SetLandmarks(Command):
    """Many landmarks at once (warp prediction, automatic initialisation, import); locked ones are kept."""

    operation = "set landmarks"
    event = "landmarks"

    def __init__(self, landmarks, set_name: str = DEFAULT_SET, source: str = "", replace: bool = False):
        super().__init__()
        items = landmarks.values() if isinstance(landmarks, dict) else landmarks
        self.landmarks = [lm.copy() for lm in items]
        self.set_name, self.source, self.replace = set_name, source, replace
        self._before: dict | None = None

    @property
    def text(self) -> str:
        return f"{self.source or 'set'} landmarks ({len(self.landmarks)})"

    def _apply(self, case: Case) -> None:
        lms = case.landmark_set(self.set_name)
        self._before = {k: v.copy() for k, v in lms.items()}
        if self.replace:
            for name in [n for n, lm in lms.items() if not lm.locked]:
                del lms[name]
        for lm in self.landmarks:
            if not (lm.name in lms and lms[lm.name].locked):
                lms[lm.name] = lm.copy()

    def _revert(self, case: Case) -> None:
        assert self._before is not None, "reverted before it was applied"
        case.landmark_sets[self.set_name] = {k: v.copy() for k, v in self._before.items()}

    def parameters(self) -> dict:
        return {"set": self.set_name, "source": self.source, "replace": self.replace,
                "landmarks": {lm.name: lm.to_json() for lm in self.landmarks}}


# -- parameters ---------------------------------------------------------------------------------------
def _check_age(value, what: str) -> float:
    try:
        age = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be a number of years, not {value!r}.") from None
    if not 0.0 <= age <= 120.0:
        raise InputError(f"{what} {age:g} is outside 0–120 years.")
    return age


def _validate(key: str, value):
    """The checked value for a settable case field; a bad value raises before anything changes."""
    if key == "sex":
        if value not in SEXES:
            raise InputError(f"sex must be 'f' or 'm', not {value!r}.")
        return value
    if key == "age":
        return None if value is None else _check_age(value, "current age")
    if key == "target_ages":
        return sorted({_check_age(v, "target age") for v in value})
    if key in ("norm_table", "reference") or key.startswith("info.") or key == "simulation.expression":
        return str(value)
    if key == "aging.puffiness":
        v = float(value)
        if not 0.0 <= v <= 0.10:
            raise InputError(f"puffiness {v:g} is outside 0–0.10 (the paper allows up to 10 %).")
        return v
    if key in ("aging.samples", "aging.seed"):
        v = int(value)
        if v < 0:
            raise InputError(f"{key.split('.')[1]} must be 0 or more, not {v}.")
        return v
    if key == "simulation.jaw":
        return float(value)
    if key == "simulation.seconds":
        v = float(value)
        if not 0.0 < v <= 600.0:
            raise InputError(f"simulated time {v:g} s is outside (0, 600] s.")
        return v
    if key == "simulation.contractions":
        return {str(k): float(v) for k, v in dict(value).items()}
    raise InputError(f"unknown case parameter {key!r}.")


def _get(case: Case, key: str):
    obj, attr = _target(case, key)
    return copy.deepcopy(getattr(obj, attr))


def _target(case: Case, key: str):
    if "." in key:
        group, attr = key.split(".", 1)
        return {"info": case.info, "aging": case.aging, "simulation": case.simulation}[group], attr
    return case, key


class SetParameter(Command):
    """Change one case field: sex, age, target_ages, norm_table, reference, info.*, aging.*, simulation.*."""

    operation = "set parameter"

    def __init__(self, key: str, value):
        super().__init__()
        self.key = key
        self.value = _validate(key, value)
        self._before = None

    @property
    def event(self) -> str:   # type: ignore[override]  # a class attribute in Command, computed from the key here
        return "info" if self.key.startswith("info.") else "parameters"

    @property
    def text(self) -> str:
        return f"set {self.key}"

    def _apply(self, case: Case) -> None:
        self._before = _get(case, self.key)
        obj, attr = _target(case, self.key)
        setattr(obj, attr, copy.deepcopy(self.value))

    def _revert(self, case: Case) -> None:
        obj, attr = _target(case, self.key)
        setattr(obj, attr, self._before)

    def parameters(self) -> dict:
        return {"key": self.key, "value": self.value}


class AddScan(Command):
    operation = "add scan"
    event = "scans"

    def __init__(self, path, unit_report: dict | None = None):
        super().__init__()
        self.scan = ScanInput.from_file(path, unit_report)

    def _apply(self, case: Case) -> None:
        case.scans.append(self.scan)

    def _revert(self, case: Case) -> None:
        case.scans.remove(self.scan)

    def parameters(self) -> dict:
        return {"path": self.scan.path, "unit_report": self.scan.unit_report}

    def inputs(self) -> dict:
        return {"scan": self.scan.sha256}


# -- heads from long operations -----------------------------------------------------------------------
@dataclass
class Outcome:
    """What a long operation (run in a worker) produced, ready to apply as a command.

    ``parameters`` must hold everything needed to run it again (workbench.document.replay);
    ``inputs`` maps roles to SHA-256 (scan file, input head, landmarks).
    """

    operation: str            # fit | age | simulate | any other name (not replayable)
    head: HeadModel
    parameters: dict = field(default_factory=dict)
    inputs: dict = field(default_factory=dict)
    metrics: dict = field(default_factory=dict)


def landmarks_sha256(landmarks: dict) -> str:
    """SHA-256 of a name -> position mapping, independent of order."""
    text = json.dumps({k: [float(x) for x in np.asarray(v).reshape(3)] for k, v in sorted(landmarks.items())})
    return hashlib.sha256(text.encode()).hexdigest()


class ApplyOutcome(Command):
    """Put the result of a fit / aging / simulation into the case.

    fit → ``case.fitted`` and the current head; age → ``case.aged[to_age]`` (and the current head when
    ``make_current``); anything else → the current head.
    """

    event = "head"

    def __init__(self, outcome: Outcome, make_current: bool | None = None):
        super().__init__()
        self.outcome = outcome
        self.make_current = outcome.operation != "age" if make_current is None else make_current
        # head, fitted, fit_metrics, aged, aging_metrics as they were before _apply
        self._before: tuple[HeadModel | None, HeadModel | None, dict, dict[float, HeadModel],
                            dict[float, dict]] | None = None
        self._out_sha = head_sha256(outcome.head)

    @property
    def operation(self) -> str:   # type: ignore[override]
        return self.outcome.operation

    @property
    def text(self) -> str:
        if self.outcome.operation == "age":
            return f"age to {float(self.outcome.parameters.get('to_age', 0)):g} years"
        return self.outcome.operation

    def _apply(self, case: Case) -> None:
        o = self.outcome
        self._before = (case.head, case.fitted, dict(case.fit_metrics), dict(case.aged), dict(case.aging_metrics))
        if o.operation == "fit":
            case.fitted, case.fit_metrics = o.head, dict(o.metrics)
        elif o.operation == "age":
            to_age = float(o.parameters["to_age"])
            case.aged[to_age] = o.head
            case.aging_metrics[to_age] = dict(o.metrics)
        if self.make_current:
            case.head = o.head

    def _revert(self, case: Case) -> None:
        assert self._before is not None, "reverted before it was applied"
        case.head, case.fitted, case.fit_metrics, case.aged, case.aging_metrics = self._before

    def parameters(self) -> dict:
        return dict(self.outcome.parameters)

    def inputs(self) -> dict:
        return dict(self.outcome.inputs)

    def outputs(self) -> dict:
        return {"head": self._out_sha}


class SetHead(ApplyOutcome):
    """Replace the current head (e.g. open another head file into the case)."""

    def __init__(self, head: HeadModel, source: str = ""):
        super().__init__(Outcome("set head", head, {"source": source}), make_current=True)


# -- a Qt-free undo stack for the CLI and tests (the GUI uses QUndoStack) ----------------------------
class CommandStack:
    def __init__(self, case: Case):
        self.case = case
        self._done: list[Command] = []
        self._undone: list[Command] = []

    def push(self, command: Command) -> Command:
        command.do(self.case)
        self._done.append(command)
        self._undone.clear()
        return command

    def undo(self) -> Command | None:
        if not self._done:
            return None
        command = self._done.pop()
        command.undo(self.case)
        self._undone.append(command)
        return command

    def redo(self) -> Command | None:
        if not self._undone:
            return None
        command = self._undone.pop()
        command.do(self.case)
        self._done.append(command)
        return command

    @property
    def can_undo(self) -> bool:
        return bool(self._done)

    @property
    def can_redo(self) -> bool:
        return bool(self._undone)
