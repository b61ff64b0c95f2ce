"""The head file (``.head``): one zip holding every part, landmark, muscle and metadata of a head.

Layout (documented in docs/file-formats.md): ``manifest.json`` (format, version, metadata, landmarks, muscles,
checksums) and ``arrays/*.npy`` (exact float64/int64 arrays), plus ``meshes/*.ply`` for other tools.
Loading verifies the format name, the version and the SHA-256 of every array, so a damaged or foreign file is
refused before anything is built from it.
"""
from __future__ import annotations

import hashlib
import io
import json
import zipfile
from pathlib import Path

import numpy as np

from workbench.core.errors import HeadFileError
from workbench.core.geometry.mesh import Mesh, SurfacePoints
from workbench.core.io.atomic import atomic_path
from workbench.core.model.head import PARTS, HeadModel, LandmarkSet, Muscle

FORMAT = "headshop-head"
VERSION = 1


def _npy(arr: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(arr), allow_pickle=False)
    return buf.getvalue()


def _ply(mesh: Mesh) -> bytes:
    import trimesh

    return trimesh.Trimesh(mesh.vertices, mesh.faces, process=False).export(file_type="ply")


def head_to_payload(head: HeadModel, extra: dict | None = None) -> tuple[dict, dict]:
    """(manifest, {member name: bytes}) for a head; ``extra`` is stored under manifest['extra']."""
    arrays: dict[str, np.ndarray] = {}
    parts = {}
    for p in PARTS:
        mesh = head.part(p)
        arrays[f"{p}.vertices"] = mesh.vertices
        arrays[f"{p}.faces"] = mesh.faces
        parts[p] = {"vertices": len(mesh.vertices), "faces": len(mesh.faces), "name": mesh.name,
                    "vertex_data": sorted(mesh.vertex_data)}
        for k, v in mesh.vertex_data.items():
            arrays[f"{p}.data.{k}"] = np.asarray(v)
    for layer, ls in (("skin", head.skin_landmarks), ("skull", head.skull_landmarks)):
        arrays[f"landmarks.{layer}.triangles"] = ls.points.triangles
        arrays[f"landmarks.{layer}.barycentric"] = ls.points.barycentric
    muscles = []
    for i, m in enumerate(head.muscles):
        for key in ("fibres", "origin", "centre", "insertion", "insertion_weights"):
            arrays[f"muscle{i}.{key}"] = np.asarray(getattr(m, key))
        arrays[f"muscle{i}.grid.triangles"] = m.grid.triangles
        arrays[f"muscle{i}.grid.barycentric"] = m.grid.barycentric
        muscles.append({"name": m.name, "kind": m.kind, "bone": m.bone, "rows": m.rows, "cols": m.cols,
                        "depth": m.depth, "merged_with": list(m.merged_with), "extra": m.extra})
    arrays["feature_mesh"] = head.feature_mesh
    arrays["jaw_hinge"] = head.jaw_hinge
    arrays["eye_centres"] = head.eye_centres
    arrays["standard_to_scan"] = head.standard_to_scan
    for k, v in head.skin_fields.items():
        arrays[f"skin_field.{k}"] = np.asarray(v)
    members = {f"arrays/{k}.npy": _npy(v) for k, v in arrays.items()}
    for p in PARTS:
        members[f"meshes/{p}.ply"] = _ply(head.part(p))
    from workbench import __version__

    manifest = {
        "format": FORMAT, "version": VERSION, "software": f"headshop {__version__}",
        "parts": parts,
        "skin_landmarks": {"names": head.skin_landmarks.names, "meshes": head.skin_landmarks.meshes},
        "skull_landmarks": {"names": head.skull_landmarks.names, "meshes": head.skull_landmarks.meshes},
        "pairs": head.pairs, "thickness_scale": head.thickness_scale, "metadata": head.metadata,
        "landmark_status": head.landmark_status, "muscles": muscles, "skin_fields": sorted(head.skin_fields),
        "extra": extra or {},
        "sha256": {k: hashlib.sha256(v).hexdigest() for k, v in members.items() if k.startswith("arrays/")},
    }
    return manifest, members


def save_head(head: HeadModel, path, extra: dict | None = None) -> Path:
    """Write ``head`` to ``path`` atomically (a failed write leaves any old file untouched)."""
    manifest, members = head_to_payload(head, extra)
    path = Path(path)
    with atomic_path(path, suffix=".tmp") as tmp:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=6) as zf:
            zf.writestr("manifest.json", json.dumps(manifest, indent=1, default=_json_default))
            for name in sorted(members):
                zf.writestr(name, members[name])
    return path


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f"cannot store {type(o).__name__} in a head file")


