"""The benchmark scripts run: an interface change they miss breaks a test, not a timing."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run(script: str, *args: str) -> str:
    done = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / script), *args],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )
    assert done.returncode == 0, done.stderr
    return done.stdout


def test_the_decision_benchmark_runs_at_a_small_size():
    rows = [
        line.split() for line in run("decision.py", "--sizes", "40", "--repeats", "1").splitlines()
    ]
    # the table's row for n = 40: a median for every column
    row = next(r for r in rows if r and r[0] == "40")
    assert len(row) > 5


def test_the_large_model_benchmark_runs_at_a_small_size():
    out = run("large_model.py", "--n", "60", "--repeats", "2")
    assert out.startswith("n=60: episode ") and "outcomes " in out
