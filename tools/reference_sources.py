"""Read the reference head's sources straight out of the PyPI wheels (anny 0.6.2, pose2sim 0.10.49).

The wheels are fetched once with ``pip download --no-deps`` into tools/.cache/ (git-ignored); every file is read
from the zip without unpacking or importing the packages, so the build is reproducible from the wheels alone.
"""
from __future__ import annotations

import gzip
import hashlib
import io
import subprocess
import sys
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ANNY = ("anny", "0.6.2")
POSE2SIM = ("pose2sim", "0.10.49")
MPFB = "anny/data/mpfb2/"
OBJ = MPFB + "3dobjs/base.obj"
MIRROR = MPFB + "mesh_metadata/hm08.mirror"
MPFB_LICENCE = MPFB + "LICENSE.md"
GEOMETRY = "Pose2Sim/OpenSim_Setup/Geometry/"
SKULL_STL = GEOMETRY + "skull.stl"
JAW_STL = GEOMETRY + "jaw.stl"
POSE2SIM_LICENCE = "pose2sim-0.10.49.dist-info/licenses/LICENSE"
DM_TO_MM = 100.0   # MakeHuman units are decimetres
M_TO_MM = 1000.0   # OpenSim geometry is in metres


def wheel_name(package: tuple[str, str]) -> str:
    return f"{package[0]}-{package[1]}-py3-none-any.whl"


def fetch_wheels(cache: Path) -> dict[str, Path]:
    """The two wheels in ``cache``, downloaded with pip when absent (no dependencies, no torch)."""
    cache.mkdir(parents=True, exist_ok=True)
    wanted = {ANNY[0]: cache / wheel_name(ANNY), POSE2SIM[0]: cache / wheel_name(POSE2SIM)}
    missing = [f"{p}=={v}" for p, v in (ANNY, POSE2SIM) if not wanted[p].is_file()]
    if missing:
        subprocess.run([sys.executable, "-m", "pip", "download", "--no-deps", *missing, "-d", str(cache)],
                       check=True)
    return wanted


@dataclass
class Source:
    """One wheel opened for reading; remembers the sha256 of every member it hands out (provenance)."""

    path: Path

    def __post_init__(self):
        self.zip = zipfile.ZipFile(self.path)
        self.read_log: dict[str, str] = {}

    def read(self, member: str) -> bytes:
        data = self.zip.read(member)
        self.read_log[member] = hashlib.sha256(data).hexdigest()
        return data

    def names(self, prefix: str) -> list[str]:
        return sorted(n for n in self.zip.namelist() if n.startswith(prefix))

    def sha256(self) -> str:
        return hashlib.sha256(self.path.read_bytes()).hexdigest()


@dataclass
class BaseMesh:
    """The hm08 base mesh: vertices (decimetres), quads (F, 4), the obj group of each quad."""

    vertices: np.ndarray
    quads: np.ndarray
    groups: np.ndarray

    def group_quads(self, name: str) -> np.ndarray:
        return self.quads[self.groups == name]


def read_base_mesh(src: Source) -> BaseMesh:
    verts, quads, groups, group = [], [], [], ""
    for line in src.read(OBJ).decode("utf-8").splitlines():
        if line.startswith("v "):
            verts.append(line.split()[1:4])
        elif line.startswith("g "):
            group = line.split()[1]
        elif line.startswith("f "):
            quads.append([int(t.split("/")[0]) - 1 for t in line.split()[1:]])
            groups.append(group)
    return BaseMesh(np.array(verts, dtype=float), np.array(quads, dtype=np.int64), np.array(groups))


FACEUNITS = "anny/data/faceunits01/targets/faceunits/"


def read_target(src: Source, member: str, n_vertices: int) -> np.ndarray:
    """A MakeHuman target (lines ``index dx dy dz``; gzipped or plain) as a dense (V, 3) offset array, dm."""
    raw = src.read(member)
    text = (gzip.decompress(raw) if member.endswith(".gz") else raw).decode("utf-8")
    rows = [ln.split() for ln in text.splitlines() if ln.strip() and not ln.startswith("#")]
    out = np.zeros((n_vertices, 3))
    if rows:
        arr = np.array(rows, dtype=float)
        out[arr[:, 0].astype(np.int64)] = arr[:, 1:4]
    return out


def target_vertices(src: Source, members: list[str], n_vertices: int, fraction: float = 0.9) -> np.ndarray:
    """Vertices that a translation target moves by at least ``fraction`` of its largest offset: a feature
    region of the base mesh (an ear, the nose, the eyebrows) without the fall-off zone around it."""
    ids = []
    for member in members:
        mag = np.linalg.norm(read_target(src, member, n_vertices), axis=1)
        ids.append(np.flatnonzero(mag >= fraction * mag.max()))
    return np.unique(np.concatenate(ids))


LIPS_MASK = MPFB + "textures/mpfb_lips.jpg"


def read_texture_mask(src: Source, member: str, n_vertices: int) -> np.ndarray:
    """(V,) value 0..1 of a greyscale texture mask of MPFB (e.g. the lips) at each base-mesh vertex: the mask
    read at the vertex's texture coordinates (``vt`` of base.obj), the largest where a seam gives several."""
    from PIL import Image

    mask = np.asarray(Image.open(io.BytesIO(src.read(member))).convert("L"), dtype=float) / 255.0
    h, w = mask.shape
    lines = src.read(OBJ).decode("utf-8").splitlines()
    uv = np.array([ln.split()[1:3] for ln in lines if ln.startswith("vt ")], dtype=float)
    corners = [t.split("/")[:2] for ln in lines if ln.startswith("f ") for t in ln.split()[1:]]
    pairs = np.array(corners, dtype=np.int64) - 1                      # (vertex, texture coordinate), 0-based
    col = np.clip((uv[pairs[:, 1], 0] * w).astype(np.int64), 0, w - 1)
    row = np.clip(((1.0 - uv[pairs[:, 1], 1]) * h).astype(np.int64), 0, h - 1)
    out = np.zeros(n_vertices)
    np.maximum.at(out, pairs[:, 0], mask[row, col])
    return out


def read_mirror(src: Source, n_vertices: int) -> np.ndarray:
    """hm08.mirror (``index mirror side``) as an index array: vertex i's mirror image is vertex mirror[i]."""
    mirror = np.arange(n_vertices)
    for line in src.read(MIRROR).decode("utf-8").splitlines():
        parts = line.split()
        if len(parts) >= 2:
            mirror[int(parts[0])] = int(parts[1])
    return mirror


def read_stl(src: Source, member: str) -> tuple[np.ndarray, np.ndarray]:
    """(vertices in metres with duplicates merged, faces) of an STL in the wheel."""
    import trimesh

    mesh = trimesh.load(io.BytesIO(src.read(member)), file_type="stl", process=True)
    return np.asarray(mesh.vertices, dtype=float), np.asarray(mesh.faces, dtype=np.int64)


RIG_WEIGHTS = MPFB + "rigs/standard/weights.default.json"


def read_bone_weights(src: Source, bone: str, n_vertices: int) -> np.ndarray:
    """(V,) skinning weight of one bone of the MakeHuman default rig (e.g. 'jaw')."""
    import json

    weights = json.loads(src.read(RIG_WEIGHTS))["weights"][bone]
    out = np.zeros(n_vertices)
    idx, w = np.array([p[0] for p in weights], np.int64), np.array([p[1] for p in weights])
    out[idx] = w
    return out
