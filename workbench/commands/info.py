"""`headshop info FILE [--units U] [--json]`: what a mesh (or landmark) file holds and which unit was assumed."""
from __future__ import annotations

import json
import sys

import numpy as np

LANDMARK_SUFFIXES = (".csv", ".fcsv", ".mrk.json", ".pp")


def register(sub) -> None:
    p = sub.add_parser("info", help="show vertices, triangles, components, extent and the unit assumed for a mesh "
                                    "(or the names in a landmark file)")
    p.add_argument("path", help="a mesh (OBJ, PLY, STL, OFF, GLB/glTF, VTK/VTP, or a plugin format) or a "
                                "landmark file (CSV, FCSV, MRK.JSON, PP)")
    p.add_argument("--units", default="auto", help="auto (judge from head size), mm, cm, dm, m, in, or mm per "
                                                   "file unit (default auto)")
    p.add_argument("--json", action="store_true", help="print the facts as JSON")
    p.set_defaults(func=run)


def components(faces: np.ndarray, n_vertices: int) -> int:
    """Connected components of the triangles (vertices used by no triangle are not counted)."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    if len(faces) == 0:
        return 0
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]]])
    graph = sp.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n_vertices, n_vertices))
    _, labels = connected_components(graph, directed=False)
    return len(np.unique(labels[np.unique(faces)]))


def mesh_facts(path, units="auto") -> dict:
    from workbench.core.io.meshio import read_mesh

    mesh, report = read_mesh(path, units=units)
    return {
        "file": str(path), "vertices": mesh.n_vertices, "triangles": mesh.n_faces,
        "components": components(mesh.faces, mesh.n_vertices),
        "extent_mm": [round(float(v), 3) for v in mesh.extent()],
        "extent_file_units": [float(f"{v:.6g}") for v in report.extent_file],
        "unit": report.unit, "scale_to_mm": report.scale_to_mm, "confidence": report.confidence,
        "reason": report.reason, "warning": report.warning,
    }


def landmark_facts(path) -> dict:
    from workbench.core.io.landmark_io import read_landmarks

    lm = read_landmarks(path)
    return {"file": str(path), "landmarks": len(lm), "skin": lm.layers.count("skin"),
            "skull": lm.layers.count("skull"), "unknown": lm.unknown, "coordinate_system": lm.coordinate_system,
            "names": lm.names}


def run(args) -> int:
    is_landmarks = str(args.path).lower().endswith(LANDMARK_SUFFIXES)
    facts = landmark_facts(args.path) if is_landmarks else mesh_facts(args.path, args.units)
    if args.json:
        print(json.dumps(facts, indent=2))
    elif is_landmarks:
        print(f"{facts['file']}: {facts['landmarks']} landmarks ({facts['skin']} skin, {facts['skull']} skull)"
              + (f", coordinate system {facts['coordinate_system']}" if facts["coordinate_system"] else ""))
        print("names: " + " ".join(facts["names"]))
        if facts["unknown"]:
            print(f"not in the catalogue ({len(facts['unknown'])}): " + " ".join(facts["unknown"]))
    else:
        ext = " × ".join(f"{v:.1f}" for v in facts["extent_mm"])
        print(f"{facts['file']}\n  vertices:   {facts['vertices']}\n  triangles:  {facts['triangles']}\n"
              f"  components: {facts['components']}\n  extent:     {ext} mm (x × y × z)\n"
              f"  unit:       {facts['unit']} (× {facts['scale_to_mm']:g} to mm, confidence {facts['confidence']})"
              f"\n  why:        {facts['reason']}")
    if facts.get("warning"):
        print(f"WARNING: {facts['warning']}", file=sys.stderr)
    return 0
