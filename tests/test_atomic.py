"""Atomic writes and the up-front output checks the commands share."""
import os

import pytest

from workbench.core.errors import InputError
from workbench.core.io.atomic import atomic_open, check_outputs


def test_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "head.csv"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_open(target, "w") as fh:
            fh.write("half")
            raise RuntimeError("disk full")
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["head.csv"]


def test_successful_write_replaces_the_file(tmp_path):
    target = tmp_path / "head.csv"
    with atomic_open(target, "w") as fh:
        fh.write("new")
    assert target.read_text() == "new" and oct(target.stat().st_mode & 0o777) == "0o644"


@pytest.mark.parametrize("wanted, message", [
    ([("--skin", "{d}/skin.xyz", (".ply",))], "ending in .ply"),
    ([("--skin", "{d}/no/skin.ply", (".ply",))], "does not exist"),
    ([("-o", "{d}/a.ply", None), ("--skin", "{d}/a.ply", None)], "same file is given to -o"),
])
def test_bad_outputs_are_refused_before_work(tmp_path, wanted, message):
    wanted = [(flag, path.format(d=tmp_path), suffixes) for flag, path, suffixes in wanted]
    with pytest.raises(InputError, match=message):
        check_outputs(wanted)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_read_only_folder_is_refused(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o500)
    try:
        with pytest.raises(InputError, match="not writable"):
            check_outputs([("-o", folder / "x.ply", None), ("--metrics", None, (".json",))])
    finally:
        folder.chmod(0o700)


def test_good_outputs_pass(tmp_path):
    check_outputs([("-o", tmp_path / "x.head", (".head",)), ("--metrics", None, (".json",))])
