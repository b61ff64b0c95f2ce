"""A command's outputs appear as a set or not at all (issue 16 item 4): a failure inside the set leaves none of
its files; a run killed during the renames is finished by the next run; temporaries of dead runs are removed;
SIGTERM ends a command like Ctrl-C, without temporaries."""
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from workbench.core.io.atomic import JOURNAL_PREFIX, atomic_open, output_set, tidy_folder


def test_a_failure_inside_the_set_leaves_none_of_its_files(tmp_path):
    (tmp_path / "b.txt").write_text("old b")
    with pytest.raises(RuntimeError), output_set():
        with atomic_open(tmp_path / "a.txt", "w") as fh:
            fh.write("new a")
        with atomic_open(tmp_path / "b.txt", "w") as fh:
            fh.write("new b")
        raise RuntimeError("the third output failed")
    assert not (tmp_path / "a.txt").exists() and (tmp_path / "b.txt").read_text() == "old b"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.txt"]          # no temporaries either


def test_the_set_appears_together_on_success(tmp_path):
    with output_set():
        for name in ("a.txt", "b.txt"):
            with atomic_open(tmp_path / name, "w") as fh:
                fh.write(name)
            assert not (tmp_path / name).exists()                 # nothing appears before the set is whole
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.txt"]


def _dead_pid() -> int:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def test_a_half_renamed_set_is_finished_and_dead_temporaries_removed(tmp_path):
    pid = _dead_pid()
    done, waiting = tmp_path / "head.head", tmp_path / "skin.ply"
    done.write_text("new head")                                    # renamed before the kill
    tmp = tmp_path / f".skin.ply.hs{pid}.abc.ply"
    tmp.write_text("new skin")                                     # complete, not yet renamed
    (tmp_path / f"{JOURNAL_PREFIX}{pid}-1.json").write_text(json.dumps(
        [[str(tmp_path / f".head.head.hs{pid}.x.head"), str(done)], [str(tmp), str(waiting)]]))
    stale = tmp_path / f".report.pdf.hs{pid}.zz.pdf"               # a write the kill interrupted
    stale.write_text("half")
    tidy_folder(tmp_path)
    assert waiting.read_text() == "new skin" and done.read_text() == "new head"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["head.head", "skin.ply"]


def test_sigterm_ends_a_command_without_temporaries(tmp_path):
    code = (
        "import sys, time\n"
        "from workbench.cli import main\n"
        "import workbench.commands.measure as m\n"
        "from workbench.core.io.atomic import atomic_open\n"
        "def slow(args):\n"
        f"    with atomic_open({str(tmp_path / 'out.json')!r}, 'w') as fh:\n"
        "        fh.write('partial'); fh.flush(); print('writing', flush=True); time.sleep(60)\n"
        "m.run = slow\n"
        "sys.exit(main(['measure', 'reference']))\n")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=tmp_path)
    assert proc.stdout.readline().strip() == "writing"
    os.kill(proc.pid, signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "interrupted" in err
    time.sleep(0.1)
    assert list(tmp_path.iterdir()) == []
