"""Head Shop's own mesh formats: OBJ, PLY, STL, OFF, glTF/GLB (also Draco-compressed), VTK polydata.

Scans are taken as they are: no repair, no hole filling, vertex order kept, every component kept. Polygons are
fanned into triangles and STL's separate triangles are joined at identical corners, because those formats need
it. Readers return geometry in file units (``meshio.read_mesh`` judges the unit and scales to mm); writers take a
mm mesh. ``register_readers`` / ``register_writers`` add them to the registry (workbench.core.io.registry),
which calls them before any plugin.
"""
from __future__ import annotations

import io
import re
from pathlib import Path
from typing import Any

import numpy as np

from workbench.core.errors import MeshReadError
from workbench.core.geometry.mesh import Mesh
from workbench.core.io import gltf
from workbench.core.io.mesh_checks import (
    check_ascii_ply,
    check_binary_stl,
    check_off,
    check_vtk_cells,
    check_vtk_counts,
)
from workbench.core.io.units import UNITS

# ---------------------------------------------------------------- OBJ


def read_obj(path) -> Mesh:
    """Wavefront OBJ: ``v`` and ``f`` records (negative indices, ``a/b/c`` corners, polygons); colours kept."""
    text = Path(path).read_bytes().decode("utf-8", errors="replace").replace("\\\n", " ")
    lines = text.splitlines()
    try:
        verts, faces = _obj_fast(lines)
    except ValueError:  # polygons, negative indices, ragged or odd lines: the general parser decides
        verts, faces = _obj_general(lines, path)
    vertex_data = {"color": verts[:, 3:6].copy()} if verts.shape[1] == 6 else {}
    return Mesh(verts[:, :3], faces, Path(path).stem, vertex_data)


