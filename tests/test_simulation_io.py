"""`headshop simulate` end to end: exports read back (PLY in head vertex order, landmark CSV, GLB morph-target
animation, GIF video), and refusals that leave nothing behind."""
from __future__ import annotations

import numpy as np
import pytest

from workbench.cli import main
from workbench.core.errors import InputError
from workbench.core.simulation import Timeline, load_expression, simulate
from workbench.core.simulation.gltf import read_glb, write_glb


@pytest.fixture(scope="module")
def head():
    from workbench.core.reference.heads import load_reference

    return load_reference("f")


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    out = tmp_path_factory.mktemp("simulate")
    rc = main(["simulate", "reference", "--expression", "smile", "--seconds", "0.4", "--fps", "10",
               "--export-skin", str(out / "smile.ply"), "--export-landmarks", str(out / "smile.csv"),
               "--export-animation", str(out / "smile.glb"), "--video", str(out / "smile.gif"),
               "--size", "96x96"])
    assert rc == 0
    return out


def test_exported_skin_keeps_the_vertex_order(head, exported):
    import trimesh

    mesh = trimesh.load(exported / "smile.ply", process=False)
    assert len(mesh.vertices) == head.skin.n_vertices
    assert np.array_equal(np.asarray(mesh.faces), head.skin.faces)
    moved = np.linalg.norm(np.asarray(mesh.vertices) - head.skin.vertices, axis=1)
    assert 2.0 < moved.max() < 30.0                 # the smile moved the face, vertex for vertex
    # Far from the mouth nothing moves: the same index is the same place.
    assert np.median(moved) < 0.5


def test_exported_landmarks_show_the_smile(head, exported):
    from workbench.core.io.landmark_formats import read_csv

    lm = read_csv(exported / "smile.csv")
    skin = lm.as_dict("skin")
    rest = head.skin_landmark_positions()
    assert set(skin) == set(head.skin_landmarks.names)
    assert set(lm.as_dict("skull")) == set(head.skull_landmarks.names)
    for side in ("ch_r", "ch_l"):
        assert skin[side][1] - rest[side][1] > 2.0        # corners up
    assert np.linalg.norm(skin["n"] - rest["n"]) < 0.5


def test_exported_animation_reads_back(head, exported):
    glb = read_glb(exported / "smile.glb")
    assert glb["base"].shape == (head.skin.n_vertices, 3)
    assert np.array_equal(glb["faces"], head.skin.faces)
    assert np.allclose(glb["base"], head.skin.vertices, atol=1e-4)
    assert glb["targets"].shape == (4, head.skin.n_vertices, 3)
    assert np.allclose(glb["times"], [0.0, 0.1, 0.2, 0.3, 0.4], atol=1e-6)
    assert np.array_equal(glb["weights"][1:], np.eye(4))
    assert not glb["weights"][0].any()
    assert glb["doc"]["nodes"][0]["scale"] == [0.001] * 3
    # The last target is the exported skin.
    import trimesh

    last = np.asarray(trimesh.load(exported / "smile.ply", process=False).vertices)
    assert np.abs(glb["base"] + glb["targets"][-1] - last).max() < 1e-3
    # trimesh (an independent reader) accepts the file and sees the same mesh.
    scene = trimesh.load(exported / "smile.glb")
    geom = list(scene.geometry.values())[0]
    assert len(geom.vertices) == head.skin.n_vertices


def test_video_has_one_frame_per_simulated_frame(exported):
    import imageio.v3 as iio

    frames = iio.imread(exported / "smile.gif", index=None)
    assert frames.shape[0] == 5 and frames.shape[1:3] == (96, 96)
    # Not blank: the head is drawn, and the frames differ as the face moves.
    assert frames[0].std() > 10
    assert np.abs(frames[-1].astype(int) - frames[0].astype(int)).sum() > 0


def test_glb_subsamples_long_sequences(tmp_path, head):
    from workbench.core.simulation import gltf

    frames = np.repeat(head.skin.vertices[None], 300, axis=0) + np.arange(300)[:, None, None] * 0.01
    n = write_glb(tmp_path / "long.glb", head.skin.faces, frames, np.arange(300) / 30.0)
    assert n == gltf.MAX_TARGETS
    back = read_glb(tmp_path / "long.glb")
    assert np.allclose(back["base"] + back["targets"][-1], frames[-1], atol=1e-3)


def test_jaw_and_muscle_options(tmp_path, head):
    out = tmp_path / "jaw.csv"
    assert main(["simulate", "reference", "--expression", "neutral", "--jaw", "15", "--seconds", "0.5",
                 "--muscle", "frontalis_r=0.8", "--export-landmarks", str(out)]) == 0
    from workbench.core.io.landmark_formats import read_csv

    lm = read_csv(out)
    skin, rest = lm.as_dict("skin"), head.skin_landmark_positions()
    assert skin["gn"][1] - rest["gn"][1] < -5.0
    assert skin["os_r"][1] - rest["os_r"][1] > 1.0 > skin["os_l"][1] - rest["os_l"][1]
    bone = lm.as_dict("skull")                              # mandible landmarks turned with the jaw
    assert bone["menton"][1] < head.skull_landmark_positions()["menton"][1] - 5.0


