"""Honest scale (issue 15 item 4): a head whose size was estimated says so in measure, age, their JSON and the
report, and a size z-score beyond ±4 comes with a warning naming its likely causes."""
import json

import numpy as np
import pytest

from workbench.cli import main
from workbench.core.errors import InputError
from workbench.core.geometry.warp import SimilarityWarp
from workbench.core.io.headfile import save_head
from workbench.core.reference.heads import load_reference
from workbench.document.case import Case
from workbench.report.content import identification


def _estimated_head(tmp_path, shrink: float = 1.0):
    head = load_reference("f")
    if shrink != 1.0:
        pts = head.skin.vertices[:50]
        head = head.warped(SimilarityWarp(pts, pts * shrink))
    head.metadata = {**head.metadata, "fit": {"scale_known": False, "iterations": 3}}
    path = tmp_path / "h.head"
    save_head(head, path)
    return head, path


def test_measure_and_its_json_say_the_scale_was_estimated(tmp_path, capsys):
    _, path = _estimated_head(tmp_path)
    assert main(["measure", str(path), "--json", str(tmp_path / "m.json")]) == 0
    assert "SCALE ESTIMATED" in capsys.readouterr().err
    doc = json.loads((tmp_path / "m.json").read_text())
    assert doc["scale_estimated"] is True and all(m["scale_estimated"] for m in doc["measurements"])


class _Widened:
    """The head twice as wide, as a wrong unit on one axis would leave it."""

    def transform(self, points):
        return np.asarray(points, float) * (2.0, 1.0, 1.0)


def test_a_size_beyond_four_sd_is_warned_with_its_likely_causes(tmp_path, capsys):
    # a uniform error of size is undone by the norm-based sizing; a head twice as wide as it is high keeps its
    # widths and heights a factor 2 apart at any common scale: one of them is far beyond 4 SD on any head
    head = load_reference("f").warped(_Widened())
    head.metadata = {**head.metadata, "fit": {"scale_known": False, "iterations": 3}}
    save_head(head, path := tmp_path / "h.head")
    assert main(["measure", str(path)]) == 0
    err = capsys.readouterr().err
    assert "beyond ±4 SD" in err and "the estimated scale" in err


def test_age_and_the_report_carry_the_mark(tmp_path, capsys):
    head, path = _estimated_head(tmp_path)
    assert main(["age", str(path), "--to", "20", "-o", str(tmp_path / "a.head"), "--metrics",
                 str(tmp_path / "a.json"), "--no-shape-prior"]) == 0
    assert "SCALE ESTIMATED" in capsys.readouterr().err
    assert json.loads((tmp_path / "a.json").read_text())["scale_estimated"] is True
    assert dict(identification(Case.from_head(head, str(path))))["Scale"].startswith("ESTIMATED")
    assert dict(identification(Case.from_head(load_reference("f"), "reference")))["Scale"] == "known"


def _unknown_size(sex: str, factor: float):
    """The reference of ``sex`` at an arbitrary size, as a fit of a scan without a unit leaves it."""
    head = load_reference(sex)
    pts = head.skin.vertices[:50]
    head = head.warped(SimilarityWarp(pts, pts * factor))
    head.metadata = {**head.metadata, "fit": {"scale_known": False}}
    return head


def _circumference(head) -> float:
    from workbench.core.anthropometry.measure import measure_head
    from workbench.core.anthropometry.norms import load_norms

    return next(v.value for v in measure_head(head, load_norms()) if v.id == "head-circumference")


