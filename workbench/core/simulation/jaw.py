"""The mandible's rotation about the axis through both condyles (jaw opening in degrees)."""
from __future__ import annotations

import numpy as np

from workbench.core.errors import InputError

MAX_OPENING = 40.0     # degrees: normal maximal mouth opening is about 40-50 mm at the incisors (~30-35°)


GLIDE_PER_DEGREE = 0.003   # condylar glide per degree of opening, as a share of the condyle distance (~0.3 mm/°)
GLIDE_SLOPE = np.radians(30.0)   # the articular eminence slopes down-forward by about this much


def _glide_direction(axis: np.ndarray) -> np.ndarray:
    """Forward (+z) and down along the articular eminence, at right angles to the hinge axis."""
    fwd = np.array([0.0, 0.0, 1.0]) - axis[2] * axis
    fwd /= np.linalg.norm(fwd)
    down = np.cross(axis, fwd)           # axis right→left (+x) × forward (+z) = -y: down
    return np.cos(GLIDE_SLOPE) * fwd + np.sin(GLIDE_SLOPE) * down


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
    hinge = np.asarray(jaw_hinge, float)
    glide = GLIDE_PER_DEGREE * max(degrees, 0.0) * np.linalg.norm(hinge[1] - hinge[0])
    return rot, centre - rot @ centre + glide * _glide_direction(axis)


def turn_vectors(vectors: np.ndarray, jaw_hinge: np.ndarray, degrees: float, share: np.ndarray) -> np.ndarray:
    """Direction vectors (n, 3) each turned about the hinge axis by its ``share`` (n,) of the jaw angle."""
    _, axis = hinge_axis(jaw_hinge)
    a = np.radians(float(degrees)) * np.asarray(share, float)
    c, s = np.cos(a)[:, None], np.sin(a)[:, None]
    return vectors * c + np.cross(axis, vectors) * s + np.outer(vectors @ axis, axis) * (1 - c)   # Rodrigues


def rotate_mandible(mesh_vertices: np.ndarray, jaw_hinge: np.ndarray, degrees: float) -> np.ndarray:
    rot, t = jaw_rotation(jaw_hinge, degrees)
    return mesh_vertices @ rot.T + t
