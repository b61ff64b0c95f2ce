"""The case: the document of the workbench. Scans, heads, landmarks, norms, ages, settings, case info, audit log.

The case knows nothing of Qt: views observe ``case.events`` and every edit goes through a command
(workbench.document.commands) so it can be undone and is written to the audit log.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from workbench.core.errors import InputError, LandmarkError
from workbench.core.geometry.mesh import Mesh
from workbench.core.model.head import HeadModel
from workbench.document.audit import AuditLog, file_sha256
from workbench.document.events import EventEmitter

STATUSES = ("placed", "predicted", "mid-air")   # "locked" is a flag on top of any of them
SEXES = ("f", "m")
DEFAULT_SET = "scan"


@dataclass
class ScanInput:
    """A scan the case was made from: where it is, its SHA-256 and what the reader said about its units."""

    path: str
    sha256: str
    unit_report: dict = field(default_factory=dict)

    @staticmethod
    def from_file(path, unit_report: dict | None = None) -> ScanInput:
        p = Path(path)
        if not p.is_file():
            raise InputError(f"scan {p} does not exist; choose an existing mesh file.")
        return ScanInput(str(p.resolve()), file_sha256(p), dict(unit_report or {}))


@dataclass
class PlacedLandmark:
    """A landmark on the scan: position (scan frame), status placed|predicted|mid-air, and a lock against moves."""

    name: str
    position: np.ndarray
    status: str = "placed"
    locked: bool = False

    def __post_init__(self):
        self.position = np.asarray(self.position, dtype=np.float64).reshape(3)
        if self.status not in STATUSES:
            raise LandmarkError(f"landmark {self.name}: unknown status {self.status!r}; use one of "
                                f"{', '.join(STATUSES)}.")

    @property
    def state(self) -> str:
        """What a landmark list shows: placed, predicted, mid-air, or locked."""
        return "locked" if self.locked else self.status

    def copy(self) -> PlacedLandmark:
        return PlacedLandmark(self.name, self.position.copy(), self.status, self.locked)

    def to_json(self) -> dict:
        return {"name": self.name, "position": [float(x) for x in self.position], "status": self.status,
                "locked": self.locked}

    @staticmethod
    def from_json(d: dict) -> PlacedLandmark:
        return PlacedLandmark(str(d["name"]), d["position"], str(d.get("status", "placed")),
                              bool(d.get("locked", False)))


@dataclass
class CaseInfo:
    """Free-text identification entered by the examiner; printed at the top of the report."""

    case_number: str = ""
    examiner: str = ""
    date: str = ""
    notes: str = ""


@dataclass
class AgingSettings:
    puffiness: float = 0.05
    samples: int = 0
    seed: int = 0


@dataclass
class SimulationSettings:
    contractions: dict = field(default_factory=dict)   # muscle name -> contraction 0..1
    jaw: float = 0.0                                    # jaw opening (degrees)
    expression: str = ""                               # a named expression instead of the contractions
    seconds: float = 1.0                               # simulated time; the last frame is the result


class Case:
    """The document. Read its fields freely; change them through commands so undo and the audit log work."""

    def __init__(self):
        self.scans: list[ScanInput] = []
        self.scan_mesh: Mesh | None = None           # the first scan as read (scan frame, mm); not in the case file
        self.sources: list[ScanInput] = []           # other input files: head files, norm tables
        self.reference: str = "reference:f"          # the head the fit starts from
        self.head: HeadModel | None = None            # the current head (what the view shows)
        self.fitted: HeadModel | None = None          # the head fitted to the scan
        self.fit_metrics: dict = {}
        self.aged: dict[float, HeadModel] = {}        # target age -> aged head
        self.aging_metrics: dict[float, dict] = {}    # target age -> measurement table (core aging output)
        self.landmark_sets: dict[str, dict[str, PlacedLandmark]] = {DEFAULT_SET: {}}
        self.norm_table: str = ""                     # norm table id or path; "" = the default table
        self.sex: str = "f"
        self.age: float | None = None                 # current age of the subject (years)
        self.target_ages: list[float] = []
        self.aging = AgingSettings()
        self.simulation = SimulationSettings()
        self.info = CaseInfo()
        self.audit = AuditLog()
        # package digest (as audit entries name it) -> {package: version}: what made each logged step
        self.package_sets: dict[str, dict[str, str]] = {}
        self.events = EventEmitter()
        self.path: Path | None = None
        # The saved file's digest and signature as read or written (workbench/document/integrity.py); {} if none.
        self.integrity: dict = {}
        self._dirty = False

    def __getstate__(self) -> dict:
        """A case sent to a job process travels without its scan mesh: the jobs read the scan file, or are given it."""
        return {**self.__dict__, "scan_mesh": None}

    # -- construction -----------------------------------------------------------------------------
    @staticmethod
    def from_scan(path, unit_report: dict | None = None) -> Case:
        case = Case()
        case.scans.append(ScanInput.from_file(path, unit_report))
        case.audit.append("new case", {"scan": str(Path(path))}, inputs={"scan": case.scans[0].sha256})
        return case

    @staticmethod
    def from_head(head: HeadModel, source: str = "") -> Case:
        """A case around an existing head (a head file, the reference); its age and sex become the case's."""
        from workbench.document.audit import head_sha256

        case = Case()
        case.head = head
        case.sex = head.sex if head.sex in SEXES else "f"
        case.age = head.age
        case.reference = f"reference:{case.sex}"
        case.audit.append("new case", {"head": source}, inputs={"head": head_sha256(head)})
        return case

    # -- state ------------------------------------------------------------------------------------
    @property
    def dirty(self) -> bool:
        return self._dirty

    @dirty.setter
    def dirty(self, value: bool) -> None:
        if bool(value) != self._dirty:
            self._dirty = bool(value)
            self.events.emit("dirty", dirty=self._dirty)

    @property
    def landmarks(self) -> dict[str, PlacedLandmark]:
        """The landmarks placed on the (first) scan."""
        return self.landmark_sets.setdefault(DEFAULT_SET, {})

    def landmark_set(self, name: str = DEFAULT_SET) -> dict[str, PlacedLandmark]:
        return self.landmark_sets.setdefault(name, {})

    def landmark_array(self, set_name: str = DEFAULT_SET, statuses=("placed",)) -> tuple[list, np.ndarray]:
        """(names, (N,3) positions) of the landmarks of a set with one of ``statuses``."""
        items = [lm for lm in self.landmark_set(set_name).values() if lm.status in statuses]
        return [lm.name for lm in items], np.array([lm.position for lm in items]).reshape(-1, 3)

    @property
    def scan(self) -> ScanInput | None:
        return self.scans[0] if self.scans else None

    @property
    def title(self) -> str:
        name = self.path.name if self.path else "untitled"
        return f"{name}{' *' if self.dirty else ''}"

    def heads(self) -> dict[str, HeadModel]:
        """Every head the case holds, by role: current, fitted, aged/<age>."""
        out = {}
        if self.head is not None:
            out["current"] = self.head
        if self.fitted is not None:
            out["fitted"] = self.fitted
        for age, head in sorted(self.aged.items()):
            out[f"aged/{age:g}"] = head
        return out

    def settings_json(self) -> dict:
        return {"aging": asdict(self.aging), "simulation": asdict(self.simulation)}