def test_an_unknown_scale_is_sized_from_the_norms_of_the_stated_age_and_sex_not_the_reference():
    """The female and the male reference fitted to one scan of unknown unit came out at their own sizes; sized
    from the norms of the one stated sex and age they agree within a few percent, and stay marked estimated."""
    from workbench.core.anthropometry.measure import scale_estimated
    from workbench.core.anthropometry.norms import load_norms
    from workbench.core.anthropometry.scale import size_head

    norms = load_norms()
    f, m = _unknown_size("f", 0.83), _unknown_size("m", 1.0)
    before = _circumference(f) / _circumference(m)
    assert before < 0.85                                   # as the issue found: 459 vs 545 mm
    sized_f, note_f = size_head(f, norms, "m", 25)
    sized_m, _ = size_head(m, norms, "m", 25)
    after = _circumference(sized_f) / _circumference(sized_m)
    assert abs(after - 1.0) < 0.04, after
    assert scale_estimated(sized_f) and "norms (sex m, 25 y" in note_f
    assert sized_f.metadata["fit"]["scale_source"].startswith("scale estimated from the norms")
    # A five-year-old's norms make a smaller head than an adult's.
    child, _ = size_head(f, norms, "f", 5)
    adult, _ = size_head(f, norms, "f", 25)
    assert _circumference(child) < 0.95 * _circumference(adult)
    # The exports still overlay the scan: the scan frame of a skin point is unchanged.
    p = f.skin.vertices[10]
    q = sized_f.skin.vertices[10]
    to_scan = lambda mtx, x: (mtx @ np.append(x, 1.0))[:3]   # noqa: E731
    assert np.allclose(to_scan(f.standard_to_scan, p), to_scan(sized_f.standard_to_scan, q), atol=1e-6)


def test_a_known_distance_reproduces_the_scale():
    from workbench.core.anthropometry.measure import scale_estimated
    from workbench.core.anthropometry.norms import load_norms
    from workbench.core.anthropometry.scale import parse_known_distance, size_head

    true = load_reference("f")
    pos = true.landmark_positions()
    mm = float(np.linalg.norm(pos["en_r"] - pos["en_l"]))
    unknown = _unknown_size("f", 0.61)
    sized, note = size_head(unknown, load_norms(), "f", 25, parse_known_distance(f"en_r-en_l={mm:.2f}"))
    assert _circumference(sized) == pytest.approx(_circumference(true), rel=0.01)
    assert not scale_estimated(sized) and note.startswith(f"scale from known distance en_r-en_l={mm:.2f} mm")
    assert parse_known_distance("en_r-en_l=31.5") == ("en_r", "en_l", 31.5)
    assert parse_known_distance("ex_r:ex_l=88mm") == ("ex_r", "ex_l", 88.0)
    with pytest.raises(InputError, match="unknown landmark"):
        parse_known_distance("eye_r-eye_l=31.5")
    with pytest.raises(InputError, match="NAME1-NAME2=MM"):
        parse_known_distance("en_r-en_l")


def test_measure_and_age_take_a_known_distance_and_say_where_the_size_came_from(tmp_path, capsys):
    head, path = _estimated_head(tmp_path, shrink=0.7)
    assert main(["measure", str(path), "--known-distance", "en_r-en_l=31.5", "--json", str(tmp_path / "m.json")]) == 0
    err = capsys.readouterr().err
    assert "scale from known distance en_r-en_l=31.5 mm" in err and "SCALE ESTIMATED" not in err
    doc = json.loads((tmp_path / "m.json").read_text())
    assert doc["scale"].startswith("scale from known distance") and doc["scale_estimated"] is False
    en = next(m for m in doc["measurements"] if m["id"] == "en-en")
    assert en["value"] == pytest.approx(31.5, abs=0.01)
    assert main(["measure", str(path), "--age", "7", "--json", str(tmp_path / "n.json")]) == 0
    err = capsys.readouterr().err
    assert "SCALE ESTIMATED" in err and "norms (sex f, 7 y" in err
    doc = json.loads((tmp_path / "n.json").read_text())
    assert doc["scale_estimated"] is True and doc["scale"].startswith("scale estimated from the norms")
    # Sized from the 7-year-old norms, the adult head's size sits in their middle (its proportions stay adult).
    assert abs(next(m for m in doc["measurements"] if m["id"] == "head-circumference")["z"]) < 2.0
    assert main(["age", str(path), "--known-distance", "en_r-en_l=31.5", "--to", "20", "-o",
                 str(tmp_path / "a.head"), "--no-shape-prior"]) == 0
    assert "scale from known distance" in capsys.readouterr().err
    assert main(["measure", str(path), "--known-distance", "nose-chin=31"]) == 1
    assert "unknown landmark" in capsys.readouterr().err


