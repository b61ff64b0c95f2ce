"""The plugin mechanism: built-ins through it, the example plugin (entry point and a real pip install),
broken plugins reported and skipped, and the `headshop plugins` listing."""
from __future__ import annotations

import importlib.metadata as md
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from workbench.core.errors import MeshReadError
from workbench.core.geometry.mesh import Mesh
from workbench.core.io import registry as plugins
from workbench.core.io.meshio import read_mesh, write_mesh

ROOT = Path(__file__).resolve().parents[1]
PLUGIN = ROOT / "plugins" / "headshop-example-plugin"
EP = md.EntryPoint


@pytest.fixture(autouse=True)
def fresh_registry():
    """Every test starts and ends with the plain discovered registry."""
    plugins.reload()
    yield
    plugins.reload()


@pytest.fixture(scope="module")
def mesh() -> Mesh:
    from workbench.core.reference.heads import load_reference

    return load_reference().skin


def test_builtins_register_first_and_are_listed_like_plugins():
    reg = plugins.registry()
    builtin = [p for p in reg.plugins if p.distribution == "headshop"]
    assert [p.group for p in builtin] == list(plugins.BUILTIN) == [p.group for p in reg.plugins[:len(builtin)]]
    assert all(p.ok and p.name == "builtin" for p in builtin)
    assert builtin[0].value == "workbench.core.io.mesh_formats:register_readers"
    assert reg.reader_for("a/b/Scan.OBJ").name == "obj"
    assert reg.find("landmark_reader", "x.mrk.json").name == "mrk.json"  # the longest suffix wins over .json
    assert {".glb", ".gltf", ".vtp", ".stl", ".off", ".ply"} <= {s for h in reg.all("reader") for s in h.suffixes}


def test_builtins_are_functions_not_names_and_old_builtin_entry_points_are_not_plugins():
    assert all(callable(f) for f in plugins.BUILTIN.values())
    # An install made before the built-ins left pyproject.toml still lists them as entry points: not plugins.
    reg = plugins.reload([EP("builtin", "workbench.core.io.meshio:register_readers", "headshop.readers"),
                          EP("builtin", "workbench.core.io.landmark_io:register_writers", "headshop.landmark_writers")])
    assert not reg.failed and len(reg.plugins) == len(plugins.BUILTIN)
    assert reg.readers["obj"].origin == "headshop:builtin"


def test_example_plugin_through_an_entry_point_object(tmp_path, monkeypatch, mesh):
    monkeypatch.syspath_prepend(str(PLUGIN / "src"))
    reg = plugins.reload([EP("xyzf", "headshop_example_plugin.xyzf:register_reader", "headshop.readers"),
                          EP("xyzf", "headshop_example_plugin.xyzf:register_writer", "headshop.writers")])
    assert not reg.failed and reg.readers["xyzf"].origin.endswith(":xyzf")
    path = write_mesh(mesh, tmp_path / "m.xyzf")
    assert path.read_text().startswith(f"XYZF 1\n{mesh.n_vertices} {mesh.n_faces}\n")
    back, report = read_mesh(path)
    np.testing.assert_allclose(back.vertices, mesh.vertices, rtol=1e-9)
    np.testing.assert_array_equal(back.faces, mesh.faces)
    assert report.unit == "mm"
    (tmp_path / "bad.xyzf").write_text(f"XYZF 1\n{mesh.n_vertices} {mesh.n_faces}\n1 2 3\n")
    with pytest.raises(MeshReadError, match="truncated"):
        read_mesh(tmp_path / "bad.xyzf")


def _bad_module(tmp_path: Path) -> None:
    (tmp_path / "bad_plugin.py").write_text(
        "def half(registry):\n"
        "    registry.add_reader('half', ('.half',), lambda p: None)\n"
        "    raise RuntimeError('configuration file missing')\n"
        "def dup(registry):\n"
        "    registry.add_reader('obj', ('.obj2',), lambda p: None)\n"
        "    registry.add_norm_table('toy', 'toy.csv', 'a table')\n"
        "def wrong_type(registry):\n"
        "    registry.add_reader('w', ('.w',), 'not a function')\n"
        "def returns_text(registry):\n"
        "    registry.add_reader('text', ('.txtmesh',), lambda p: 'a string')\n"
        "NOT_CALLABLE = 42\n")


