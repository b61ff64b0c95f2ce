"""The user's config folder and the recent files list (a JSON file in it)."""
from __future__ import annotations

import json
import os
from pathlib import Path

from workbench.core.io.atomic import atomic_open

MAX_RECENT = 10


def config_dir() -> Path:
    """``$HEADSHOP_CONFIG_DIR``, else ``$XDG_CONFIG_HOME/headshop`` (``~/.config/headshop``); created on use."""
    env = os.environ.get("HEADSHOP_CONFIG_DIR")
    if env:
        root = Path(env)
    else:
        root = Path(os.environ.get("XDG_CONFIG_HOME") or Path.home() / ".config") / "headshop"
    root.mkdir(parents=True, exist_ok=True)
    return root


def _recent_file() -> Path:
    return config_dir() / "recent.json"


def recent_files(existing_only: bool = True) -> list[Path]:
    """Most recent first; a missing or damaged list reads as empty (it is only a convenience)."""
    try:
        items = json.loads(_recent_file().read_text(encoding="utf-8")).get("recent", [])
    except (OSError, ValueError, AttributeError):
        return []
    paths = [Path(p) for p in items if isinstance(p, str)]
    return [p for p in paths if p.is_file()] if existing_only else paths


def add_recent(path) -> list[Path]:
    path = Path(path).resolve()
    items = [path] + [p for p in recent_files(existing_only=False) if p != path]
    items = items[:MAX_RECENT]
    with atomic_open(_recent_file(), "w", encoding="utf-8") as fh:
        json.dump({"recent": [str(p) for p in items]}, fh, indent=1)
    return items


def clear_recent() -> None:
    with atomic_open(_recent_file(), "w", encoding="utf-8") as fh:
        json.dump({"recent": []}, fh)