@pytest.mark.slow
def test_lee_perry_smith_fitted_with_either_reference_gets_one_size(scans_dir, tmp_path):
    """The issue's case: the scan's unit is unknown, and its head circumference came out 459 mm with the female
    reference and 545 mm with the male one. Fitted with either and measured as the one stated subject (a man
    of 25: measure --sex m --age 25 sizes both from those norms), the two agree within a few percent."""
    scan = scans_dir / "lee-perry-smith" / "LeePerrySmith_decoded.obj"
    if not scan.is_file():
        pytest.skip("Lee Perry-Smith scan not present")
    sizes, fitted = {}, {}
    for ref in ("reference", "reference:m"):
        out, doc = tmp_path / f"{ref.replace(':', '_')}.head", tmp_path / f"{ref.replace(':', '_')}.json"
        assert main(["fit", str(scan), "--reference", ref, "--iterations", "1", "--quiet",
                     "--accept-low-confidence", "-o", str(out)]) == 0
        from workbench.core.io.headfile import load_head

        fitted[ref] = _circumference(load_head(out))
        assert main(["measure", str(out), "--sex", "m", "--age", "25", "--json", str(doc)]) == 0
        m = json.loads(doc.read_text())
        assert m["scale_estimated"] is True and m["scale"].startswith("scale estimated from the norms (sex m, 25 y")
        sizes[ref] = next(v["value"] for v in m["measurements"] if v["id"] == "head-circumference")
    assert abs(sizes["reference"] / sizes["reference:m"] - 1.0) < 0.04, (sizes, fitted)
    # The fit itself sizes from each reference's own sex (f and m norms): closer than the references' sizes were.
    assert abs(fitted["reference"] / fitted["reference:m"] - 1.0) < 0.1, fitted


def test_fit_takes_a_known_distance_and_keeps_the_export_on_the_scan(tmp_path):
    """fit --known-distance sizes the fitted head to the distance given (here 10 % over the scan's own, in mm)
    and says so; the exported skin still lies on the scan."""
    from fitting_synth import GIVEN, face_scan, smooth_warp, truth_landmarks

    from workbench.core.io.headfile import load_head
    from workbench.core.io.landmark_io import LandmarkFile, write_landmarks
    from workbench.core.io.meshio import read_mesh, write_mesh

    ref = load_reference("f")
    truth, skin = truth_landmarks(ref, smooth_warp(ref, seed=2))
    scan = face_scan(skin, seed=2)
    write_mesh(scan, tmp_path / "scan.ply")
    write_landmarks(LandmarkFile(list(GIVEN), np.array([truth[n] for n in GIVEN])), tmp_path / "lm.csv")
    out = tmp_path / "fit.head"
    assert main(["fit", str(tmp_path / "scan.ply"), "--landmarks", str(tmp_path / "lm.csv"), "--units", "mm",
                 "--iterations", "0", "-o", str(out), "--export-skin", str(tmp_path / "skin.ply"), "--quiet"]) == 0
    plain = load_head(out)
    pos = plain.landmark_positions()
    want = 1.1 * float(np.linalg.norm(pos["en_r"] - pos["en_l"]))
    assert main(["fit", str(tmp_path / "scan.ply"), "--landmarks", str(tmp_path / "lm.csv"), "--units", "mm",
                 "--iterations", "0", "-o", str(out), "--export-skin", str(tmp_path / "skin.ply"), "--quiet",
                 "--known-distance", f"en_r-en_l={want:.3f}"]) == 0
    sized = load_head(out)
    pos = sized.landmark_positions()
    assert float(np.linalg.norm(pos["en_r"] - pos["en_l"])) == pytest.approx(want, abs=0.01)
    typed = f"{float(f'{want:.3f}'):g}"            # the distance as given, without trailing zeros (32.810 -> 32.81)
    assert sized.metadata["fit"]["scale_source"] == f"scale from known distance en_r-en_l={typed} mm"
    exported, _ = read_mesh(tmp_path / "skin.ply", units="mm")
    first, _ = read_mesh(tmp_path / "scan.ply", units="mm")
    from workbench.core.geometry.mesh import closest_points

    gap = np.linalg.norm(closest_points(first, exported.vertices)[2] - exported.vertices, axis=1)
    assert np.median(gap) < 1.0                                 # the export overlays the scan as before


