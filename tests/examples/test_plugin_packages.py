"""Each example plugin is a package of its own: its entry point, its typing marker, and
the registry finding it once it is installed from its directory alone."""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
from pathlib import Path

import pytest
import tomllib

ROOT = Path(__file__).resolve().parents[2]

#: (folder, module, task name, episodes of its experiment of that name)
PLUGINS = [
    ("ilrl-sorting", "ilrl_sorting", "sorting", 100),
    ("ilrl-restock", "ilrl_restock", "restock", 150),
    ("ilrl-workshop", "ilrl_workshop", "workshop", 150),
]


@pytest.mark.parametrize("folder, module, name, episodes", PLUGINS)
def test_the_entry_point_names_the_task(folder, module, name, episodes):
    package = ROOT / "examples" / folder
    project = tomllib.loads((package / "pyproject.toml").read_text())["project"]
    assert project["entry-points"]["ilrl.tasks"] == {name: f"{module}:TASK"}
    assert "ilrl" in project["dependencies"]
    where, attribute = project["entry-points"]["ilrl.tasks"][name].split(":")
    task = getattr(importlib.import_module(where), attribute)
    assert task.name == name and task is importlib.import_module(module).TASK
    assert (package / "src" / module / "py.typed").is_file()


@pytest.mark.slow
@pytest.mark.parametrize("folder, module, name, episodes", PLUGINS)
def test_installed_the_registry_finds_it(tmp_path, folder, module, name, episodes):
    target = tmp_path / "site"
    subprocess.run(
        [
            *(sys.executable, "-m", "pip", "install", "--quiet", "--no-deps"),
            *("--no-build-isolation", "--no-index", "--target", str(target)),
            str(ROOT / "examples" / folder),
        ],
        check=True,
        capture_output=True,
        cwd=tmp_path,
    )
    code = (
        "from ilrl.tasks.registry import broken_tasks, find_experiment\n"
        f"task, experiment = find_experiment({name!r})\n"
        "print(task.name, experiment.episodes, sorted(broken_tasks()))\n"
    )
    paths = [str(target), str(ROOT / "src"), os.environ.get("PYTHONPATH", "")]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in paths if p)}
    out = subprocess.run(
        [sys.executable, "-c", code], check=True, capture_output=True, text=True, env=env
    )
    assert out.stdout.split()[:2] == [name, str(episodes)]