def read_manifest(path) -> tuple[dict, zipfile.ZipFile]:
    path = Path(path)
    if not path.is_file():
        raise HeadFileError(f"{path}: no such file.")
    try:
        zf = zipfile.ZipFile(path)
        manifest = json.loads(zf.read("manifest.json"))
    except zipfile.BadZipFile as exc:
        raise HeadFileError(f"{path} is not a Head Shop head file (not a zip archive: {exc}).") from exc
    except KeyError as exc:
        raise HeadFileError(f"{path} is a zip archive but not a Head Shop head file (no manifest.json).") from exc
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise HeadFileError(f"{path}: manifest.json is damaged ({exc}).") from exc
    if not isinstance(manifest, dict) or manifest.get("format") not in (FORMAT, "headshop-case"):
        raise HeadFileError(f"{path} is not a Head Shop head file (format {manifest.get('format')!r}).")
    version = manifest.get("version")
    if not isinstance(version, int) or version > VERSION:
        raise HeadFileError(f"{path} was written by a newer Head Shop (file version {version}, this version reads "
                            f"up to {VERSION}); update Head Shop to open it.")
    return manifest, zf


def load_head(path) -> HeadModel:
    """Read a head file; a damaged, foreign or newer file raises HeadFileError and builds nothing."""
    manifest, zf = read_manifest(path)
    with zf:
        return head_from_payload(manifest, zf, str(path))


def head_from_payload(manifest: dict, zf: zipfile.ZipFile, where: str = "head file") -> HeadModel:
    checks = manifest.get("sha256", {})

    def arr(key: str) -> np.ndarray:
        member = f"arrays/{key}.npy"
        try:
            raw = zf.read(member)
        except KeyError as exc:
            raise HeadFileError(f"{where} is damaged: {member} is missing.") from exc
        except (zipfile.BadZipFile, OSError, EOFError) as exc:
            raise HeadFileError(f"{where} is damaged: {member} cannot be read ({exc}).") from exc
        if checks.get(member) != hashlib.sha256(raw).hexdigest():
            raise HeadFileError(f"{where} is damaged: checksum of {member} does not match.")
        return np.load(io.BytesIO(raw), allow_pickle=False)

    try:
        meshes = {}
        for p in PARTS:
            info = manifest["parts"][p]
            data = {k: arr(f"{p}.data.{k}") for k in info.get("vertex_data", [])}
            mesh = Mesh(arr(f"{p}.vertices"), arr(f"{p}.faces"), info.get("name", p), data)
            if len(mesh.faces) and (mesh.faces.min() < 0 or mesh.faces.max() >= len(mesh.vertices)):
                raise HeadFileError(f"{where} is damaged: {p} faces refer to missing vertices.")
            meshes[p] = mesh
        sets = {}
        for layer in ("skin", "skull"):
            info = manifest[f"{layer}_landmarks"]
            pts = SurfacePoints(arr(f"landmarks.{layer}.triangles"), arr(f"landmarks.{layer}.barycentric"))
            sets[layer] = LandmarkSet(list(info["names"]), pts, list(info["meshes"]))
            labels = np.asarray(sets[layer].meshes)
            for part in set(sets[layer].meshes):
                if part not in meshes:
                    raise HeadFileError(f"{where} is damaged: {layer} landmarks lie on unknown part {part!r}.")
                on_part = pts.triangles[labels == part]
                if len(on_part) and (on_part.min() < 0 or on_part.max() >= len(meshes[part].faces)):
                    raise HeadFileError(f"{where} is damaged: {layer} landmarks refer to missing triangles.")
        muscles = []
        for i, m in enumerate(manifest["muscles"]):
            muscles.append(Muscle(
                name=m["name"], kind=m["kind"], bone=m["bone"], rows=int(m["rows"]), cols=int(m["cols"]),
                grid=SurfacePoints(arr(f"muscle{i}.grid.triangles"), arr(f"muscle{i}.grid.barycentric")),
                depth=float(m["depth"]), insertion=arr(f"muscle{i}.insertion"),
                insertion_weights=arr(f"muscle{i}.insertion_weights"), merged_with=list(m["merged_with"]),
                fibres=arr(f"muscle{i}.fibres"), origin=arr(f"muscle{i}.origin"), centre=arr(f"muscle{i}.centre"),
                extra=dict(m.get("extra", {}))))
        return HeadModel(
            **meshes, skin_landmarks=sets["skin"], skull_landmarks=sets["skull"], pairs=dict(manifest["pairs"]),
            feature_mesh=arr("feature_mesh"), muscles=muscles, jaw_hinge=arr("jaw_hinge"),
            eye_centres=arr("eye_centres"), thickness_scale=dict(manifest.get("thickness_scale", {})),
            metadata=dict(manifest.get("metadata", {})), standard_to_scan=arr("standard_to_scan"),
            skin_fields={k: arr(f"skin_field.{k}") for k in manifest.get("skin_fields", [])},
            landmark_status=dict(manifest.get("landmark_status", {})))
    except HeadFileError:
        raise
    except (KeyError, TypeError, ValueError) as exc:
        raise HeadFileError(f"{where} is damaged or incomplete: {type(exc).__name__}: {exc}.") from exc
