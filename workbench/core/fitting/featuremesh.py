"""Feature-mesh topology (paper §6.2): 1-to-3 subdivision, flips of the previous generation's edges, and
triangle normals filtered once with their neighbours. Pure index arithmetic, shared by F and F*."""
from __future__ import annotations

import numpy as np


def subdivide(tris: np.ndarray, first_new: int) -> tuple[np.ndarray, np.ndarray]:
    """Split every triangle (a, b, c) at a new vertex m into (a, b, m), (b, c, m), (c, a, m).

    Returns the new triangles and, for each old edge (a, b) of triangle t, the index of the child (a, b, m_t):
    child k of triangle t is row 3 t + k.
    """
    m = first_new + np.arange(len(tris))
    a, b, c = tris.T
    out = np.stack([np.stack([a, b, m], 1), np.stack([b, c, m], 1), np.stack([c, a, m], 1)], 1).reshape(-1, 3)
    return out, m


def flip_old_edges(tris: np.ndarray) -> np.ndarray:
    """Flip every interior edge between two old vertices (√3-subdivision):
    (a, b, m), (b, a, m') → (a, m', m), (m', b, m).

    ``tris`` must come straight from :func:`subdivide`: the old edge of each child is its first two vertices.
    """
    edges = tris[:, :2]
    key = np.sort(edges, axis=1)
    order = np.lexsort((key[:, 1], key[:, 0]))
    k = key[order]
    same = (k[1:] == k[:-1]).all(axis=1)                  # interior edges appear exactly twice
    i, j = order[:-1][same], order[1:][same]
    out = tris.copy()
    a, b, m = tris[i, 0], tris[i, 1], tris[i, 2]
    m2 = tris[j, 2]
    out[i] = np.stack([a, m2, m], 1)
    out[j] = np.stack([m2, b, m], 1)
    return out


def face_normals(vertices: np.ndarray, tris: np.ndarray) -> np.ndarray:
    v = vertices[tris]
    n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


def filtered_normals(vertices: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """Triangle normals averaged once with their edge neighbours (smoother sampling directions)."""
    n = face_normals(vertices, tris)
    key = np.sort(tris[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    owner = np.repeat(np.arange(len(tris)), 3)
    order = np.lexsort((key[:, 1], key[:, 0]))
    k = key[order]
    same = (k[1:] == k[:-1]).all(axis=1)
    i, j = owner[order[:-1][same]], owner[order[1:][same]]
    acc = n.copy()
    np.add.at(acc, i, n[j])
    np.add.at(acc, j, n[i])
    return acc / np.maximum(np.linalg.norm(acc, axis=1, keepdims=True), 1e-12)


def edge_length(vertices: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """Mean edge length per triangle: the local scale for acceptance bounds."""
    v = vertices[tris]
    return (np.linalg.norm(v[:, 1] - v[:, 0], axis=1) + np.linalg.norm(v[:, 2] - v[:, 1], axis=1)
            + np.linalg.norm(v[:, 0] - v[:, 2], axis=1)) / 3.0