def test_broken_plugins_are_reported_and_skipped(tmp_path, monkeypatch):
    _bad_module(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    reg = plugins.reload([
        EP("missing", "no_such_module_anywhere:register", "headshop.readers"),
        EP("half", "bad_plugin:half", "headshop.readers"),
        EP("dup", "bad_plugin:dup", "headshop.norm_tables"),
        EP("constant", "bad_plugin:NOT_CALLABLE", "headshop.writers"),
        EP("wrong", "bad_plugin:wrong_type", "headshop.readers"),
        EP("text", "bad_plugin:returns_text", "headshop.readers"),
    ])
    failed = {p.name: p.error for p in reg.failed}
    assert set(failed) == {"missing", "half", "constant", "wrong"}
    assert "ModuleNotFoundError" in failed["missing"] and "configuration file missing" in failed["half"]
    assert "not a function register" in failed["constant"] and "not callable" in failed["wrong"]
    assert "half" not in reg.readers  # what the failing plugin added before failing is dropped
    dup = next(p for p in reg.plugins if p.name == "dup")
    assert dup.ok and reg.readers["obj"].origin == "headshop:builtin" and "already registered" in dup.notes[0]
    assert reg.norm_tables["toy"].func == "toy.csv"
    # Head Shop keeps working, and an unknown suffix names the failed plugins.
    (tmp_path / "x.obj").write_text("v 0 0 0\nv 150 0 0\nv 0 200 0\nf 1 2 3\n")
    assert read_mesh(tmp_path / "x.obj")[0].n_faces == 1
    (tmp_path / "x.half").write_text("")
    with pytest.raises(MeshReadError, match="failed to load: missing"):
        read_mesh(tmp_path / "x.half")
    (tmp_path / "x.txtmesh").write_text("")
    with pytest.raises(MeshReadError, match="returned str, not a Mesh"):
        read_mesh(tmp_path / "x.txtmesh")


def test_cli_lists_plugins_and_failures(tmp_path, monkeypatch, capsys):
    from workbench.cli import main

    _bad_module(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    plugins.reload([EP("half", "bad_plugin:half", "headshop.readers")])
    assert main(["plugins"]) == 0
    out = capsys.readouterr().out
    assert "headshop.readers  builtin = workbench.core.io.mesh_formats:register_readers  [headshop]  ok" in out
    assert "provides reader gltf (.glb .gltf)" in out
    assert "half = bad_plugin:half" in out and "FAILED, skipped" in out and "configuration file missing" in out
    assert f"{len(plugins.BUILTIN) + 1} entry points, 1 failed" in out


@pytest.fixture(scope="session")
def installed_plugin(tmp_path_factory) -> Path:
    """The example plugin really installed by pip, into a folder of its own (the shared venv stays clean)."""
    import shutil

    target = tmp_path_factory.mktemp("site")
    # Built from a copy, so no build/ or egg-info folders appear in the source tree.
    source = tmp_path_factory.mktemp("plugin") / PLUGIN.name
    shutil.copytree(PLUGIN, source, ignore=shutil.ignore_patterns("build", "*.egg-info", "__pycache__"))
    base = [sys.executable, "-m", "pip", "install", "--no-deps", "--quiet", "--target", str(target), str(source)]
    # Offline and fast when the venv can build wheels itself; otherwise pip's isolated build.
    for extra in (["--no-build-isolation", "--no-index"], []):
        done = subprocess.run(base + extra, capture_output=True, text=True, timeout=300)
        if done.returncode == 0:
            return target
    pytest.fail(f"pip could not install the example plugin: {done.stderr[-2000:]}")


@pytest.mark.slow
def test_pip_installed_plugin_is_discovered(installed_plugin, tmp_path, monkeypatch, mesh):
    monkeypatch.syspath_prepend(str(installed_plugin))
    found = {ep.name: ep.value for ep in md.entry_points(group="headshop.readers")}
    assert found.get("xyzf") == "headshop_example_plugin.xyzf:register_reader"
    reg = plugins.reload()
    assert reg.readers["xyzf"].origin == "headshop-example-plugin:xyzf" and not reg.failed
    path = write_mesh(mesh, tmp_path / "m.xyzf")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(installed_plugin), os.environ.get("PYTHONPATH", "")]))
    cli = [sys.executable, "-m", "workbench.cli"]
    listing = subprocess.run(cli + ["plugins"], capture_output=True, text=True, env=env, timeout=120)
    assert "xyzf = headshop_example_plugin.xyzf:register_reader  [headshop-example-plugin]  ok" in listing.stdout
    info = subprocess.run(cli + ["info", str(path), "--units", "mm"], capture_output=True, text=True, env=env,
                          timeout=120)
    assert info.returncode == 0 and f"vertices:   {mesh.n_vertices}" in info.stdout
    assert f"triangles:  {mesh.n_faces}" in info.stdout and "components: 1" in info.stdout
