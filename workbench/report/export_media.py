"""Pictures and videos for export: a PNG at a chosen resolution, a turntable, an age-series video
(drawn by workbench.render)."""
from __future__ import annotations

import re
from pathlib import Path

from workbench.core.errors import InputError

SIZE_LIMITS = (16, 8192)     # pixels per side: a picture under 16 px shows nothing; 8192 is beyond any print need


def parse_size(text: str) -> tuple[int, int]:
    """(width, height) in pixels from ``WIDTHxHEIGHT`` (``1600x1200``, x or X) or one number for a square.

    The one size parser of the CLI and the exports: digits only, each side within SIZE_LIMITS.
    """
    match = re.fullmatch(r"(\d+)(?:[xX](\d+))?", str(text).strip())
    if not match:
        raise InputError(f"picture size {text!r} is not WIDTHxHEIGHT in pixels (for example 1600x1200, or 1024 "
                         "for a square).")
    width = int(match.group(1))
    height = int(match.group(2) or width)
    low, high = SIZE_LIMITS
    if not (low <= width <= high and low <= height <= high):
        raise InputError(f"picture size {text!r}: width and height must be between {low} and {high} pixels "
                         "(WIDTHxHEIGHT, for example 1600x1200).")
    return width, height


def write_png(head, path, size=(1600, 1600), view="front", landmarks=False, skull=False) -> Path:
    from workbench.render.pictures import render_head

    render_head(head, path, view=view, size=size, landmarks=landmarks, skull=skull)
    return Path(path)


def write_turntable(head, path, size=(480, 480), frames: int = 36) -> Path:
    from workbench.render.pictures import render_turntable

    return render_turntable(head, path, frames=frames, size=size)


def write_age_video(heads: list, path, size=(480, 480)) -> Path:
    """``heads``: [(age, head)] or heads (at their metadata ages), in the order to show."""
    from workbench.render.pictures import render_age_series
    from workbench.report.export_meshes import age_pairs

    heads = age_pairs(heads)
    if len(heads) < 2:
        raise InputError("an age-series video needs the current head and at least one aged head.")
    return render_age_series([h for _, h in heads], path, ages=[a for a, _ in heads], size=size)
