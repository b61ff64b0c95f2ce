"""XYZF: a plain-text triangle mesh. Line 1 ``XYZF 1``, line 2 ``<vertices> <faces>``, then one ``x y z`` line per
vertex and one ``i j k`` line (0-based) per triangle. '#' starts a comment.
"""
from __future__ import annotations

import numpy as np

from workbench.core.errors import MeshReadError
from workbench.core.geometry.mesh import Mesh


def read_xyzf(path) -> Mesh:
    with open(path, encoding="utf-8") as fh:
        lines = [ln.split("#", 1)[0].strip() for ln in fh]
    lines = [ln for ln in lines if ln]
    if not lines or lines[0] != "XYZF 1":
        raise MeshReadError(f"{path} does not start with 'XYZF 1'; it is not an XYZF mesh.")
    try:
        nv, nf = (int(t) for t in lines[1].split())
        body = np.array(" ".join(lines[2:2 + nv + nf]).split(), dtype=np.float64)
    except (IndexError, ValueError) as exc:
        raise MeshReadError(f"{path}: bad XYZF counts or numbers ({exc}).") from None
    if body.size != 3 * (nv + nf):
        raise MeshReadError(f"{path}: expected {nv} vertices and {nf} faces, found {body.size // 3} rows; "
                            "the file is truncated.")
    rows = body.reshape(-1, 3)
    return Mesh(rows[:nv], rows[nv:].astype(np.int64))


def write_xyzf(mesh: Mesh, path) -> None:
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(f"XYZF 1\n{mesh.n_vertices} {mesh.n_faces}\n")
        np.savetxt(fh, mesh.vertices, fmt="%.10g")
        np.savetxt(fh, mesh.faces, fmt="%d")


def register_reader(registry) -> None:
    registry.add_reader("xyzf", (".xyzf",), read_xyzf, "XYZF plain-text mesh (example plugin)")


def register_writer(registry) -> None:
    registry.add_writer("xyzf", (".xyzf",), write_xyzf, "XYZF plain-text mesh (example plugin)")