def _obj_fast(lines: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """The common case, parsed by numpy: uniform vertex rows and triangles with positive indices."""
    v_lines = [ln for ln in lines if ln[:2] in ("v ", "v\t")]
    f_lines = [ln[2:] for ln in lines if ln[:2] in ("f ", "f\t")]
    if not v_lines or not f_lines:
        raise ValueError("empty")
    cols = (1, 2, 3, 4, 5, 6) if len(v_lines[0].split()) == 7 else (1, 2, 3)
    verts = np.loadtxt(io.StringIO("\n".join(v_lines)), usecols=cols, ndmin=2)
    faces = np.loadtxt(io.StringIO(re.sub(r"/\S*", "", "\n".join(f_lines))), dtype=np.int64, ndmin=2)
    if faces.shape[1] != 3 or faces.min() < 1:
        raise ValueError("not plain triangles")
    return verts, faces - 1


def _obj_general(lines: list[str], path) -> tuple[np.ndarray, np.ndarray]:
    verts: list[list[str]] = []
    polys: list[list[int]] = []
    for line in lines:
        if line[:2] in ("v ", "v\t"):
            verts.append(line.split()[1:])
        elif line[:2] in ("f ", "f\t"):
            idx = [int(tok.split("/", 1)[0]) for tok in line.split()[1:]]
            # Negative indices count back from the vertices defined so far.
            polys.append([i - 1 if i > 0 else len(verts) + i for i in idx])
    widths = {len(v) for v in verts}
    if verts and min(widths) < 3:
        raise MeshReadError(f"{path}: a vertex line has fewer than 3 coordinates; the file is truncated or damaged.")
    data = np.array([v[:6] if len(widths) == 1 else v[:3] for v in verts], dtype=np.float64).reshape(len(verts), -1)
    return data, fan_triangulate(polys)


def fan_triangulate(polys: list[list[int]]) -> np.ndarray:
    """Polygons (lists of vertex indices) as triangles (F, 3), grouped by size so each group is one array op."""
    if not polys:
        return np.zeros((0, 3), dtype=np.int64)
    sizes = np.fromiter((len(p) for p in polys), dtype=np.int64, count=len(polys))
    if sizes.min() < 3:
        raise MeshReadError(f"a face has {int(sizes.min())} corners; faces need at least 3.")
    out = []
    order = []
    for k in np.unique(sizes):
        rows = np.flatnonzero(sizes == k)
        block = np.array([polys[i] for i in rows], dtype=np.int64)
        tri = np.stack([np.repeat(block[:, :1], k - 2, 1), block[:, 1:-1], block[:, 2:]], axis=2).reshape(-1, 3)
        out.append(tri)
        order.append(np.repeat(rows, k - 2))
    # Restore file order so triangle i of a polygon-free file is face i.
    faces, src = np.vstack(out), np.concatenate(order)
    return faces[np.argsort(src, kind="stable")]


def write_obj(mesh: Mesh, path) -> None:
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(f"# Head Shop mesh {mesh.name}, units: {mesh.unit}\n")
        np.savetxt(fh, mesh.vertices, fmt="v %.10g %.10g %.10g")
        np.savetxt(fh, mesh.faces + 1, fmt="f %d %d %d")


# ---------------------------------------------------------------- PLY, STL, OFF (trimesh)


def _trimesh_load(path, file_type: str):
    import trimesh

    # a Trimesh, PointCloud, Path or Scene (whose concatenated dump is one geometry, not the list its stub says)
    loaded: Any = trimesh.load(str(path), file_type=file_type, process=False, force=None)
    if isinstance(loaded, trimesh.Scene):
        loaded = loaded.dump(concatenate=True) if loaded.geometry else None
    if loaded is None or not hasattr(loaded, "vertices"):
        raise MeshReadError(f"{path} contains no mesh.")
    faces = getattr(loaded, "faces", np.zeros((0, 3)))
    vertex_data = {}
    colors = getattr(getattr(loaded, "visual", None), "vertex_colors", None)
    if colors is not None and getattr(loaded.visual, "kind", None) == "vertex" and len(colors) == len(loaded.vertices):
        vertex_data["color"] = np.asarray(colors)[:, :3] / 255.0
    return Mesh(np.asarray(loaded.vertices), np.asarray(faces), Path(path).stem, vertex_data)


def read_ply(path) -> Mesh:
    check_ascii_ply(Path(path), Path(path).read_bytes())      # an ASCII file against its header's counts
    return _trimesh_load(path, "ply")


def read_off(path) -> Mesh:
    check_off(Path(path), Path(path).read_bytes())
    return _trimesh_load(path, "off")


def read_stl(path) -> Mesh:
    """STL stores every triangle on its own: corners with identical coordinates are the same vertex."""
    check_binary_stl(Path(path), Path(path).read_bytes())
    soup = _trimesh_load(path, "stl")
    corners = soup.vertices[soup.faces].reshape(-1, 3)
    unique, first, inverse = np.unique(corners, axis=0, return_index=True, return_inverse=True)
    # Keep vertices in order of first appearance, as the file lists them.
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return Mesh(unique[order], rank[inverse.reshape(-1)].reshape(-1, 3), soup.name)


def _trimesh_export(mesh: Mesh, path, file_type: str) -> None:
    mesh.to_trimesh().export(str(path), file_type=file_type)


def write_ply(mesh: Mesh, path) -> None:
    """Binary little-endian PLY with double coordinates, so mm positions survive exactly."""
    header = (f"ply\nformat binary_little_endian 1.0\ncomment Head Shop mesh {mesh.name}, units: {mesh.unit}\n"
              f"element vertex {mesh.n_vertices}\nproperty double x\nproperty double y\nproperty double z\n"
              f"element face {mesh.n_faces}\nproperty list uchar int vertex_indices\nend_header\n")
    faces = np.zeros(mesh.n_faces, dtype=[("n", "u1"), ("i", "<i4", (3,))])
    faces["n"], faces["i"] = 3, mesh.faces
    with open(path, "wb") as fh:
        fh.write(header.encode("ascii"))
        fh.write(mesh.vertices.astype("<f8").tobytes())
        fh.write(faces.tobytes())


def write_stl(mesh: Mesh, path) -> None:
    _trimesh_export(mesh, path, "stl")


def write_glb(mesh: Mesh, path) -> None:
    """Binary glTF, in metres (the glTF unit), whatever unit the mesh is in."""
    import trimesh

    tm = trimesh.Trimesh(mesh.vertices * mesh.mm_per_unit / UNITS["m"], mesh.faces, process=False)
    tm.export(str(path), file_type="glb")


# ---------------------------------------------------------------- VTK polydata


def read_vtk(path) -> Mesh:
    """Legacy .vtk (polydata or unstructured grid surface) and XML .vtp, through VTK's own readers."""
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkCommonCore import vtkCommand
    from vtkmodules.vtkFiltersCore import vtkTriangleFilter
    from vtkmodules.vtkFiltersGeometry import vtkGeometryFilter
    from vtkmodules.vtkIOLegacy import vtkDataSetReader
    from vtkmodules.vtkIOXML import vtkXMLPolyDataReader

    path = Path(path)
    check_vtk_counts(path, path.read_bytes())                 # before VTK allocates what the file declares
    reader = vtkXMLPolyDataReader() if path.suffix.lower() == ".vtp" else vtkDataSetReader()
    errors: list[str] = []
    # VTK reports bad files through events, not exceptions.
    reader.AddObserver(vtkCommand.ErrorEvent, lambda obj, event: errors.append(event))
    reader.SetFileName(str(path))
    reader.Update()
    data = reader.GetOutput()
    if errors or data is None:
        raise MeshReadError(f"VTK could not read {path}; the file is damaged or not VTK data.")
    check_vtk_cells(path, data)
    surface = vtkGeometryFilter()
    surface.SetInputData(data)
    tri = vtkTriangleFilter()
    tri.SetInputConnection(surface.GetOutputPort())
    tri.PassVertsOff()
    tri.PassLinesOff()
    tri.Update()
    poly = tri.GetOutput()
    if poly.GetNumberOfPoints() == 0:
        raise MeshReadError(f"{path} contains no points; it is empty or damaged.")
    verts = vtk_to_numpy(poly.GetPoints().GetData()).astype(np.float64)
    cells = vtk_to_numpy(poly.GetPolys().GetConnectivityArray()).astype(np.int64) if poly.GetNumberOfPolys() \
        else np.zeros(0, dtype=np.int64)
    return Mesh(verts, cells.reshape(-1, 3), path.stem)


# ---------------------------------------------------------------- registration (called by the registry)


def register_readers(registry) -> None:
    registry.add_reader("obj", (".obj",), read_obj, "Wavefront OBJ")
    registry.add_reader("ply", (".ply",), read_ply, "Stanford PLY (ASCII or binary)")
    registry.add_reader("stl", (".stl",), read_stl, "STL (ASCII or binary)")
    registry.add_reader("off", (".off",), read_off, "Object File Format")
    registry.add_reader("gltf", (".glb", ".gltf"), gltf.read_gltf, "glTF 2.0 / GLB, also Draco-compressed",
                        declared_unit="m")
    registry.add_reader("vtk", (".vtk", ".vtp"), read_vtk, "VTK polydata (legacy .vtk, XML .vtp)")


def register_writers(registry) -> None:
    registry.add_writer("obj", (".obj",), write_obj, "Wavefront OBJ, mm")
    registry.add_writer("ply", (".ply",), write_ply, "binary PLY, mm")
    registry.add_writer("stl", (".stl",), write_stl, "binary STL, mm (single precision)")
    registry.add_writer("glb", (".glb",), write_glb, "binary glTF 2.0, metres (the glTF unit)")
