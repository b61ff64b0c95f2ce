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
from workbench.document import Case, PlaceLandmark, SetParameter, head_sha256, save_case
from workbench.report.pdf import build_report

pytestmark = pytest.mark.skipif(not (shutil.which("pdftotext") and shutil.which("pdftoppm")),
                                reason="poppler-utils (pdftotext, pdftoppm) are not installed")

SECTIONS = ("Case identification", "Inputs and their SHA-256", "Method", "References", "Pictures of the head",
            "Uncertainty of the aged face", "Landmarks placed on the scan", "Landmarks of the current head",
            "Measurements", "Fit quality", "Scan-to-skin distance map", "Audit log", "Examiner")


def build_fitted_case(folder, iterations: int = 3, samples: int = 4) -> Case:
    """A typical case: a synthetic face scan made from the reference head (smooth warp, cropped to the face),
    eight landmarks placed at their true positions, the reference fitted to it, aged 25 → 12 with samples."""
    from workbench.core.geometry.mesh import Mesh
    from workbench.core.geometry.warp import ThinPlateSpline
    from workbench.core.io.meshio import write_mesh
    from workbench.core.reference.heads import load_reference
    from workbench.document import ApplyOutcome
    from workbench.document.operations import run_age, run_fit

    ref = load_reference("f")
    lms = ref.skin_landmark_positions()
    src = np.array(list(lms.values()))
    truth = ThinPlateSpline(src, src * 1.04 + np.random.default_rng(7).normal(0, 1.5, src.shape), smoothing=1.0)
    v = truth.transform(ref.skin.vertices)
    front = ref.skin.vertices[:, 2] > np.percentile(ref.skin.vertices[:, 2], 40)
    faces = ref.skin.faces[front[ref.skin.faces].all(axis=1)]
    used, inverse = np.unique(faces, return_inverse=True)
    write_mesh(Mesh(v[used], inverse.reshape(-1, 3), "synthetic face"), folder / "scan.ply")
    case = Case.from_scan(folder / "scan.ply")
    for cmd in [PlaceLandmark(n, truth.transform(lms[n][None])[0]) for n in
                ("prn", "ex_r", "ex_l", "ch_r", "ch_l", "sn", "n", "pg")] + [
            SetParameter("info.case_number", "HS-2026-0107"), SetParameter("age", 25),
            SetParameter("target_ages", [12]), SetParameter("aging.samples", samples)]:
        cmd.do(case)
    ApplyOutcome(run_fit(case, iterations=iterations)).do(case)
    ApplyOutcome(run_age(case, 12.0)).do(case)
    return case


def pdf_text(path) -> str:
    return subprocess.run(["pdftotext", "-layout", str(path), "-"], check=True, capture_output=True,
                          text=True).stdout


def pdf_pages(path, folder, dpi: int = 50) -> list:
    subprocess.run(["pdftoppm", "-r", str(dpi), "-png", str(path), str(folder / "page")], check=True)
    return sorted(folder.glob("page-*.png"))


@pytest.fixture(scope="module")
def reference_report(tmp_path_factory):
    """The report of a case holding only the reference head (no scan, no fit, no aging)."""
    from workbench.core.reference.heads import load_reference

    folder = tmp_path_factory.mktemp("report")
    case = Case.from_head(load_reference("f"), "reference")
    for cmd in (SetParameter("info.case_number", "HS-2026-0042"), SetParameter("info.examiner", "Dr. Zoë Brandt"),
                SetParameter("info.notes", "Reference head only; no scan yet."), SetParameter("age", 25),
                PlaceLandmark("prn", [10.25, 20.5, 30.75])):
        cmd.do(case)
    path = build_report(case, folder / "report.pdf", pictures=False)   # pictures: see the fitted report
    return case, path, folder


def test_reference_only_report_has_every_section_and_says_what_is_missing(reference_report):
    case, path, _ = reference_report
    text = pdf_text(path)
    for title in SECTIONS:
        assert title in text, title
    assert "HS-2026-0042" in text and "Dr. Zoë Brandt" in text and "Reference head only" in text
    assert "No fit" in text and "No aging" in text and "No scan" in text
    squashed = "".join(text.split())
    assert head_sha256(case.head) in squashed
    from workbench.core.reference.heads import reference_head_path
    from workbench.document.audit import file_sha256

    assert file_sha256(reference_head_path("f")) in squashed            # the bundled files used, hashed
    assert file_sha256(reference_head_path("f").parents[1] / "norms" / "facial_weinberg2016.csv") in squashed
    assert "Kähler K, Haber J, Yamauchi H, Seidel H-P (2002)" in text
    assert "Weinberg SM et al. (2016)" in text             # the default norm tables' sources are cited
    assert "10.25" in text and "placed" in text             # the landmark placed on the scan
    assert "no pictures: pictures were switched off" in text
    assert "headshop replay CASE" in text
    # Every skin landmark of the head is listed with its position.
    pos = case.head.landmark_positions()
    assert f"{pos['prn'][2]:.2f}" in text and "gonion_r" in text


