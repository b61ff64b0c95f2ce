"""The expression library: JSON poses keyed by muscle names in resources/expressions/, one file per expression.

File format: {"name": "smile", "description": "...", "muscles": {"zygomaticus_major_r": 0.8, ...},
"jaw": 0.0, "centres": {"orbicularis_oris_upper": 0.3}}. Because every derived head keeps the reference's muscle
names, one file animates them all.
"""
from __future__ import annotations

import json
from pathlib import Path

from workbench.core.errors import InputError
from workbench.core.paths import resource_path
from workbench.core.simulation.keyframes import Pose, Timeline


def expressions_dir() -> Path:
    return resource_path("expressions")


def list_expressions() -> list:
    return sorted(p.stem for p in expressions_dir().glob("*.json"))


def _normalise(name: str) -> str:
    return name.strip().lower().replace(" ", "_").replace("-", "_").replace("/", "")


def load_expression(spec: str) -> Pose:
    """A library name (``smile``, ``broad smile``, ``viseme_o``) or the path of a JSON file."""
    path = Path(spec)
    if not (path.suffix == ".json" and path.is_file()):
        path = expressions_dir() / f"{_normalise(spec)}.json"
        if not path.is_file():
            raise InputError(f"unknown expression {spec!r}; the library has: {', '.join(list_expressions())} "
                             "(or give the path of a .json expression file).")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise InputError(f"expression file {path} cannot be read as JSON ({exc}).") from None
    return pose_from_dict(data, where=str(path))


def pose_from_dict(data: dict, where: str = "expression") -> Pose:
    if not isinstance(data, dict) or not isinstance(data.get("muscles", {}), dict) \
            or not isinstance(data.get("centres", {}), dict):
        raise InputError(f"{where}: an expression is a JSON object with a 'muscles' table (name → contraction).")
    unknown = set(data) - {"name", "description", "muscles", "jaw", "centres"}
    if unknown:
        raise InputError(f"{where}: unknown keys {sorted(unknown)}; allowed: name, description, muscles, jaw, "
                         "centres.")
    return Pose(dict(data.get("muscles", {})), data.get("jaw", 0.0), dict(data.get("centres", {})),
                str(data.get("name", Path(where).stem)))


def load_keyframes(path) -> Timeline:
    """A keyframe file: {"keyframes": [{"time": 0.0, "expression": "neutral"},
    {"time": 0.25, "expression": "viseme_o", "jaw": 10}, {"time": 0.5, "muscles": {...}}, ...]}.

    Each keyframe is a library expression (or none), overridden by its own muscles / jaw / centres.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise InputError(f"keyframe file {path} cannot be read as JSON ({exc}).") from None
    frames = data.get("keyframes") if isinstance(data, dict) else None
    if not isinstance(frames, list) or not frames:
        raise InputError(f"{path}: a keyframe file is a JSON object with a non-empty 'keyframes' list.")
    times, poses = [], []
    for k, item in enumerate(frames):
        where = f"{path}, keyframe {k}"
        if not isinstance(item, dict) or not isinstance(item.get("time"), (int, float)):
            raise InputError(f"{where}: each keyframe needs a 'time' in seconds.")
        unknown = set(item) - {"time", "expression", "muscles", "jaw", "centres"}
        if unknown:
            raise InputError(f"{where}: unknown keys {sorted(unknown)}; allowed: time, expression, muscles, jaw, "
                             "centres.")
        base = load_expression(item["expression"]) if "expression" in item else Pose(name=f"keyframe {k}")
        own = pose_from_dict({key: item[key] for key in ("muscles", "jaw", "centres") if key in item}, where)
        poses.append(base.overridden(own.muscles, item.get("jaw"), own.centres))
        times.append(float(item["time"]))
    return Timeline(times, poses)
