"""An age series written as the file its name asks for: a video (.mp4, .gif) or a GLB with one morph target per age."""
from __future__ import annotations

from pathlib import Path

from workbench.core.model.head import HeadModel
from workbench.report.export_media import write_age_video
from workbench.report.export_meshes import write_age_series_glb

VIDEO_SUFFIXES = (".mp4", ".gif")


def write_age_series(heads: dict[float, HeadModel], path) -> Path:
    """``heads``: target age (years) -> head, written youngest first; returns the file written."""
    path = Path(path)
    ages = sorted(heads)
    ordered = [heads[a] for a in ages]
    if path.suffix.lower() in VIDEO_SUFFIXES:
        return write_age_video(ordered, path)
    write_age_series_glb(ordered, path, names=[f"age {a:g}" for a in ages])
    return path
