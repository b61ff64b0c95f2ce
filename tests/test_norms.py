"""Norm tables: the bundled figures (checked against ../shared), interpolation, age ranges, refusal of bad tables."""
from __future__ import annotations

import csv

import numpy as np
import pytest

from workbench.core.anthropometry.norms import COLUMNS, bundled_dir, load_norms, load_table, parse_table, read_table
from workbench.core.errors import NormTableError

HEADER = "# headshop-norms: 1\n# name: user\n" + ",".join(COLUMNS) + "\n"


def _row(**kw):
    base = dict(id="n-gn", landmark_a="n", landmark_b="gn", via="", kind="euclidean", sex="f", age_years="5",
                mean_mm="100", sd_mm="5", n="20", population="test clinic", source="Doe J (2020) clinic", note="")
    base.update(kw)
    return ",".join(str(base[c]) for c in COLUMNS) + "\n"


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(line for line in fh if not line.startswith("#")))


def test_bundled_tables_load_with_their_ranges():
    norms = load_norms()
    assert set(norms.names) == {"facial_weinberg2016", "head_snyder1977_ansur2_cdc2000", "skull_riolo1974"}
    assert norms.age_range("n-gn", "f") == (1.0, 39.0)
    assert norms.age_range("eu-eu", "m") == (2.0, 25.0)
    lo, hi = norms.age_range("head-circumference", "f")
    assert lo == 0.0 and hi == 25.0
    assert norms.age_range("menton-nasion", "f") == (6.0, 16.0)
    ids = set(norms.measurements)
    assert {"ex-ex", "ex-en_r", "ex-en_l", "t-gn-t", "t-v_r", "g-op", "se-en-depth_r", "se-en-depth_l"} <= ids
    assert norms.measurements["t-gn-t"].via == "gn"
    # WHO is an alternative, not a default: it would overlap the CDC rows.
    assert not load_table("head_circumference_who2006").default


def test_interpolation_between_tabulated_ages_uses_the_rows():
    rows = [r for r in _rows(bundled_dir() / "facial_weinberg2016.csv") if r["id"] == "n-gn" and r["sex"] == "m"]
    at = {float(r["age_years"]): (float(r["mean_mm"]), float(r["sd_mm"])) for r in rows}
    norms = load_norms()
    got = norms.lookup("n-gn", "m", 7.25)
    assert got.mean == pytest.approx(0.75 * at[7][0] + 0.25 * at[8][0], abs=1e-9)
    assert got.sd == pytest.approx(0.75 * at[7][1] + 0.25 * at[8][1], abs=1e-9)
    assert norms.lookup("n-gn", "m", 8).mean == at[8][0]
    assert "Weinberg" in got.source.split()[0]


def test_lookup_outside_the_tabulated_ages_is_refused():
    norms = load_norms()
    with pytest.raises(NormTableError, match=r"ages 2-25"):
        norms.lookup("eu-eu", "f", 1.0)
    with pytest.raises(NormTableError, match="no rows"):
        norms.lookup("n-gn", "x", 5)


def test_figures_match_the_compiled_sources(norms_dir):
    norms = load_norms()
    src = _rows(norms_dir / "cliniface_growth_norms.csv")
    weinberg = [r for r in src if r["measurement"] == "zy-zy" and r["ethnicity"] == "European"
                and r["sex"] == "female" and float(r["age_years"]) >= 1]
    assert len(weinberg) >= 30
    for r in weinberg:
        got = norms.lookup("zy-zy", "f", float(r["age_years"]))
        assert got.mean == pytest.approx(float(r["mean_mm"]), abs=0.006)
        assert got.sd == pytest.approx(float(r["sd_mm"]), abs=0.006)
    head = _rows(norms_dir / "head_norms_by_age.csv")
    ansur = [r for r in head if r["source_variable"] == "ANSURII:headbreadth" and r["sex"] == "M"]
    for r in ansur:
        assert norms.lookup("eu-eu", "m", float(r["age_years"])).mean == pytest.approx(float(r["mean_mm"]), abs=0.006)
    snyder = [r for r in head if r["source_variable"] == "Snyder1977:HEAD LENGTH" and r["sex"] == "F"
              and float(r["age_years"]) < 18]
    for r in snyder:
        assert norms.lookup("g-op", "f", float(r["age_years"])).sd == pytest.approx(float(r["sd_mm"]), abs=0.006)
    cdc = [r for r in _rows(norms_dir / "cdc2000_head_circumference_0_36mo.csv")
           if r["sex"] == "F" and r["age_months"] == "11.5"][0]
    assert norms.lookup("head-circumference", "f", 11.5 / 12).mean == pytest.approx(float(cdc["M_median_mm"]),
                                                                                    abs=0.006)


