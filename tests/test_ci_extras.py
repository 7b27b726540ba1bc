"""The suite's CI rule (tests/conftest.py): a missing extra fails the test command.

Each check runs pytest in a subprocess on real test files of the suite, with
``pybullet`` made unimportable by a meta path finder loaded as a plugin
(``-p``), before any conftest or test module is imported.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

BLOCKER = """
import sys


class BlockPybullet:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] == "pybullet":
            raise {exc}("No module named 'pybullet' (blocked by the test)", name=name)
        return None


sys.meta_path.insert(0, BlockPybullet())
"""

#: Files that skip at module level, in a conftest, and inside a test, without pybullet.
FILES = [
    "tests/experiments/test_run.py",
    "tests/tasks/tabletop",
    "tests/test_cli.py::test_quiet_prints_nothing",
]


def pytest_without_pybullet(tmp_path: Path, *, ci: bool, exc: str = "ModuleNotFoundError"):
    (tmp_path / "block_pybullet.py").write_text(BLOCKER.format(exc=exc))
    env = {k: v for k, v in os.environ.items() if k not in ("CI", "PYTEST_ADDOPTS")}
    env["PYTHONPATH"] = os.pathsep.join([str(tmp_path), str(ROOT / "src")])
    if ci:
        env["CI"] = "true"
    cmd = [sys.executable, "-m", "pytest", "-p", "block_pybullet", "-p", "no:randomly"]
    cmd += ["-p", "no:cacheprovider", "-p", "no:xdist", "-rfEs", *FILES]
    return subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)


def test_a_missing_sim_extra_fails_the_run_in_ci(tmp_path: Path):
    proc = pytest_without_pybullet(tmp_path, ci=True)
    out = proc.stdout + proc.stderr
    assert proc.returncode != 0, out
    assert "the 'sim' extra is missing" in out, out
    assert "could not import 'pybullet'" in out
    assert " passed" not in out.splitlines()[-1] or " failed" in out.splitlines()[-1]
    # Each of the three kinds of skip (module, conftest, inside a test) is a failure.
    assert out.count("the 'sim' extra is missing") >= 3, out


def test_outside_ci_a_missing_extra_only_skips(tmp_path: Path):
    proc = pytest_without_pybullet(tmp_path, ci=False)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out
    assert "skipped" in out.splitlines()[-1] and "failed" not in out.splitlines()[-1], out
    assert "could not import 'pybullet'" in out and "extra is missing" not in out


def test_a_module_that_fails_to_import_is_an_error_not_a_skip(tmp_path: Path):
    """``exc_type=ModuleNotFoundError``: a broken install is never taken for a missing one."""
    proc = pytest_without_pybullet(tmp_path, ci=False, exc="ImportError")
    out = proc.stdout + proc.stderr
    assert proc.returncode != 0, out
    assert "blocked by the test" in out
    assert "could not import 'pybullet'" not in out
