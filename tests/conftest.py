"""Shared fixtures: the ../shared reference data (skipped when absent) and the bundled reference head."""
from __future__ import annotations

from pathlib import Path

import pytest

SHARED = Path(__file__).resolve().parents[1].parent / "shared"


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    if not (SHARED / "data").is_dir():
        pytest.skip("../shared reference data is not present")
    return SHARED


@pytest.fixture(scope="session")
def scans_dir(shared_dir) -> Path:
    return shared_dir / "data" / "scans"


@pytest.fixture(scope="session")
def norms_dir(shared_dir) -> Path:
    return shared_dir / "data" / "norms"


@pytest.fixture()
def reference_head():
    """A fresh copy of the bundled reference head (female, age 25)."""
    from workbench.core.resources import load_reference

    return load_reference("f")
