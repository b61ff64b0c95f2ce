"""Change notification without Qt (napari style): the case emits events, the GUI's Qt wrappers connect to them."""
from __future__ import annotations

import logging
from dataclasses import dataclass, field

log = logging.getLogger(__name__)

# What changed; a listener usually refreshes only the views that show it.
KINDS = ("landmarks", "head", "parameters", "info", "scans", "audit", "dirty", "path", "loaded")


@dataclass(frozen=True)
class Event:
    """``kind`` (one of KINDS) and free details, e.g. ``{"set": "scan", "name": "prn"}``."""

    kind: str
    detail: dict = field(default_factory=dict)


class EventEmitter:
    """Callbacks ``fn(event)``; one failing listener is logged and never stops the others or the edit."""

    def __init__(self):
        self._listeners: list = []

    def __getstate__(self):
        """A pickled case (sent to a worker process) travels without its views' callbacks."""
        return {"_listeners": []}

    def connect(self, fn) -> None:
        if fn not in self._listeners:
            self._listeners.append(fn)

    def disconnect(self, fn) -> None:
        if fn in self._listeners:
            self._listeners.remove(fn)

    def emit(self, kind: str, **detail) -> None:
        if kind not in KINDS:
            raise ValueError(f"unknown case event kind {kind!r}; kinds are {', '.join(KINDS)}")
        event = Event(kind, detail)
        for fn in list(self._listeners):
            try:
                fn(event)
            except Exception:  # a broken view must not corrupt the document
                log.exception("case event listener %r failed on %s", fn, kind)
