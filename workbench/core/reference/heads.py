"""The bundled reference heads (adult, age 25): resources/reference/reference_{f,m}.head."""
from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from workbench.core.errors import HeadShopError
from workbench.core.io.headfile import load_head
from workbench.core.paths import resource_path


def reference_head_path(sex: str = "f") -> Path:
    path = resource_path("reference", f"reference_{sex}.head")
    if not path.is_file():
        raise HeadShopError(f"the bundled reference head for sex {sex!r} is missing ({path}); rebuild it with "
                            "`python tools/build_reference_head.py`.")
    return path


@lru_cache(maxsize=4)
def _cached_reference(sex: str):
    return load_head(reference_head_path(sex))


def load_reference(sex: str = "f"):
    """A fresh copy of the bundled reference head (adult, age 25)."""
    return _cached_reference(sex).copy()


def load_head_or_reference(spec: str):
    """``reference`` (or ``reference:m``) gives the bundled head; anything else is read as a head file."""
    if spec == "reference" or spec.startswith("reference:"):
        sex = spec.split(":", 1)[1] if ":" in spec else "f"
        return load_reference(sex)
    return load_head(spec)
