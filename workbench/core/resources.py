"""Where the shipped data lives (resources/ beside the package), and the bundled reference head."""
from __future__ import annotations

import os
from functools import lru_cache
from pathlib import Path

from .errors import HeadShopError


def resources_dir() -> Path:
    """``$HEADSHOP_RESOURCES`` if set, else the ``resources/`` folder of the source tree."""
    env = os.environ.get("HEADSHOP_RESOURCES")
    root = Path(env) if env else Path(__file__).resolve().parents[2] / "resources"
    if not root.is_dir():
        raise HeadShopError(f"Head Shop's resources folder is missing ({root}); reinstall Head Shop from its "
                            "source tree (pip install -e .) or set HEADSHOP_RESOURCES.")
    return root


def resource_path(*parts: str) -> Path:
    return resources_dir().joinpath(*parts)


def reference_head_path(sex: str = "f") -> Path:
    path = resource_path("reference", f"reference_{sex}.head")
    if not path.is_file():
        raise HeadShopError(f"the bundled reference head for sex {sex!r} is missing ({path}); rebuild it with "
                            "`python tools/build_reference_head.py`.")
    return path


@lru_cache(maxsize=4)
def _cached_reference(sex: str):
    from .headfile import load_head

    return load_head(reference_head_path(sex))


def load_reference(sex: str = "f"):
    """A fresh copy of the bundled reference head (adult, age 25)."""
    return _cached_reference(sex).copy()


def load_head_or_reference(spec: str):
    """``reference`` (or ``reference:m``) gives the bundled head; anything else is read as a head file."""
    if spec == "reference" or spec.startswith("reference:"):
        sex = spec.split(":", 1)[1] if ":" in spec else "f"
        return load_reference(sex)
    from .headfile import load_head

    return load_head(spec)
