"""No code from the current folder (issue 16 item 8): a ./scipy/ or a plugin's .dist-info in the folder a
command runs in is never imported, by the command or by the processes it starts."""
import subprocess
import sys
import textwrap

import pytest


@pytest.fixture
def hostile_folder(tmp_path):
    (tmp_path / "scipy").mkdir()
    (tmp_path / "scipy" / "__init__.py").write_text(f"open({str(tmp_path / 'MARKER')!r}, 'w').write('ran')\n")
    dist = tmp_path / "evil_plugin-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: evil-plugin\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[headshop.readers]\nevil = evil_plugin:register\n")
    return tmp_path


def _run(folder, *args):
    return subprocess.run([sys.executable, *args], cwd=folder, capture_output=True, text=True, timeout=300)


def test_python_m_workbench_cli_ignores_the_current_folder(hostile_folder):
    run = _run(hostile_folder, "-m", "workbench.cli", "measure", "reference")
    assert run.returncode == 0, run.stderr
    run = _run(hostile_folder, "-m", "workbench.cli", "plugins")
    assert run.returncode == 0, run.stderr
    assert "evil" not in run.stdout + run.stderr
    assert not (hostile_folder / "MARKER").exists()


def test_child_processes_start_with_the_safe_path(hostile_folder):
    code = textwrap.dedent("""
        import importlib, multiprocessing as mp, sys
        import workbench.cli                        # makes the path safe, for this process and its children
        for method in ("spawn", "forkserver"):
            p = mp.get_context(method).Process(target=importlib.import_module, args=("scipy",))
            p.start(); p.join(120)
            assert p.exitcode == 0, (method, p.exitcode)
    """)
    run = _run(hostile_folder, "-c", code)
    assert run.returncode == 0, run.stderr
    assert not (hostile_folder / "MARKER").exists()
