"""A small glTF 2.0 binary (GLB) writer: named nodes with coloured materials, and morph targets.

trimesh writes plain scenes but not morph targets; this writes both the same way, by the spec
(https://registry.khronos.org/glTF/specs/2.0/glTF-2.0.html): one BIN chunk, float32 positions in metres
(the glTF unit) with the min/max the spec requires, uint32 indices.
"""
from __future__ import annotations

import json
import struct

import numpy as np

MM_PER_M = 1000.0
FLOAT, UINT = 5126, 5125
ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963


class GlbBuilder:
    def __init__(self):
        self.doc = {"asset": {"version": "2.0", "generator": "Head Shop"}, "scene": 0, "scenes": [{"nodes": []}],
                    "nodes": [], "meshes": [], "materials": [], "accessors": [], "bufferViews": [], "buffers": []}
        self.blob = bytearray()

    def _view(self, data: bytes, target: int) -> int:
        while len(self.blob) % 4:
            self.blob.append(0)
        self.doc["bufferViews"].append({"buffer": 0, "byteOffset": len(self.blob), "byteLength": len(data),
                                        "target": target})
        self.blob.extend(data)
        return len(self.doc["bufferViews"]) - 1

    def _accessor(self, array: np.ndarray, kind: str, target: int, bounds: bool) -> int:
        comp = FLOAT if array.dtype == np.float32 else UINT
        acc = {"bufferView": self._view(array.tobytes(), target), "componentType": comp,
               "count": int(len(array) if kind == "VEC3" else array.size), "type": kind}
        if bounds:
            acc["min"] = array.min(axis=0).tolist()
            acc["max"] = array.max(axis=0).tolist()
        self.doc["accessors"].append(acc)
        return len(self.doc["accessors"]) - 1

    def material(self, name: str, rgb) -> int:
        self.doc["materials"].append({"name": name, "pbrMetallicRoughness": {
            "baseColorFactor": [float(c) for c in rgb] + [1.0], "metallicFactor": 0.0, "roughnessFactor": 0.7},
            "doubleSided": True})
        return len(self.doc["materials"]) - 1

    def add_mesh(self, name: str, vertices_mm: np.ndarray, faces: np.ndarray, material: int | None = None,
                 targets_mm: list | None = None, target_names: list | None = None) -> int:
        """A node ``name`` with one triangle primitive; ``targets_mm``: absolute vertex positions per target."""
        v = (np.asarray(vertices_mm, dtype=np.float64) / MM_PER_M).astype(np.float32)
        prim = {"attributes": {"POSITION": self._accessor(v, "VEC3", ARRAY_BUFFER, True)},
                "indices": self._accessor(np.asarray(faces, dtype=np.uint32).reshape(-1), "SCALAR",
                                          ELEMENT_ARRAY_BUFFER, False), "mode": 4}
        if material is not None:
            prim["material"] = material
        mesh = {"name": name, "primitives": [prim]}
        if targets_mm:
            # Morph targets hold displacements from the base positions (glTF 2.0 §3.7.2.2).
            prim["targets"] = [{"POSITION": self._accessor(
                ((np.asarray(t, dtype=np.float64) - vertices_mm) / MM_PER_M).astype(np.float32), "VEC3",
                ARRAY_BUFFER, True)} for t in targets_mm]
            mesh["weights"] = [0.0] * len(targets_mm)
            mesh["extras"] = {"targetNames": list(target_names or [])}
        self.doc["meshes"].append(mesh)
        self.doc["nodes"].append({"name": name, "mesh": len(self.doc["meshes"]) - 1})
        node = len(self.doc["nodes"]) - 1
        self.doc["scenes"][0]["nodes"].append(node)
        return node

    def to_bytes(self) -> bytes:
        while len(self.blob) % 4:
            self.blob.append(0)
        doc = dict(self.doc)
        doc["buffers"] = [{"byteLength": len(self.blob)}]
        if not doc["materials"]:
            doc.pop("materials")
        text = json.dumps(doc, separators=(",", ":")).encode()
        text += b" " * (-len(text) % 4)                      # JSON chunk padded with spaces (spec)
        total = 12 + 8 + len(text) + 8 + len(self.blob)
        return (struct.pack("<4sII", b"glTF", 2, total) + struct.pack("<I4s", len(text), b"JSON") + text
                + struct.pack("<I4s", len(self.blob), b"BIN\0") + bytes(self.blob))
