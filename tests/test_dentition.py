"""The dentition by age (core/model/dentition.py, issue 15): a child's teeth, not an adult's made smaller.

The eruption facts are the American Dental Association's charts (primary teeth JADA 2005, permanent 2006);
the widths Wheeler's Dental Anatomy. Aged heads are the bundled references aged with the norm tables.
"""
from __future__ import annotations

import numpy as np
import pytest

from workbench.core.aging import age_head
from workbench.core.model.dentition import DENTITION_KEY, describe, set_dentition, slot_state
from workbench.core.reference.heads import load_reference

JAWS = ("upper_teeth", "lower_teeth")
SHOWN_MM = 2.0          # a crown this wide (across the arch) has come through; an unerupted one is a speck


def extents(head, part: str) -> dict:
    """FDI number -> the crown's largest extent across the tooth's axis (x, z), mm."""
    mesh = head.part(part)
    ids = mesh.vertex_data["tooth"]
    return {int(t): float(np.ptp(mesh.vertices[ids == t][:, [0, 2]], axis=0).max()) for t in np.unique(ids)}


def shown(head) -> set:
    return {t for part in JAWS for t, e in extents(head, part).items() if e > SHOWN_MM}


@pytest.fixture(scope="module")
def aged():
    out = {}
    for sex in ("f", "m"):
        ref = load_reference(sex)
        out[sex] = {"ref": ref, **{a: age_head(ref, a).head for a in (1, 3, 8)}}
    return out


def test_the_chart_orders_the_teeth_as_children_get_them():
    one, three, seven, thirteen = describe(1), describe(3), describe(7), describe(13)
    # At 1 y the lower central incisors are through, and no tooth behind the incisors.
    assert {71, 81} <= set(one["primary"]) and not {54, 64, 74, 84, 55, 65, 75, 85} & set(one["primary"])
    assert {16, 26, 36, 46} <= set(one["unerupted"])
    # At 3 y the primary dentition is complete, 20 teeth, and no permanent tooth is through.
    assert len(three["primary"]) == 20 and not three["permanent"] and not three["erupting"]
    # The first permanent molars come with the lower central incisors (6-7 y), before the canines.
    assert {16, 26, 36, 46, 31, 41} <= set(seven["permanent"]) and {53, 63, 73, 83} <= set(seven["primary"])
    # At 13 y every permanent tooth of the model is through but the upper second molars' eruption ends.
    assert not thirteen["primary"] and len(thirteen["permanent"]) == 28
    assert all(slot_state(t, 25) == (1.0, 0.5, 0.0) for t in (11, 17, 36, 47))


@pytest.mark.parametrize("sex", ["f", "m"])
def test_aged_children_show_a_childs_teeth(aged, sex):
    heads = aged[sex]
    assert shown(heads["ref"]) == {10 * q + s for q in (1, 2, 3, 4) for s in range(1, 8)}     # 28 crowns
    # 1 y: the upper incisors (centrals through, laterals coming) and the lower centrals; nothing else.
    assert shown(heads[1]) >= {11, 21, 31, 41} and shown(heads[1]) <= {11, 12, 21, 22, 31, 32, 41, 42}
    # 3 y: the 20 primary teeth in slots 1-5 and no permanent molar.
    assert shown(heads[3]) == {10 * q + s for q in (1, 2, 3, 4) for s in range(1, 6)}
    # 8 y: the first permanent molars are through, the second not yet.
    assert {16, 26, 36, 46} <= shown(heads[8]) and not {17, 27, 37, 47} & shown(heads[8])
    for age in (1, 3, 8):
        for part in JAWS:
            assert heads[age].part(part).n_vertices == heads["ref"].part(part).n_vertices
        assert heads[age].metadata[DENTITION_KEY] == age


