"""Pictures and videos for export: a PNG at a chosen resolution, a turntable, an age-series video
(drawn by workbench.render)."""
from __future__ import annotations

from pathlib import Path

from workbench.core.errors import InputError


def parse_size(text: str) -> tuple[int, int]:
    """``1600x1200`` or ``1024`` (square) → (width, height)."""
    try:
        parts = [int(x) for x in str(text).lower().split("x")]
    except ValueError:
        raise InputError(f"picture size {text!r}: write WIDTHxHEIGHT, e.g. 1600x1200.") from None
    if len(parts) == 1:
        parts *= 2
    if len(parts) != 2 or min(parts) < 16 or max(parts) > 8192:
        raise InputError(f"picture size {text!r}: two numbers between 16 and 8192, e.g. 1600x1200.")
    return parts[0], parts[1]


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