def test_report_pages_show_pictures(fitted_report):
    from PIL import Image

    _, path, folder = fitted_report
    pages = pdf_pages(path, folder)
    assert len(pages) >= 5
    skin = []
    for p in pages:
        rgb = np.asarray(Image.open(p).convert("RGB")).astype(int)
        skin.append(((rgb[..., 0] > 150) & (rgb[..., 1] > 100) & (rgb[..., 0] - rgb[..., 2] > 40)).mean())
    # The page of the rendered faces is full of skin-coloured pixels; the table pages have next to none.
    best = int(np.argmax(skin))
    assert skin[best] > 0.05 and sorted(skin)[len(skin) // 2] < skin[best] / 10


@pytest.fixture(scope="module")
def fitted_report(tmp_path_factory):
    folder = tmp_path_factory.mktemp("fitted")
    case = build_fitted_case(folder, iterations=1, samples=2)      # fewer than typical: the suite stays fast
    path = save_case(case, folder / "case.hcase")
    assert main(["report", str(path), "-o", str(folder / "report.pdf"), "--quiet"]) == 0
    return case, folder / "report.pdf", folder


def test_fitted_and_aged_report_has_every_section_filled(fitted_report):
    case, path, folder = fitted_report
    text = pdf_text(path)
    flat = " ".join(text.split())
    for title in SECTIONS:
        assert title in text, title
    assert "No fit" not in text and "No aging" not in text and "HS-2026-0107" in text
    assert case.scan.sha256 in "".join(text.split())                     # the scan's SHA-256
    assert "Measurements, age 25 → 12 years" in flat
    assert "Dentition at 12 y (ADA eruption charts): permanent 24" in flat and "unerupted 2 (17, 27)" in flat
    assert "current age 25 y, frontal" in flat and "age 12 y, right profile" in flat
    assert "uncertainty at age 12 y, frontal" in flat and "scan-to-skin distance, frontal" in flat
    assert flat.count("colour scale:") == 2 and "mm" in flat
    d = case.fitted.skin_fields["scan_distance"]
    assert f"skin → scan: median (mm) {np.nanmedian(d):.3f}" in flat
    # Each hard measurement row shows its target and achieved value with the error between them.
    hard = [m for m in case.aging_metrics[12.0]["measurements"] if m.get("hard") and m.get("achieved")]
    m = hard[0]
    assert f"{m['target']:.2f} {m['achieved']:.2f} {m['achieved'] - m['target']:.2f}".replace("-0.00", "0.00") \
        in flat
    assert "fit scan=" in flat and "age sex=f, from_age=25" in flat       # the audit log with parameters


def test_fitted_case_replays_to_the_same_heads(fitted_report):
    from workbench.document.replay import replay

    case, _, _ = fitted_report
    report = replay(case)
    assert [o.operation for o in report.operations] == ["fit", "age"]
    assert report.all_reproduced, report.summary()


def test_report_of_a_head_file_written_by_headshop_age(tmp_path):
    from workbench.document.audit import file_sha256

    assert main(["age", "reference", "--to", "8", "-o", str(tmp_path / "h.head")]) == 0
    out = tmp_path / "r.pdf"
    assert main(["report", str(tmp_path / "h.head"), "-o", str(out), "--no-pictures", "--quiet"]) == 0
    text = pdf_text(out)
    flat = " ".join(text.split())
    assert "Current age 8 years" in flat and "pictures were switched off" in flat
    assert "the head file was aged by a headshop command from 25.0 to 8.0 years" in flat
    assert "age (recorded" in flat and "in the head file)" in flat     # the age step, from its metadata
    squashed = "".join(text.split())                               # table cells wrap long paths and hashes
    assert "/h.head" in squashed and file_sha256(tmp_path / "h.head") in squashed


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
    from workbench.core.io import registry as plugins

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


def test_cancelled_report_writes_nothing(reference_head, tmp_path):
    from workbench.core.errors import Cancelled

    seen = []
    with pytest.raises(Cancelled):
        build_report(Case.from_head(reference_head), tmp_path / "r.pdf", pictures=False,
                     progress=lambda f, m: seen.append(m), cancel=lambda: len(seen) >= 1)
    assert seen == ["gathering the case"] and list(tmp_path.iterdir()) == []
