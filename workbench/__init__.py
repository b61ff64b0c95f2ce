"""Head Shop: animated head models with anatomical structure (Kähler et al. 2002)."""
from importlib.metadata import PackageNotFoundError
from importlib.metadata import version as _version

# The version is written once, in pyproject.toml; the installed package's metadata carries it here (and so into
# `headshop --version`, the window title, head files, case files and the audit log).
try:
    __version__ = _version("headshop")
except PackageNotFoundError:
    raise ImportError(
        "the workbench package is imported, but Head Shop is not installed in this Python (its version comes from "
        "the installed package's metadata): run `bash tools/headshop-test` in the repository (it creates .venv), "
        "or `pip install -e .` there, then use .venv/bin/python.") from None

SOFTWARE_NAME = "Head Shop"