@pytest.mark.parametrize("sex", ["f", "m"])
def test_primary_incisors_are_narrower_and_keep_their_place_in_the_arch(aged, sex):
    three = aged[sex][3]
    crowns = three.copy()
    set_dentition(crowns, 3, 25)                       # the same head with the permanent crowns back
    for part, tooth, wheeler in (("upper_teeth", 11, 6.5 / 8.5), ("lower_teeth", 41, 4.2 / 5.0)):
        ids = three.part(part).vertex_data["tooth"] == tooth
        child, adult = three.part(part).vertices[ids], crowns.part(part).vertices[ids]
        assert np.ptp(child[:, 0]) / np.ptp(adult[:, 0]) == pytest.approx(wheeler, rel=1e-6)
        assert np.allclose(child[:, [0, 2]].mean(0), adult[:, [0, 2]].mean(0), atol=1e-9)
    # An unerupted molar is a speck beyond its root end, inside the jaw, not a small tooth in the mouth.
    for part, molar, root_up in (("upper_teeth", 16, True), ("lower_teeth", 46, False)):
        ids = three.part(part).vertex_data["tooth"] == molar
        speck, crown = three.part(part).vertices[ids], crowns.part(part).vertices[ids]
        assert np.ptp(speck, axis=0).max() < 0.5
        beyond = speck[:, 1].min() - crown[:, 1].max() if root_up else crown[:, 1].min() - speck[:, 1].max()
        assert beyond > 0.0, beyond


@pytest.mark.parametrize("sex", ["f", "m"])
def test_round_trips_bring_the_teeth_back_as_the_warp_alone_does(aged, sex, monkeypatch):
    """25 -> 3 -> 25 and 5 -> 20 -> 5: the dentition adds nothing to what the face's warp leaves (the warp alone
    moves interior parts by up to ~2 mm on a round trip; only the landmarks are held to 0.5 mm)."""
    import workbench.core.aging.age as aging

    ref = aged[sex]["ref"]
    five = age_head(ref, 5).head
    trips = {"down": age_head(aged[sex][3], 25).head, "up": age_head(age_head(five, 20).head, 5).head}
    monkeypatch.setattr(aging, "set_dentition", lambda head, a, b: False)
    monkeypatch.setattr(aging, "with_permanent_teeth", lambda head: head)
    plain = {"down": age_head(age_head(ref, 3).head, 25).head,
             "up": age_head(age_head(age_head(ref, 5).head, 20).head, 5).head}
    set_dentition(plain["up"], None, 5)
    for trip in trips:
        for part in JAWS:
            assert np.abs(trips[trip].part(part).vertices - plain[trip].part(part).vertices).max() < 1e-6
    assert shown(trips["down"]) == shown(ref) and shown(trips["up"]) == shown(five)


def test_adult_aging_and_unnumbered_teeth_leave_the_dentition_alone(aged):
    ref = aged["f"]["ref"]
    older = age_head(ref, 18).head
    assert shown(older) == shown(ref)
    bare = ref.copy()
    for part in JAWS:
        mesh = bare.part(part)
        setattr(bare, part, type(mesh)(mesh.vertices, mesh.faces, mesh.name, {}))
    assert set_dentition(bare, None, 3) is False
    assert all(np.array_equal(bare.part(p).vertices, ref.part(p).vertices) for p in JAWS)
    assert DENTITION_KEY not in bare.metadata


def test_the_cli_says_which_teeth_the_aged_head_shows_and_the_file_keeps_it(tmp_path, capsys):
    import json

    from workbench.cli import main
    from workbench.core.io.headfile import load_head

    out, metrics = tmp_path / "three.head", tmp_path / "three.json"
    assert main(["age", "reference", "--to", "3", "-o", str(out), "--metrics", str(metrics)]) == 0
    printed = capsys.readouterr().out
    assert "dentition at 3 y" in printed and "primary 20 (51, 52, 53, 54, 55, 61" in printed
    assert "unerupted 8 (16, 17, 26, 27, 36, 37, 46, 47)" in printed
    assert json.loads(metrics.read_text())["dentition"]["unerupted"] == [16, 17, 26, 27, 36, 37, 46, 47]
    three = load_head(out)
    assert three.metadata[DENTITION_KEY] == 3.0 and shown(three) == {10 * q + s for q in (1, 2, 3, 4)
                                                                     for s in range(1, 6)}
    # Aged on from the file, the 3-year-old's teeth are undone first: at 8 y the first molars are through.
    assert main(["age", str(out), "--to", "8", "-o", str(tmp_path / "eight.head")]) == 0
    assert {16, 26, 36, 46, 11, 21} <= shown(load_head(tmp_path / "eight.head"))