@pytest.mark.parametrize("args, message", [
    (["--expression", "grin"], "unknown expression 'grin'"),
    (["--muscle", "zygomatic_r=0.5"], "unknown muscle 'zygomatic_r'"),
    (["--muscle", "zygomaticus_major_r=1.5"], r"must lie in \[0, 1\]"),
    (["--muscle", "zygomaticus_major_r"], "is not NAME=VALUE"),
    (["--dt", "0.5"], "largest stable step is"),
    (["--jaw", "70"], "jaw opening"),
    (["--seconds", "-1"], "--seconds"),
    (["--stiffness", "9"], "outside the offered range"),
])
def test_bad_input_writes_nothing(tmp_path, capsys, args, message):
    outs = ["--export-skin", str(tmp_path / "a.ply"), "--export-landmarks", str(tmp_path / "a.csv"),
            "--export-animation", str(tmp_path / "a.glb")]
    assert main(["simulate", "reference", "--seconds", "0.2"] + args + outs) == 1
    err = capsys.readouterr().err
    assert "headshop simulate: error:" in err
    import re

    assert re.search(message, err), err
    assert list(tmp_path.iterdir()) == []


def test_bad_output_names_refused_before_work(tmp_path, capsys):
    assert main(["simulate", "reference", "--export-animation", str(tmp_path / "a.gltf"),
                 "--export-skin", str(tmp_path / "a.ply")]) == 1
    assert ".glb" in capsys.readouterr().err
    assert main(["simulate", "reference", "--video", str(tmp_path / "missing" / "a.mp4")]) == 1
    assert "does not exist" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_missing_muscles_in_a_head_file(tmp_path, capsys, head):
    from workbench.core.io.headfile import save_head

    bare = head.copy()
    bare.muscles = []
    save_head(bare, tmp_path / "bare.head")
    assert main(["simulate", str(tmp_path / "bare.head"), "--expression", "smile",
                 "--export-skin", str(tmp_path / "x.ply")]) == 1
    assert "has no muscles" in capsys.readouterr().err
    assert not (tmp_path / "x.ply").exists()


def test_simulate_api_matches_cli_frames(head):
    smile = load_expression("smile")
    anim = simulate(head, Timeline.expression(smile, 0.4), seconds=0.4, fps=10)
    assert len(anim.times) == 5 and anim.contraction.shape == (5, len(head.muscles))
    k = anim.muscle_names.index("zygomaticus_major_r")
    full = smile.muscles["zygomaticus_major_r"]
    assert full > 0.5 and anim.contraction[0, k] == 0 and anim.contraction[-1, k] == pytest.approx(full)


def test_keyframe_file_drives_a_sequence(tmp_path, head):
    import json

    from workbench.core.simulation import load_keyframes

    spec = {"keyframes": [{"time": 0.0, "expression": "neutral"}, {"time": 0.2, "expression": "viseme_o"},
                          {"time": 0.4, "expression": "smile", "jaw": 5, "muscles": {"frontalis_r": 0.5}}]}
    path = tmp_path / "seq.json"
    path.write_text(json.dumps(spec))
    tl = load_keyframes(path)
    names = [m.name for m in head.muscles]
    c, jaw, shift = tl.sample([0.2, 0.4], names)
    assert shift[0, names.index("orbicularis_oris_upper")] == pytest.approx(0.6)    # viseme O at 0.2 s
    assert c[1, names.index("frontalis_r")] == pytest.approx(0.5) and jaw[1] == pytest.approx(5.0)
    out = tmp_path / "seq.glb"
    assert main(["simulate", "reference", "--keyframes", str(path), "--seconds", "0.5", "--fps", "10",
                 "--export-animation", str(out)]) == 0
    assert read_glb(out)["targets"].shape[0] == 5
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"keyframes": [{"time": 0.0, "expression": "grin"}]}))
    assert main(["simulate", "reference", "--keyframes", str(bad), "--export-animation",
                 str(tmp_path / "bad.glb")]) == 1
    assert main(["simulate", "reference", "--keyframes", str(path), "--expression", "smile"]) == 1
    assert not (tmp_path / "bad.glb").exists()


def test_mp4_video_of_a_short_animation(tmp_path, head):
    import imageio.v3 as iio

    from workbench.render.animation import render_animation

    anim = simulate(head, Timeline.expression(load_expression("jaw_open"), 0.2), seconds=0.2, fps=10)
    path = render_animation(head, anim, tmp_path / "jaw.mp4", size=(96, 96))
    frames = iio.imread(path, index=None)
    assert frames.shape[0] == 3 and frames.shape[1:3] == (96, 96)
    assert np.abs(frames[-1].astype(int) - frames[0].astype(int)).mean() > 0.5    # the jaw moved on screen
    with pytest.raises(InputError, match=r"\.mp4 or \.gif"):
        render_animation(head, anim, tmp_path / "jaw.avi")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["jaw.mp4"]
