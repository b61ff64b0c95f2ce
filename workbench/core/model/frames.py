"""The standard (anthropometric, mm) frame and a scan's own frame: one transform for every caller."""
from __future__ import annotations

import numpy as np

from workbench.core.model.parts import PARTS


def apply_similarity(matrix: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(..., 3) points moved by the 4×4 similarity ``matrix``."""
    m = np.asarray(matrix, dtype=float)
    return np.asarray(points, dtype=float) @ m[:3, :3].T + m[:3, 3]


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
