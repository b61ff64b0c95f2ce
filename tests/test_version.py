"""One version source: pyproject.toml, read back through the installed package's metadata everywhere it shows."""
from __future__ import annotations

import json
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

import workbench
from workbench.cli import main

PYPROJECT = Path(__file__).resolve().parents[1] / "pyproject.toml"


def _written_version() -> str:
    return tomllib.loads(PYPROJECT.read_text(encoding="utf-8"))["project"]["version"]


def test_the_package_version_is_the_one_written_in_pyproject():
    assert workbench.__version__ == _written_version()


def test_headshop_version_prints_it(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0
    assert capsys.readouterr().out.strip() == f"headshop {_written_version()}"


def test_head_and_case_files_record_it(tmp_path, reference_head):
    from workbench.core.io.headfile import save_head
    from workbench.document.case import Case
    from workbench.document.casefile import write_case

    head_path = save_head(reference_head, tmp_path / "ref.head")
    case_path = write_case(Case.from_head(reference_head, source="reference"), tmp_path / "ref.hcase")
    for path in (head_path, case_path):
        with zipfile.ZipFile(path) as zf:
            manifest = json.loads(zf.read("manifest.json"))
        assert manifest["software"] == f"headshop {_written_version()}", path


def test_an_uninstalled_package_says_how_to_install_it():
    code = ("import importlib.metadata as m\n"
            "def missing(name): raise m.PackageNotFoundError(name)\n"
            "m.version = missing\n"
            "import workbench\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode != 0
    assert "not installed" in done.stderr and "pip install -e ." in done.stderr
