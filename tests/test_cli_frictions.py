"""Small frictions a new user hit (issue 17 item 6): each command form the README shows works, and a mistake gets
one clear message before any work or output."""
import os
import subprocess
import sys

import pytest

from workbench.cli import main


def test_export_case_dir_writes_the_usual_set(tmp_path, capsys):
    out = tmp_path / "exported"
    assert main(["export", "reference", str(out), "--size", "160x160"]) == 0
    names = {p.name for p in out.iterdir()}
    assert {"head.obj", "head.mtl", "landmarks.mrk.json", "landmarks.csv", "measurements.csv", "head.png"} <= names
    header = (out / "landmarks.csv").read_text().splitlines()[0]
    assert header.startswith("name,layer,x,y,z")
    assert main(["export", "reference", str(out / "head.png")]) == 1      # DIR must be a folder
    assert "DIR must be a folder" in capsys.readouterr().err


def test_a_misspelt_landmark_gets_did_you_mean(tmp_path):
    from workbench.core.io.landmark_io import read_landmarks

    path = tmp_path / "l.csv"
    path.write_text("name,x,y,z\npnr,0,0,0\nen_r,1,1,1\nzzzz,2,2,2\n")
    message = read_landmarks(path).unknown_message()
    assert "pnr: did you mean prn" in message
    assert "zzzz" in message and "zzzz: did you mean" not in message


def test_clamped_ages_that_change_nothing_are_refused(tmp_path, capsys):
    out = tmp_path / "a.head"
    assert main(["age", "reference", "--age", "40", "--to", "60", "--clamp-age", "-o", str(out)]) == 1
    assert "both clamp to 25" in capsys.readouterr().err
    assert not out.exists()


def test_measure_refuses_a_json_path_in_a_missing_folder_before_printing(tmp_path, capsys):
    assert main(["measure", "reference", "--json", str(tmp_path / "no" / "m.json")]) == 1
    captured = capsys.readouterr()
    assert captured.out == "" and "does not exist" in captured.err


@pytest.mark.slow
def test_an_offscreen_render_without_a_display_prints_no_x_server_warning(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "VTK_DEFAULT_OPENGL_WINDOW")}
    out = tmp_path / "r.png"
    run = subprocess.run([sys.executable, "-m", "workbench.cli", "render", "reference", "-o", str(out),
                          "--size", "200x200"], capture_output=True, text=True, env=env, timeout=300)
    assert run.returncode == 0, run.stderr
    assert out.stat().st_size > 1000
    assert "bad X server" not in run.stderr and "WARN" not in run.stderr


def test_fit_takes_every_unit_info_takes(tmp_path, capsys):
    for unit in ("in", "25.4", "cm"):
        assert main(["fit", str(tmp_path / "missing.ply"), "--units", unit, "-o", str(tmp_path / "x.head")]) == 1
        assert "missing.ply" in capsys.readouterr().err            # the unit passed; the missing file did not
    with pytest.raises(SystemExit):
        main(["fit", str(tmp_path / "missing.ply"), "--units", "furlong", "-o", str(tmp_path / "x.head")])
    assert "unknown unit 'furlong'" in capsys.readouterr().err
