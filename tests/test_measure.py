"""The measurement engine on the reference head: axis, Euclidean and tape measurements, z-scores, the CLI."""
from __future__ import annotations

import json

import numpy as np
import pytest

from workbench.core.anthropometry.measure import measure, measure_head, measure_value
from workbench.core.anthropometry.norms import Measurement, load_norms
from workbench.core.anthropometry.surface import arc_path, circumference_path
from workbench.core.geometry.mesh import closest_points


@pytest.fixture(scope="module")
def ref():
    from workbench.core.reference.heads import load_reference

    return load_reference("f")


@pytest.fixture(scope="module")
def norms():
    return load_norms()


def test_axis_and_euclidean_values_follow_the_standard_frame(ref):
    pos = ref.landmark_positions()
    moved = {k: v + np.array([5.0, -3.0, 2.0]) for k, v in pos.items()}      # translation changes nothing
    n_gn = Measurement("n-gn", "n", "gn", "euclidean")
    assert measure_value(n_gn, moved) == pytest.approx(np.linalg.norm(pos["n"] - pos["gn"]), abs=1e-9)
    # Axis kinds read one coordinate each: swap y and z and the y distance becomes the z distance.
    swapped = {k: v[[0, 2, 1]] for k, v in pos.items()}
    t_v = Measurement("t-v", "t_r", "v", "y")
    assert measure_value(t_v, pos) == pytest.approx(abs(pos["v"][1] - pos["t_r"][1]))
    assert measure_value(Measurement("t-v", "t_r", "v", "z"), swapped) == pytest.approx(measure_value(t_v, pos))
    assert measure_value(t_v, pos) < measure_value(Measurement("t-v", "t_r", "v", "euclidean"), pos)


def test_the_arc_lies_on_the_skin_through_its_middle_landmark(ref):
    pos = ref.skin_landmark_positions()
    path = arc_path(ref.skin, pos["t_r"], pos["t_l"], pos["gn"])
    _, _, on = closest_points(ref.skin, path.points)
    assert np.abs(np.linalg.norm(on - path.points, axis=1)).max() < 0.05          # a tape on the surface
    assert np.linalg.norm(path.points - pos["gn"], axis=1).min() < 2.0            # it passes the chin
    chords = np.linalg.norm(pos["t_r"] - pos["gn"]) + np.linalg.norm(pos["gn"] - pos["t_l"])
    assert chords < path.length < 1.5 * chords
    assert np.all(path.points[:, 2] > pos["t_r"][2] - 20)                          # over the face, not the nape


def test_tapes_scale_with_the_head(ref):
    pos = ref.skin_landmark_positions()
    big = ref.skin.with_vertices(ref.skin.vertices * 1.1)
    big_pos = {k: v * 1.1 for k, v in pos.items()}
    arc = Measurement("t-gn-t", "t_r", "t_l", "arc", "gn")
    circ = Measurement("head-circumference", "g", "op", "circumference")
    for m in (arc, circ):
        assert measure_value(m, big_pos, big) == pytest.approx(1.1 * measure_value(m, pos, ref.skin), rel=2e-3)


def test_head_circumference_is_the_pulled_tape_above_the_brows(ref):
    pos = ref.skin_landmark_positions()
    tape = circumference_path(ref.skin, pos["g"], pos["op"])
    # The tape is convex, passes the front and back of the head and lies in the g-op plane.
    assert np.linalg.norm(tape.points - pos["g"], axis=1).min() < 1.0
    assert np.linalg.norm(tape.points - pos["op"], axis=1).min() < 1.0
    normal = np.cross(pos["op"] - pos["g"], [1.0, 0, 0])
    assert np.abs((tape.points - pos["g"]) @ (normal / np.linalg.norm(normal))).max() < 1e-6
    # An adult female head: ANSUR II 18-25 y women measure 561 ± 19 mm.
    assert 480 < tape.length < 600
    width = np.ptp(tape.points[:, 0])
    assert width == pytest.approx(2 * abs(pos["eu_r"][0]), abs=8)


def test_z_scores_use_the_table_at_the_age(ref, norms):
    values = {v.id: v for v in measure_head(ref, norms, "f", 7)}
    v = values["n-gn"]
    norm = norms.lookup("n-gn", "f", 7)
    assert v.mean == norm.mean and v.z == pytest.approx((v.value - norm.mean) / norm.sd)
    assert values["head-circumference"].value > 400 and values["head-circumference"].z is not None
    assert values["menton-nasion"].value is not None          # a skull measurement on the skull landmarks
    assert "6-16" in values["t-t"].skipped or values["t-t"].z is not None


def test_missing_landmarks_and_surface_are_reported(ref, norms):
    pos = ref.landmark_positions()
    del pos["gn"]
    out = {v.id: v for v in measure(norms, pos, "f", 25)}
    assert out["n-gn"].value is None and "gn" in out["n-gn"].skipped
    assert out["head-circumference"].value is None and "skin" in out["head-circumference"].skipped
    assert out["ex-ex"].z is not None
    from workbench.core.errors import NormTableError

    with pytest.raises(NormTableError, match="unknown sex"):
        measure(norms, pos, "x", 25)


def test_measure_command_writes_every_value(tmp_path, capsys):
    from workbench.cli import main

    out = tmp_path / "m.json"
    assert main(["measure", "reference", "--sex", "f", "--age", "7", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    printed = capsys.readouterr().out
    assert doc["sex"] == "f" and doc["age"] == 7
    by_id = {m["id"]: m for m in doc["measurements"]}
    assert by_id["n-gn"]["z"] is not None and "n-gn" in printed
    assert set(by_id) >= {"eu-eu", "g-op", "head-circumference", "t-gn-t", "ex-en_r"}
    assert main(["measure", "reference", "--table", str(tmp_path / "none.csv")]) == 1