def test_age_with_a_case_keeps_the_fitted_size_so_replay_repeats_it(tmp_path, capsys):
    _, path = _estimated_head(tmp_path)
    case = tmp_path / "c.hcase"
    assert main(["age", str(path), "--to", "20", "-o", str(tmp_path / "a.head"), "--known-distance",
                 "en_r-en_l=31.5", "--case", str(case)]) == 1
    assert "give it to the fit" in capsys.readouterr().err and not (tmp_path / "a.head").exists()


# -- every place carries the mark and the ±4 warning (session 6 audit) ------------------------------------------

def _widened_estimated_head(tmp_path):
    """An estimated-scale head twice as wide as high: sizes beyond ±4 SD at any common scale (a uniform shrink is
    undone by the norm-based sizing)."""
    head = load_reference("f").warped(_Widened())
    head.metadata = {**head.metadata, "fit": {"scale_known": False, "iterations": 3}}
    save_head(head, path := tmp_path / "wide.head")
    return head, path


def test_measure_json_keeps_the_four_sd_warning(tmp_path):
    _, path = _widened_estimated_head(tmp_path)
    assert main(["measure", str(path), "--json", str(tmp_path / "m.json")]) == 0
    doc = json.loads((tmp_path / "m.json").read_text())
    far = [m for m in doc["measurements"] if m["z"] is not None and abs(m["z"]) > 4]
    assert far and all(any(m["id"] in w and "beyond ±4 SD" in w and "the estimated scale" in w
                           for w in doc["warnings"]) for m in far)


def test_age_metrics_flag_every_measurement_and_warn_beyond_four_sd(tmp_path, capsys):
    """A head sized from nothing (an estimated scale, twice as wide as high): the age command's metrics mark every
    measurement and name each z beyond ±4, of the source head and of the aged one, with its likely causes; the
    command says both on stderr."""
    _, path = _widened_estimated_head(tmp_path)
    assert main(["age", str(path), "--age", "25", "--to", "12", "-o", str(tmp_path / "a.head"), "--metrics",
                 str(tmp_path / "a.json"), "--no-shape-prior"]) == 0
    err = capsys.readouterr().err
    doc = json.loads((tmp_path / "a.json").read_text())
    assert doc["scale_estimated"] is True and all(m["scale_estimated"] for m in doc["measurements"])
    far_from = [m["id"] for m in doc["measurements"] if m.get("z_from") is not None and abs(m["z_from"]) > 4]
    far_to = [m["id"] for m in doc["measurements"] if m.get("z_to") is not None and abs(m["z_to"]) > 4]
    assert far_from and far_to
    for mid, where in [(m, "at 25 y (the source head)") for m in far_from] + [(m, "at 12 y (aged)") for m in far_to]:
        line = next(w for w in doc["warnings"] if w.startswith(f"{mid}: z") and where in w)
        assert "likely causes: the estimated scale" in line and line in err
    assert sum(w.startswith("SCALE ESTIMATED") for w in doc["warnings"]) == 1 and "SCALE ESTIMATED" in err


def test_a_known_scale_head_far_from_the_norms_names_a_wrong_unit():
    """Not estimated, yet 30 % small: the warning blames a wrong unit or scale, and no SCALE ESTIMATED is said."""
    from workbench.core.aging import age_head

    head = load_reference("f")
    pts = head.skin.vertices[:50]
    small = head.warped(SimilarityWarp(pts, pts * 0.7))
    warnings = age_head(small, 20, shape_prior=False).warnings
    far = [w for w in warnings if "beyond ±4 SD" in w]
    assert far and all("a wrong unit or scale" in w for w in far)
    assert not any(w.startswith("SCALE ESTIMATED") for w in warnings)


