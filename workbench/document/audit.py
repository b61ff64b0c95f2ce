"""The audit log: every operation on a case with its UTC time, parameters, SHA-256 of inputs and outputs and the
software version, append-only, so another examiner can reproduce the result (``headshop replay``)."""
from __future__ import annotations

import hashlib
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from workbench.core.model.head import PARTS, HeadModel

# Operations whose result is recomputed from the logged inputs by workbench.document.replay.
REPLAYABLE = ("fit", "age", "simulate", "surgery")


def software_version() -> str:
    from workbench import SOFTWARE_NAME, __version__

    return f"{SOFTWARE_NAME} {__version__}"


def entry_software() -> str:
    """What made an audit entry: Head Shop's version and the digest of every package version in use (the case
    keeps the versions behind each digest, Case.package_sets)."""
    from workbench.document.environment import packages_digest

    return f"{software_version()}; packages {packages_digest()}"


def packages_of(entry_software_text: str) -> str:
    """The package digest an entry's ``software`` names ('' for entries written before digests)."""
    _, _, digest = str(entry_software_text).partition("; packages ")
    return digest.strip()


def utc_now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds").replace("+00:00", "Z")


def file_sha256(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def head_sha256(head: HeadModel) -> str:
    """SHA-256 of a head's geometry: every part's vertices and faces and both landmark sets, exact float64 bytes.

    Metadata and derived fields are left out on purpose, so the hash says "same shape" and survives a save/load.
    """
    h = hashlib.sha256()
    for p in PARTS:
        mesh = head.part(p)
        h.update(p.encode())
        h.update(np.ascontiguousarray(mesh.vertices, dtype="<f8").tobytes())
        h.update(np.ascontiguousarray(mesh.faces, dtype="<i8").tobytes())
    for ls in (head.skin_landmarks, head.skull_landmarks):
        h.update("\0".join(ls.names).encode())
        h.update(np.ascontiguousarray(ls.points.triangles, dtype="<i8").tobytes())
        h.update(np.ascontiguousarray(ls.points.barycentric, dtype="<f8").tobytes())
    return h.hexdigest()


@dataclass
class AuditEntry:
    """One logged operation. ``inputs``/``outputs``: role -> SHA-256 (files, heads, landmark sets)."""

    id: int
    time: str
    operation: str
    parameters: dict = field(default_factory=dict)
    inputs: dict = field(default_factory=dict)
    outputs: dict = field(default_factory=dict)
    software: str = ""
    undoes: int | None = None           # set on an "undo" entry: the id of the entry it reverted

    @property
    def replayable(self) -> bool:
        return self.operation in REPLAYABLE

    def to_json(self) -> dict:
        return asdict(self)

    @staticmethod
    def from_json(d: dict) -> AuditEntry:
        return AuditEntry(id=int(d["id"]), time=str(d["time"]), operation=str(d["operation"]),
                          parameters=dict(d.get("parameters", {})), inputs=dict(d.get("inputs", {})),
                          outputs=dict(d.get("outputs", {})), software=str(d.get("software", "")),
                          undoes=d.get("undoes"))


class AuditLog:
    """Append-only list of AuditEntry; undo appends an ``undo`` entry instead of erasing history."""

    def __init__(self, entries: list[AuditEntry] | None = None):
        self.entries: list[AuditEntry] = list(entries or [])

    def __len__(self) -> int:
        return len(self.entries)

    def __iter__(self):
        return iter(self.entries)

    def append(self, operation: str, parameters: dict | None = None, inputs: dict | None = None,
               outputs: dict | None = None, undoes: int | None = None) -> AuditEntry:
        next_id = self.entries[-1].id + 1 if self.entries else 1
        entry = AuditEntry(next_id, utc_now(), operation, jsonable(parameters or {}), dict(inputs or {}),
                           dict(outputs or {}), entry_software(), undoes)
        self.entries.append(entry)
        return entry

    def effective(self) -> list[AuditEntry]:
        """The entries still in force: those not reverted by a later undo, without the undo entries."""
        undone = {e.undoes for e in self.entries if e.operation == "undo"}
        return [e for e in self.entries if e.operation != "undo" and e.id not in undone]

    def to_json(self) -> list:
        return [e.to_json() for e in self.entries]

    @staticmethod
    def from_json(items: list) -> AuditLog:
        return AuditLog([AuditEntry.from_json(d) for d in items])


def jsonable(value):
    """Parameters as plain JSON (numpy arrays and scalars converted, paths as strings)."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    return value
