"""Reports of any size (issue 16 item 7): long notes do not break the layout, and every word is in the PDF."""
import shutil
import subprocess

import pytest

from workbench.core.reference.heads import load_reference
from workbench.document.case import Case
from workbench.report.pdf import build_report


@pytest.mark.parametrize("words", [600, 3000])
def test_long_notes_are_printed_whole(tmp_path, words):
    case = Case.from_head(load_reference("f"), "reference")
    text = " ".join(f"w{i}" for i in range(words)) + " <last> & done"
    case.info.notes = text
    path = build_report(case, tmp_path / "r.pdf", pictures=False)
    assert path.stat().st_size > 1000
    if shutil.which("pdftotext") is None:
        pytest.skip("pdftotext (poppler-utils) is not installed")
    out = subprocess.run(["pdftotext", str(path), "-"], capture_output=True, text=True, check=True).stdout
    assert f"w{words - 1}" in out and "<last> & done" in out
