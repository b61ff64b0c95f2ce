"""Standard anthropometric views of a head in the standard frame (x = subject's left, y up, z forward).

Each view is a direction from the head to the camera and an up vector; ``frame_camera`` places the camera so
that the given points fill the picture with a margin, in perspective or orthographic projection.
"""
from __future__ import annotations

import numpy as np

from workbench.core.errors import InputError

_S = np.sqrt(0.5)
VIEWS = {
    "front": ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0)),                 # norma frontalis
    "right": ((-1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),                # right profile: the subject's right side
    "left": ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
    "three-quarter": ((-_S, 0.0, _S), (0.0, 1.0, 0.0)),          # right three-quarter (45°)
    "three-quarter-left": ((_S, 0.0, _S), (0.0, 1.0, 0.0)),
    "top": ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),                   # norma verticalis, face at the top
    "back": ((0.0, 0.0, -1.0), (0.0, 1.0, 0.0)),
}
ALIASES = {"frontal": "front", "profile": "right", "profile-right": "right", "profile-left": "left",
           "vertex": "top", "three-quarter-right": "three-quarter", "3/4": "three-quarter"}
VIEW_NAMES = tuple(VIEWS) + tuple(ALIASES)


def view_vectors(view) -> tuple[np.ndarray, np.ndarray]:
    """(unit direction from the head to the camera, unit up) for a view name or a (direction, up) pair."""
    if isinstance(view, str):
        key = ALIASES.get(view.lower(), view.lower())
        if key not in VIEWS:
            raise InputError(f"unknown view {view!r}; choose one of {', '.join(VIEW_NAMES)}.")
        direction, up = VIEWS[key]
    else:
        direction, up = view
    d = np.asarray(direction, dtype=float)
    d /= np.linalg.norm(d)
    u = np.asarray(up, dtype=float)
    u = u - (u @ d) * d                                           # keep up orthogonal to the line of sight
    return d, u / np.linalg.norm(u)


def azimuth_view(degrees: float) -> tuple[np.ndarray, np.ndarray]:
    """A view from the horizontal plane, ``degrees`` around the vertical axis from the front towards the left."""
    a = np.radians(degrees)
    return np.array([np.sin(a), 0.0, np.cos(a)]), np.array([0.0, 1.0, 0.0])


def frame_camera(plotter, points: np.ndarray, view="front", parallel: bool = False, margin: float = 1.08,
                 view_angle: float = 30.0, reserve_right: float = 0.0) -> None:
    """Point ``plotter``'s camera at ``points`` (N, 3) from ``view`` so that all of them are in the picture.

    ``reserve_right``: fraction of the picture's width kept free on the right (for a scalar bar).
    """
    d, u = view_vectors(view)
    r = np.cross(u, d)                                            # the picture's rightward axis
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    if not len(pts) or not np.isfinite(pts).all():
        raise InputError(f"cannot frame the camera on {len(pts)} points (empty or not finite); nothing to show.")
    a, b, c = pts @ r, pts @ u, pts @ d
    width, height = plotter.window_size
    aspect = width / max(height, 1)
    free = 1.0 - float(np.clip(reserve_right, 0.0, 0.5))
    half = 0.5 * max(np.ptp(b), np.ptp(a) / (aspect * free)) * margin
    focal = r * 0.5 * (a.min() + a.max()) + u * 0.5 * (b.min() + b.max()) + d * 0.5 * (c.min() + c.max())
    focal = focal + r * (1.0 - free) * aspect * half        # shift the head left by half the reserved width
    front = c.max() - 0.5 * (c.min() + c.max())                   # nearest point's depth in front of focus
    camera = plotter.camera
    camera.parallel_projection = bool(parallel)
    camera.view_angle = view_angle
    if parallel:
        camera.parallel_scale = half
        distance = front + 4.0 * half
    else:
        # The nearest points are magnified most: fit the box's front face into the view cone.
        distance = front + half / np.tan(np.radians(view_angle) / 2.0)
    camera.focal_point = tuple(focal)
    camera.position = tuple(focal + d * distance)
    camera.up = tuple(u)
    plotter.renderer.ResetCameraClippingRange()


def project(plotter, points: np.ndarray) -> np.ndarray:
    """Pixel (column, row) of world points in ``plotter``'s picture, row 0 at the top like an image array."""
    width, height = plotter.window_size
    matrix = plotter.camera.GetCompositeProjectionTransformMatrix(width / max(height, 1), -1.0, 1.0)
    m = np.array([[matrix.GetElement(i, j) for j in range(4)] for i in range(4)])
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    clip = np.hstack([pts, np.ones((len(pts), 1))]) @ m.T
    ndc = clip[:, :2] / clip[:, 3:4]
    return np.column_stack([(ndc[:, 0] + 1.0) * 0.5 * width, (1.0 - ndc[:, 1]) * 0.5 * height])
