"""The landmark catalogue: counts, names from the developer guide, mirrors, pairs, meshes, validation."""
from __future__ import annotations

import csv

import pytest

from workbench.core.errors import LandmarkError
from workbench.core.model.landmarks import catalogue, read_catalogue
from workbench.core.paths import resource_path

SKIN_MID = "v g n se prn c' sn ls sto li sl pg gn op".split()
SKIN_BI = "eu ft sci os en ex ps pi or pu zy go al ac sbal cph ch t sa sba pra pa mf".split()
SKULL_MID = "vertex glabella nasion rhinion subspinale prosthion supramentale pogonion menton opisthocranion".split()
SKULL_BI = "euryon frontotemporale orbitale porion zygion gonion".split()
PAIRS = dict(vertex="v", glabella="g", nasion="n", subspinale="sn", prosthion="ls", supramentale="sl",
             pogonion="pg", menton="gn", opisthocranion="op")
PAIRS_BI = dict(euryon="eu", frontotemporale="ft", orbitale="or", porion="t", zygion="zy", gonion="go")


def test_names_are_exactly_the_guide_lists():
    cat = catalogue()
    assert len(cat.skin_names) == 60 and len(cat.skull_names) == 22
    assert set(cat.skin_names) == set(SKIN_MID) | {f"{c}_{s}" for c in SKIN_BI for s in "rl"}
    assert set(cat.skull_names) == set(SKULL_MID) | {f"{c}_{s}" for c in SKULL_BI for s in "rl"}


def test_mirrors_sides_and_definitions():
    cat = catalogue()
    assert cat.mirror("ex_r") == "ex_l" and cat.mirror("gonion_l") == "gonion_r"
    assert cat.mirror("prn") == "prn"
    for name in cat.names:
        e = cat.entry(name)
        assert cat.mirror(cat.mirror(name)) == name
        assert e.side == ("right" if name.endswith("_r") else "left" if name.endswith("_l") else "midline")
        assert len(cat.definition(name).split()) >= 6, name
    assert "right" in cat.definition("ch_r") and "left" in cat.definition("ch_l")
    assert cat.mirror_map(["ex_r", "n", "ex_l"]) == [2, 1, 0]


def test_pairs_and_meshes():
    cat = catalogue()
    expected = dict(PAIRS)
    expected.update({f"{k}_{s}": f"{v}_{s}" for k, v in PAIRS_BI.items() for s in "rl"})
    assert cat.pairs == expected
    assert "rhinion" not in cat.pairs and cat.skin_pair("rhinion") == ""
    assert cat.skull_pair("t_l") == "porion_l"
    mandible = {n for n in cat.skull_names if cat.mesh(n) == "mandible"}
    assert mandible == {"supramentale", "pogonion", "menton", "gonion_r", "gonion_l"}
    assert {cat.mesh(n) for n in cat.skin_names} == {"skin"}


def test_unknown_names_raise_with_the_name():
    with pytest.raises(LandmarkError, match="'tr'"):
        catalogue().entry("tr")
    assert catalogue().unknown(["n", "tr", "gonion_r"], layer="skin") == ["tr", "gonion_r"]


@pytest.mark.parametrize("edit, message", [
    (lambda rows: rows.pop(5), "59 skin"),
    (lambda rows: rows[20].update(mirror="ex_r"), "mirror"),
    (lambda rows: rows[-1].update(pair="n"), "pair"),
    (lambda rows: rows[0].update(side="left"), "side"),
])
def test_validation_rejects_broken_copies(tmp_path, edit, message):
    with open(resource_path("landmarks", "catalogue.csv"), newline="") as fh:
        reader = csv.DictReader(fh)
        fields, rows = reader.fieldnames, list(reader)
    edit(rows)
    path = tmp_path / "cat.csv"
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fields)
        w.writeheader()
        w.writerows(rows)
    with pytest.raises(LandmarkError, match=message):
        read_catalogue(path)
