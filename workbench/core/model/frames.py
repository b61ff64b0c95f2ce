"""The standard (anthropometric, mm) frame and a scan's own frame: one transform for every caller."""
from __future__ import annotations

import numpy as np

from workbench.core.model.parts import PARTS


def apply_similarity(matrix: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(..., 3) points moved by the 4×4 similarity ``matrix``."""
    m = np.asarray(matrix, dtype=float)
    return np.asarray(points, dtype=float) @ m[:3, :3].T + m[:3, 3]


def in_standard_frame(head) -> bool:
    """True when the head's scan frame is the standard frame itself (no scan, or a scan already standard)."""
    return bool(np.allclose(np.asarray(head.standard_to_scan, dtype=float), np.eye(4)))


def in_scan_frame(head):
    """The head in its scan's frame and units (its ``standard_to_scan``): every part and muscle fibre moved,
    ``standard_to_scan`` then the identity. A head already in that frame is returned as it is."""
    m = np.asarray(head.standard_to_scan, dtype=float)
    if np.allclose(m, np.eye(4)):
        return head
    out = head.copy()
    for part in PARTS:
        mesh = out.part(part)
        setattr(out, part, mesh.with_vertices(apply_similarity(m, mesh.vertices)))
    for muscle in out.muscles:
        if muscle.fibres.size:
            muscle.fibres = apply_similarity(m, muscle.fibres)
    out.standard_to_scan = np.eye(4)
    return out


EXPORT_FRAMES = ("scan", "standard")


def export_frame(head, frame: str = "scan") -> tuple[np.ndarray, str, float]:
    """(4×4 from the standard frame in mm to the export's coordinates, the export's unit, mm per that unit).

    ``scan``: the scan's own frame and file units, so exports overlay the scan in other tools (a head with no
    scan, such as the reference, has none: its exports stay standard); ``standard``: the anthropometric frame
    in mm. One rule for every command that exports."""
    if frame not in EXPORT_FRAMES:
        raise ValueError(f"frame must be one of {EXPORT_FRAMES}, not {frame!r}")
    scan = (head.metadata or {}).get("scan") if frame == "scan" else None
    m = np.asarray(head.standard_to_scan, dtype=float)
    if not isinstance(scan, dict) or np.allclose(m, np.eye(4)) and float(scan.get("scale_to_mm", 1.0)) == 1.0:
        return np.eye(4), "mm", 1.0
    mm_per_unit = float(scan.get("scale_to_mm", 1.0)) or 1.0
    out = m.copy()
    out[:3] /= mm_per_unit
    return out, str(scan.get("unit") or "file units"), mm_per_unit