def test_fit_and_surgery_metrics_say_where_the_size_came_from(tmp_path):
    from workbench.commands.fit import scale_fields
    from workbench.core.surgery.moves import SurgicalPlan
    from workbench.core.surgery.operate import operate

    head, _ = _estimated_head(tmp_path)
    assert scale_fields(head) == {"scale_estimated": True, "scale": "scale estimated (the fitted reference's size)"}
    assert scale_fields(load_reference("f")) == {"scale_estimated": False, "scale": "known"}
    small, _ = _estimated_head(tmp_path, shrink=0.7)
    metrics = operate(small, SurgicalPlan(mandible_advance=3.0)).metrics()
    assert metrics["scale_estimated"] is True and all(m["scale_estimated"] for m in metrics["measurements"])
    assert sum(n.startswith("SCALE ESTIMATED") for n in metrics["notes"]) == 1
    far = [m["id"] for m in metrics["measurements"] if abs(m["z_after"] or 0) > 4]
    assert far and all(any(n.startswith(f"{i}: z") and "after" in n for n in metrics["notes"]) for i in far)


def test_the_report_marks_its_measurement_tables_and_pictures(tmp_path):
    """The report: the measurement table's note says SCALE ESTIMATED and names each z beyond ±4; the age pictures'
    captions and scale bars say the scale was estimated."""
    from workbench.report.content import measurement_sections
    from workbench.report.pictures import report_pictures

    small, path = _estimated_head(tmp_path, shrink=0.7)
    case = Case.from_head(small, str(path))
    note = measurement_sections(case)[0].note
    assert note.startswith("SCALE ESTIMATED") and "beyond ±4 SD" in note and "the estimated scale" in note
    plain = measurement_sections(Case.from_head(load_reference("f"), "reference"))[0].note
    assert "SCALE ESTIMATED" not in plain and "beyond ±4" not in plain
    pictures, problems = report_pictures(case, tmp_path, landmarks=False, views=("front",), size=(320, 320))
    assert not problems and pictures[0].caption.endswith("(one scale for every age, scale estimated)")


def test_the_scale_bar_says_scale_estimated(tmp_path):
    """The bar's label grows by " (scale estimated)": more dark pixels above the bar than on a known-scale head."""
    from workbench.render.pictures import render_head

    def label_ink(head):
        image = render_head(head, size=(400, 400), parallel=True, scale_bar=True, shading="plain")
        band = image[int(0.80 * 400):int(0.93 * 400), :]           # the label's line, above the bar
        return int((band.max(axis=2) < 60).sum())

    estimated, _ = _estimated_head(tmp_path)
    assert label_ink(estimated) > 1.5 * label_ink(load_reference("f"))


def test_the_exported_measurement_table_flags_every_row(tmp_path):
    """export --measurements: a scale_estimated column, True on every row of an estimated head (current and aged
    rows), False on a known-scale head."""
    import csv

    from workbench.core.aging.age import age_head
    from workbench.report.export_tables import write_measurements_csv

    head, path = _estimated_head(tmp_path)
    case = Case.from_head(head, str(path))
    plain = Case.from_head(load_reference("f"), "reference")
    for c, want in ((case, "True"), (plain, "False")):
        rows = list(csv.DictReader(write_measurements_csv(c, tmp_path / f"{want}.csv").open(encoding="utf-8")))
        assert len(rows) > 20 and {r["scale_estimated"] for r in rows} == {want}
    aged = age_head(head, 12.0, shape_prior=False)
    case.aged[12.0], case.aging_metrics[12.0] = aged.head, aged.metrics()
    rows = list(csv.DictReader(write_measurements_csv(case, tmp_path / "aged.csv").open(encoding="utf-8")))
    assert len(rows) > 20 and {r["to_age"] for r in rows} == {"12.0"}
    assert {r["scale_estimated"] for r in rows} == {"True"}
