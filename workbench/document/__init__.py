"""The case document (no Qt): state, commands with undo and audit log, replay, case file, autosave, recent files."""
from workbench.document.audit import AuditEntry, AuditLog, file_sha256, head_sha256
from workbench.document.case import Case, CaseInfo, PlacedLandmark, ScanInput
from workbench.document.casefile import open_case, write_case
from workbench.document.commands import (
    AddScan,
    ApplyOutcome,
    Command,
    CommandStack,
    DeleteLandmark,
    LockLandmark,
    MoveLandmark,
    Outcome,
    PlaceLandmark,
    SetHead,
    SetLandmarks,
    SetParameter,
)
from workbench.document.events import Event, EventEmitter
from workbench.document.saving import save_case

__all__ = ["AuditEntry", "AuditLog", "file_sha256", "head_sha256", "Case", "CaseInfo", "PlacedLandmark",
           "ScanInput", "open_case", "save_case", "write_case", "AddScan", "ApplyOutcome", "Command",
           "CommandStack", "DeleteLandmark", "LockLandmark", "MoveLandmark", "Outcome", "PlaceLandmark",
           "SetHead", "SetLandmarks", "SetParameter", "Event", "EventEmitter"]
