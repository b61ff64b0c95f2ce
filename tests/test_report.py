"""The PDF report: every section present (pdftotext), pages rendered (pdftoppm), missing steps said, templates,
atomic writes."""
from __future__ import annotations

import importlib.metadata as md
import shutil
import subprocess

import numpy as np
import pytest

from workbench.cli import main
from workbench.core.errors import InputError
from workbench.core.headfile import save_head
from workbench.document import Case, PlaceLandmark, SetParameter, head_sha256
from workbench.report.pdf import build_report

pytestmark = pytest.mark.skipif(not (shutil.which("pdftotext") and shutil.which("pdftoppm")),
                                reason="poppler-utils (pdftotext, pdftoppm) are not installed")

SECTIONS = ("Case identification", "Inputs and their SHA-256", "Method", "References", "Pictures of the head",
            "Uncertainty of the aged face", "Landmarks placed on the scan", "Landmarks of the current head",
            "Measurements", "Fit quality", "Scan-to-skin distance map", "Audit log", "Examiner")


def pdf_text(path) -> str:
    return subprocess.run(["pdftotext", "-layout", str(path), "-"], check=True, capture_output=True,
                          text=True).stdout


def pdf_pages(path, folder, dpi: int = 50) -> list:
    subprocess.run(["pdftoppm", "-r", str(dpi), "-png", str(path), str(folder / "page")], check=True)
    return sorted(folder.glob("page-*.png"))


@pytest.fixture(scope="module")
def reference_report(tmp_path_factory):
    """The report of a case holding only the reference head (no scan, no fit, no aging)."""
    from workbench.core.resources import load_reference

    folder = tmp_path_factory.mktemp("report")
    case = Case.from_head(load_reference("f"), "reference")
    for cmd in (SetParameter("info.case_number", "HS-2026-0042"), SetParameter("info.examiner", "Dr. Zoë Brandt"),
                SetParameter("info.notes", "Reference head only; no scan yet."), SetParameter("age", 25),
                PlaceLandmark("prn", [10.25, 20.5, 30.75])):
        cmd.do(case)
    path = build_report(case, folder / "report.pdf")
    return case, path, folder


def test_reference_only_report_has_every_section_and_says_what_is_missing(reference_report):
    case, path, _ = reference_report
    text = pdf_text(path)
    for title in SECTIONS:
        assert title in text, title
    assert "HS-2026-0042" in text and "Dr. Zoë Brandt" in text and "Reference head only" in text
    assert "No fit" in text and "No aging" in text and "No scan" in text
    assert head_sha256(case.head) in text.replace("\n", "").replace(" ", "")
    assert "Kähler K, Haber J, Yamauchi H, Seidel H-P (2002)" in text
    assert "Weinberg SM et al. (2016)" in text             # the default norm tables' sources are cited
    assert "10.25" in text and "placed" in text             # the landmark placed on the scan
    assert "headshop replay CASE" in text
    # Every skin landmark of the head is listed with its position.
    pos = case.head.landmark_positions()
    assert f"{pos['prn'][2]:.2f}" in text and "gonion_r" in text


def test_report_pages_show_pictures(reference_report):
    from PIL import Image

    _, path, folder = reference_report
    pages = pdf_pages(path, folder)
    assert len(pages) >= 3
    skin = []
    for p in pages:
        rgb = np.asarray(Image.open(p).convert("RGB")).astype(int)
        skin.append(((rgb[..., 0] > 150) & (rgb[..., 1] > 100) & (rgb[..., 0] - rgb[..., 2] > 40)).mean())
    # One page carries the rendered faces (skin-coloured pixels); the text pages have next to none.
    best = int(np.argmax(skin))
    assert skin[best] > 0.03 and all(s < skin[best] / 4 for k, s in enumerate(skin) if k != best)


def test_report_of_head_file_from_the_cli(reference_head, tmp_path):
    head = reference_head
    head.metadata["age"] = 30.0
    save_head(head, tmp_path / "h.head")
    out = tmp_path / "r.pdf"
    assert main(["report", str(tmp_path / "h.head"), "-o", str(out), "--no-pictures", "--quiet"]) == 0
    text = pdf_text(out)
    assert "Current age 30 years" in " ".join(text.split())
    assert "pictures were switched off" in text
    squashed = "".join(text.split())                               # table cells wrap long paths and hashes
    assert "/h.head" in squashed                                   # the input head file and its SHA-256
    from workbench.document.audit import file_sha256

    assert file_sha256(tmp_path / "h.head") in squashed


def test_templates_choose_sections(reference_head, tmp_path):
    case = Case.from_head(reference_head)
    brief = pdf_text(build_report(case, tmp_path / "b.pdf", template="brief", pictures=False))
    assert "Head Shop case summary" in brief and "Landmarks of the current head" not in brief
    tpl = tmp_path / "court.json"
    tpl.write_text('{"title": "Expert opinion annex", "sections": ["identification", "audit", "signature"]}')
    text = pdf_text(build_report(case, tmp_path / "c.pdf", template=str(tpl), pictures=False))
    assert "Expert opinion annex" in text and "Audit log" in text and "Method" not in text
    with pytest.raises(InputError, match="unknown report template"):
        build_report(case, tmp_path / "d.pdf", template="nonesuch")
    assert not (tmp_path / "d.pdf").exists()


def test_template_from_a_plugin_entry_point(reference_head, tmp_path, monkeypatch):
    from workbench import plugins

    (tmp_path / "hs_court_plugin.py").write_text(
        "from workbench.report.templates import Template\n"
        "def register(registry):\n"
        "    registry.add_report_template('court', lambda: Template('court', 'Court annex', "
        "('identification', 'method')))\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    plugins.reload([md.EntryPoint("court", "hs_court_plugin:register", "headshop.report_templates")])
    try:
        text = pdf_text(build_report(Case.from_head(reference_head), tmp_path / "p.pdf", template="court",
                                     pictures=False))
    finally:
        plugins.reload()
    assert "Court annex" in text and "Method" in text and "Audit log" not in text


def test_interrupted_report_leaves_the_old_file(reference_head, tmp_path, monkeypatch):
    from reportlab.platypus import SimpleDocTemplate

    out = tmp_path / "r.pdf"
    out.write_bytes(b"%PDF old report")

    def failing(self, *a, **k):
        with open(self.filename, "wb") as fh:
            fh.write(b"%PDF-1.4 half")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(SimpleDocTemplate, "build", failing)
    with pytest.raises(OSError):
        build_report(Case.from_head(reference_head), out, pictures=False)
    assert out.read_bytes() == b"%PDF old report"
    assert [p.name for p in tmp_path.iterdir()] == ["r.pdf"]


def test_unwritable_report_path_is_a_clear_error(reference_head, tmp_path):
    assert main(["report", "reference", "-o", str(tmp_path / "no" / "r.pdf")]) == 1
    with pytest.raises(InputError, match="does not exist"):
        build_report(Case.from_head(reference_head), tmp_path / "no" / "r.pdf", pictures=False)