def test_who_and_cdc_head_circumference_agree_at_one_year():
    who = load_table("head_circumference_who2006").lookup("head-circumference", "f", 1.0)
    cdc = load_norms().lookup("head-circumference", "f", 1.0)
    assert 430 < who.mean < 470 and abs(who.mean - cdc.mean) < 10
    assert who.sd / who.mean == pytest.approx(0.03, abs=0.01)    # WHO HC: coefficient of variation about 3 %


@pytest.mark.parametrize("bad, message", [
    (dict(sd_mm="-2"), r"line 5 \(n-gn\): sd_mm -2.0 must be positive"),
    (dict(landmark_b="chin"), r"line 5 \(n-gn\): unknown landmark\(s\) chin"),
    (dict(kind="volume"), r"line 5 \(n-gn\): kind 'volume'"),
    (dict(sex="both"), r"line 5 \(n-gn\): sex 'both'"),
    (dict(mean_mm="abc"), r"line 5 \(n-gn\): mean_mm 'abc' is not a number"),
    (dict(age_years="5"), r"line 5 \(n-gn\): overlaps line 4"),
    (dict(source=""), r"line 5 \(n-gn\): every row needs its source"),
    (dict(landmark_b="sn", age_years="6"), r"line 5 \(n-gn\): measurement 'n-gn' is defined differently"),
    (dict(id="t-gn-t", landmark_a="t_r", landmark_b="t_l", kind="arc"), r"line 5 \(t-gn-t\): an arc needs"),
])
def test_bad_rows_are_refused_naming_the_row(bad, message):
    with pytest.raises(NormTableError, match=message):
        parse_table(HEADER + _row() + _row(**bad), "user.csv")


def test_bad_files_are_refused():
    with pytest.raises(NormTableError, match="missing column"):
        parse_table("# headshop-norms: 1\nid,landmark_a,landmark_b,kind,sex,age_years,mean_mm\n", "u.csv")
    with pytest.raises(NormTableError, match="not a Head Shop norm table"):
        parse_table(",".join(COLUMNS) + "\n" + _row(), "u.csv")
    with pytest.raises(NormTableError, match="format '2'"):
        parse_table("# headshop-norms: 2\n" + ",".join(COLUMNS) + "\n" + _row(), "u.csv")
    with pytest.raises(NormTableError, match="holds no rows"):
        parse_table(HEADER, "u.csv")
    with pytest.raises(NormTableError, match="cannot read"):
        read_table("/nonexistent/table.csv")
    with pytest.raises(NormTableError, match="no bundled norm table 'nope'"):
        load_table("nope")


def test_a_user_table_overrides_or_replaces_the_defaults(tmp_path):
    path = tmp_path / "clinic.csv"
    path.write_text(HEADER + _row(age_years="4", mean_mm="90") + _row(age_years="6", mean_mm="110"))
    laid = load_norms([str(path)])
    assert laid.lookup("n-gn", "f", 5).mean == pytest.approx(100.0)
    assert laid.table_of("n-gn").name == "user"
    assert laid.has("eu-eu", "f")                       # the defaults' other measurements stay
    only = load_norms([str(path)], only=True)
    assert list(only.measurements) == ["n-gn"] and only.overall_range("f") == (4.0, 6.0)


def test_committed_tables_are_sorted_and_cite_every_row():
    for path in sorted(bundled_dir().glob("*.csv")):
        rows = _rows(path)
        assert rows and all(r["source"] and r["population"] for r in rows)
        keys = [(r["id"], r["sex"], float(r["age_years"])) for r in rows]
        assert keys == sorted(keys)
        assert np.all(np.array([float(r["sd_mm"]) for r in rows]) > 0)
