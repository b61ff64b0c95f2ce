"""`headshop render` with no display, and the turntable / age-series videos."""
from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from workbench.cli import main
from workbench.core.errors import InputError
from workbench.core.reference.heads import load_reference
from workbench.render.pictures import render_age_series, render_turntable


def test_cli_writes_a_png_of_the_requested_size_and_leaves_no_temporary_file(tmp_path, capsys):
    out = tmp_path / "head.png"
    assert main(["render", "reference", "-o", str(out), "--size", "240x180", "--view", "profile",
                 "--landmarks"]) == 0
    image = np.asarray(Image.open(out).convert("RGB"))
    assert image.shape == (180, 240, 3)
    assert (image.sum(axis=2) < 3 * 245).mean() > 0.1           # a head, not an empty picture
    assert sorted(p.name for p in tmp_path.iterdir()) == ["head.png"]
    assert "wrote" in capsys.readouterr().out


def test_cli_runs_without_any_display(tmp_path):
    out = tmp_path / "front.png"
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    proc = subprocess.run([sys.executable, "-m", "workbench.cli", "render", "reference", "-o", str(out),
                           "--size", "128x128", "--skull", "--plain"], env=env, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert Image.open(out).size == (128, 128)


def test_cli_fails_clearly_on_a_bad_head_path_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "x.png"
    assert main(["render", str(tmp_path / "missing.head"), "-o", str(out)]) == 1
    err = capsys.readouterr().err
    assert "headshop render: error:" in err and "missing.head" in err and "no such file" in err
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_cli_rejects_bad_size_and_suffix(tmp_path, capsys):
    assert main(["render", "reference", "-o", str(tmp_path / "a.png"), "--size", "big"]) == 1
    assert "WIDTHxHEIGHT" in capsys.readouterr().err
    assert main(["render", "reference", "-o", str(tmp_path / "a.jpg")]) == 1
    assert ".png" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("suffix", [".gif", ".mp4"])
def test_turntable_video_has_every_frame_and_they_turn(tmp_path, suffix):
    import imageio.v3 as iio

    path = render_turntable(load_reference("f"), tmp_path / f"turn{suffix}", frames=6, size=(96, 96))
    frames = iio.imread(path, index=None)
    assert frames.shape[0] == 6 and frames.shape[1:3] == (96, 96)
    # Front and back (frames 0 and 3) differ; every frame shows the head.
    assert np.abs(frames[0].astype(int) - frames[3].astype(int)).mean() > 3
    assert all((f[..., :3].sum(axis=2) < 3 * 240).mean() > 0.1 for f in frames)
    # The head keeps its scale while it turns (framing a box instead shrank the 45° frames by 1/sqrt 2): the
    # silhouette heights differ only by the head's own shape (neck cut lower at the back).
    heights = [np.ptp(np.nonzero((f[..., :3].sum(axis=2) < 3 * 240).any(axis=1))[0]) for f in frames]
    assert min(heights) > 0.8 * max(heights)


def test_age_series_morphs_between_heads(tmp_path):
    import imageio.v3 as iio

    young = load_reference("f")
    old = young.copy()
    centre = old.skin.vertices.mean(0)
    old.skin.vertices[:] = centre + 1.1 * (old.skin.vertices - centre)
    path = render_age_series([young, old], tmp_path / "ages.mp4", ages=[25, 60], size=(96, 96), transition=3,
                             hold=1)
    frames = iio.imread(path, index=None)
    assert frames.shape[0] == 1 + 1 + 3 + 1                       # first, hold, transition, hold (MP4 keeps repeats)
    area = [(f[..., :3].sum(axis=2) < 3 * 240).sum() for f in frames]
    assert area[-1] > area[0] * 1.1                               # the larger head fills more of the picture
    with pytest.raises(InputError, match="one age per head"):
        render_age_series([young, old], tmp_path / "bad.gif", ages=[25])
    with pytest.raises(InputError, match=".mp4 or .gif"):
        render_turntable(young, tmp_path / "turn.avi", frames=2)
