"""Where the shipped data lives: resources/ beside the package, or ``$HEADSHOP_RESOURCES``."""
from __future__ import annotations

import os
from pathlib import Path

from workbench.core.errors import HeadShopError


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
