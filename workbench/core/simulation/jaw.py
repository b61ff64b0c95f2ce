"""The mandible's rotation about the axis through both condyles (jaw opening in degrees)."""
from __future__ import annotations

import numpy as np

from ..errors import InputError

MAX_OPENING = 40.0     # degrees: normal maximal mouth opening is about 40-50 mm at the incisors (~30-35°)


def hinge_axis(jaw_hinge: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(point, unit axis) of the hinge: right condyle → left condyle, so a positive angle opens the mouth."""
    hinge = np.asarray(jaw_hinge, dtype=float)
    if hinge.shape != (2, 3) or not np.isfinite(hinge).all():
        raise InputError(f"the head's jaw hinge has shape {hinge.shape}; two condyle centres (2, 3) are needed.")
    axis = hinge[1] - hinge[0]
    length = np.linalg.norm(axis)
    if length < 1e-6:
        raise InputError("the head's two jaw condyles coincide, so the mandible has no hinge axis.")
    return hinge.mean(0), axis / length


def jaw_rotation(jaw_hinge: np.ndarray, degrees: float) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) with x' = R x + t rotating points rigidly with the mandible opened by ``degrees``."""
    degrees = float(degrees)
    if not np.isfinite(degrees) or degrees < -5.0 or degrees > MAX_OPENING:
        raise InputError(f"jaw opening {degrees}° is outside [-5, {MAX_OPENING}] degrees.")
    centre, axis = hinge_axis(jaw_hinge)
    a = np.radians(degrees)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    rot = np.eye(3) + np.sin(a) * k + (1 - np.cos(a)) * (k @ k)         # Rodrigues
    return rot, centre - rot @ centre


def rotate_mandible(mesh_vertices: np.ndarray, jaw_hinge: np.ndarray, degrees: float) -> np.ndarray:
    rot, t = jaw_rotation(jaw_hinge, degrees)
    return mesh_vertices @ rot.T + t
