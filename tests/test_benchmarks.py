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


def test_the_approximations_are_the_exact_gp_on_a_budget_that_holds_everything():
    out = run("approximations.py", "--n", "80", "--budgets", "1000", "20", "--states", "1")
    lines = out.splitlines()[1:]
    assert [line.split(" (")[0] for line in lines] == [
        f"budget {b}, {name}"
        for b in (lines[0].split(",")[0].split()[1], "20")
        for name in ("window", "per-sequence", "sparse online")
    ]
    for line in lines[:3]:
        # "...: mean error E (p99 ..., max M); sd error E (p99 ..., max M)..."
        maxima = [float(part.split(")")[0]) for part in line.split("max ")[1:]]
        assert len(maxima) == 2 and max(maxima) < 1e-9, line
    assert " 0 removals" in lines[2]
    assert lines[5].startswith("budget 20, sparse online (20 in the basis)")
    assert " 0 removals" not in lines[5]
