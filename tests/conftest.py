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
    from workbench.core.reference.heads import load_reference

    return load_reference("f")


def pytest_sessionfinish(session, exitstatus):
    """Release every VTK window while the virtual display still exists: pytest-xvfb stops Xvfb after this, and an X
    connection closed after its server has gone makes Xlib end the process with status 1."""
    import gc
    import sys

    if "pyvista" in sys.modules:
        sys.modules["pyvista"].close_all()
    gc.collect()
