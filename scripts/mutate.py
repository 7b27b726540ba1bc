"""Mutation testing of the core modules (``make mutate``; not part of CI).

For each module this runs `mutmut <https://github.com/boxed/mutmut>`_ 3 with
that module's own tests only, in a work directory of its own,
``build/mutate/MODULE/``: a copy of ``src/``, ``tests/`` and ``pyproject.toml``
with a ``[tool.mutmut]`` section for the module. The copies are refreshed on
every call, and mutmut keeps its results in ``build/mutate/MODULE/mutants/``,
so a second call re-tests only the mutants of functions (or tests) that
changed. Then it prints the score per module (killed, including timeouts and
crashes, over all mutants) and lists the survivors.

    python scripts/mutate.py                    # every core module
    python scripts/mutate.py kernels decision   # some of them
    python scripts/mutate.py --results kernels  # the last results, without running
    python scripts/mutate.py --show ilrl.decision.x_decide__mutmut_3  # one mutant's diff
    python scripts/mutate.py models --max-children 2                   # two mutants at a time
    python scripts/mutate.py models --mutants 'ilrl.models.gp.*'       # re-test some mutants
    python scripts/mutate.py models --suspicious                       # re-test the suspicious

``--suspicious`` re-tests the mutants whose last verdict is "suspicious", each
in a fresh interpreter (one module at a time; see :data:`SPAWNED` for why a
forked run gives them).
``--mutants`` takes mutmut's names or shell patterns (one module at a time):
mutmut re-tests the matching mutants whatever their last verdict, e.g. the
survivors after a new test. The score it prints afterwards may count only
those; run the module plainly before reading the score.

See docs/testing.md for the scores and the equivalent mutants.
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
WORK = ROOT / "build" / "mutate"

#: Per module: the files mutated and the tests run against them.
MODULES: dict[str, tuple[list[str], list[str]]] = {
    "kernels": (["src/ilrl/kernels/*"], ["tests/kernels"]),
    "models": (["src/ilrl/models/*"], ["tests/models"]),
    "acquisition": (["src/ilrl/acquisition/*"], ["tests/acquisition"]),
    "decision": (
        ["src/ilrl/decision.py"],
        ["tests/test_decision.py", "tests/test_decision_models.py"],
    ),
    "learner": (
        ["src/ilrl/learner.py"],
        [
            "tests/test_learner.py",
            "tests/test_learner_questions.py",
            "tests/test_learner_settings.py",
            "tests/test_learner_features.py",
            "tests/test_learner_planning.py",
            "tests/test_learner_policies.py",
            "tests/test_learner_wiring.py",
            "tests/test_learner_gaps.py",
        ],
    ),
    "extensions": (["src/ilrl/extensions/*"], ["tests/extensions", "tests/test_learner.py"]),
    # What the reports count and which learners a policy map rebuilds (the figures'
    # styling would give survivors by the hundred: their data are tested, not mutated).
    "reports": (
        [
            "src/ilrl/experiments/summary.py",
            "src/ilrl/experiments/policy_map.py",
            "src/ilrl/tasks/tabletop/policy_map.py",
        ],
        [
            "tests/experiments/test_summary.py",
            "tests/experiments/test_policy_map.py",
            "tests/tasks/tabletop/test_task_policy_map.py",
        ],
    ),
    # The tabletop task plugin's logic. Left out: the figures' styling (drawing.py,
    # figures.py: matplotlib calls whose survivors would come by the hundred; their
    # data are tested), its policy map (under "reports"), and _stdio.py, whose tests
    # run PyBullet in a child process, where no mutant is active. The slowest tests
    # (2.5 s or more each, 97 s of the 155 s) are deselected: a survivor runs every
    # test that reaches it, and the fast ones reach every module.
    "tabletop": (
        [
            f"src/ilrl/tasks/tabletop/{name}.py"
            for name in (
                "__init__",
                "bullet",
                "console",
                "env",
                "executor",
                "library",
                "motion_profiles",
                "planning",
                "plugin",
                "sceneinfo",
                "synthetic",
                "task",
                "teachers",
                "vocabulary",
            )
        ],
        [
            "tests/tasks/tabletop",
            *(
                f"--deselect=tests/tasks/tabletop/{test}"
                for test in (
                    "test_stdio.py",
                    "test_demo_segmentation.py::test_many_teachers_many_tasks",
                    "test_demo_segmentation.py::test_scripted_teacher_demonstrations_segment_back",
                    "test_demo_library.py::test_shipped_default_is_build_default_seed_0",
                    "test_demo_library.py::test_training_is_deterministic",
                    "test_demo_env.py::test_many_plans_succeed_when_the_library_moves_the_robot",
                    "test_demo_env.py::test_plans_succeed_when_the_library_moves_the_robot",
                    "test_console_view.py::test_a_typed_demonstration_is_executed_as_typed",
                    "test_workspaces.py::test_the_scripted_teachers_plan_solves_tasks_of_random",
                )
            ),
        ],
    ),
    # The rest of the experiments package, in parts small enough to run one at a time
    # on two cores: the configurations (pure logic, fast tests), the replays of stored
    # episodes and of recorded answers, the runs (real episodes), the sweeps. Each part
    # runs the tests of its own files; the slow end-to-end tests (a run killed at every
    # point, the fuzzers, the paper preset's sweep) are left out, as every surviving
    # mutant would rerun them for minutes.
    "experiments-config": (
        ["src/ilrl/experiments/config.py"],
        [
            "tests/experiments/test_config.py",
            "tests/experiments/test_config_bounds.py",
            "tests/experiments/test_config_refusals.py",
        ],
    ),
    "experiments-replay": (
        ["src/ilrl/experiments/replay.py", "src/ilrl/experiments/answers.py"],
        [
            "tests/experiments/test_replay.py",
            "tests/experiments/test_answers.py",
            "tests/experiments/test_durable_answers.py",
            "tests/experiments/test_answers_cells.py",
            "tests/experiments/test_answers_envs.py",
            "tests/experiments/test_replay_outcome.py",
            "tests/experiments/test_replay_refusals.py",
            "tests/experiments/test_replay_store.py",
        ],
    ),
    "experiments-runs": (
        ["src/ilrl/experiments/run.py"],
        [
            "tests/experiments/test_run.py",
            "tests/experiments/test_run_disk_full.py",
            "tests/experiments/test_run_stored_checks.py",
            "tests/experiments/test_run_parts.py",
            "tests/experiments/test_durable_answers.py",
        ],
    ),
    # The figures are mutated whole: unlike the reports' figures, these compute what
    # they plot inside the plotting functions (the episodes of each row of Fig. 5, the
    # running counts, the sweep's cells), so their styling cannot be left out alone;
    # its survivors are to be listed as styling.
    "experiments-sweep": (
        ["src/ilrl/experiments/sweep.py", "src/ilrl/experiments/figures.py"],
        [
            "tests/experiments/test_sweep.py",
            "tests/experiments/test_sweep_seeds.py",
            "tests/experiments/test_sweep_figure.py",
            "tests/experiments/test_figures.py",
        ],
    ),
    "store": (
        ["src/ilrl/store.py"],
        [
            "tests/test_store.py",
            "tests/test_store_run_info.py",
            "tests/test_store_files.py",
            "tests/test_store_meta.py",
            "tests/test_store_rows.py",
            "tests/test_store_limits.py",
            "tests/test_store_io_errors.py",
            "tests/test_store_edges.py",
        ],
    ),
    # The teaching console against its fast tests: the console and its server in
    # this process (Starlette's TestClient, a teacher in a thread), not the
    # browser tests of tests/web/, which need Chromium and take minutes. A
    # folder, so that a new test file there keeps the verdicts (a changed list
    # of tests makes mutmut test every mutant again).
    "web": (
        ["src/ilrl/web/*"],
        [
            "tests/test_web_autonomy.py",
            "tests/test_generic_view.py",
            "tests/test_cli_public.py",
            "tests/web_unit",
        ],
    ),
}


#: Modules whose mutants each run in a fresh interpreter (mutmut's "spawn"), not in
#: a fork of mutmut's own process, which has imported torch and numba. Forked, a
#: mutant of these modules whose test fails is often reported killed by SIGTERM
#: (exit -15, "suspicious") instead of failed: 204 of the 370 mutants of `decision`
#: on 2026-12-25, while the same mutants, spawned, fail their tests (exit 1).
#: Spawning costs about 5 s of imports per mutant. The other modules' forks end so
#: rarely (31 of the first 1650 of `web`) that they keep the faster default, and
#: ``--suspicious`` re-tests those spawned.
SPAWNED = {"kernels", "models", "acquisition", "decision", "learner", "extensions"}


def _toml_list(items: list[str]) -> str:
    return "[" + ", ".join(json.dumps(i) for i in items) + "]"


def prepare(module: str, spawn: bool = False) -> Path:
    """Refresh ``build/mutate/MODULE`` from the work tree; return it.

    ``spawn``: every mutant in a fresh interpreter, as for :data:`SPAWNED`.
    """
    mutated, tests = MODULES[module]
    work = WORK / module
    work.mkdir(parents=True, exist_ok=True)
    for name in ("src", "tests"):
        shutil.rmtree(work / name, ignore_errors=True)
        shutil.copytree(
            ROOT / name, work / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc")
        )
    pyproject = (ROOT / "pyproject.toml").read_text()
    pyproject += f"""
[tool.mutmut]
source_paths = ["src/ilrl"]
only_mutate = {_toml_list(mutated)}
pytest_add_cli_args_test_selection = {_toml_list(tests)}
# Deterministic order, no cache, no random-order plugin: a mutant's verdict
# must not depend on the run.
pytest_add_cli_args = ["-p", "no:randomly", "-p", "no:cacheprovider", "-q"]
use_git_change_detection = false
"""
    if spawn or module in SPAWNED:
        pyproject += 'process_isolation = "spawn"\n'
    (work / "pyproject.toml").write_text(pyproject)
    return work


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)  # the copy's src/ is found through pytest's pythonpath
    env.pop("CI", None)
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
        env[var] = "1"
    return env


def mutmut(work: Path, *args: str, capture: bool = False) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).with_name("mutmut")
    return subprocess.run(
        [str(exe), *args], cwd=work, env=_env(), text=True, capture_output=capture, check=False
    )


def results(module: str) -> dict:
    """The counts of the last run of ``module`` and its surviving mutants."""
    work = WORK / module
    mutmut(work, "export-cicd-stats", capture=True)
    stats = json.loads((work / "mutants" / "mutmut-cicd-stats.json").read_text())
    listing = mutmut(work, "results", capture=True).stdout
    stats["survivors"] = [
        line.split(":")[0].strip() for line in listing.splitlines() if "survived" in line
    ]
    stats["no_tests"] = [
        line.split(":")[0].strip() for line in listing.splitlines() if "no tests" in line
    ]
    stats["suspicious"] = [
        line.split(":")[0].strip() for line in listing.splitlines() if "suspicious" in line
    ]
    tested = stats["total"] - stats.get("skipped", 0)
    # A mutant whose tests time out or crash the interpreter (a segfault: e.g. a
    # bad mode passed into the compiled kernel) is caught as surely as one that
    # fails an assertion.
    stats["caught"] = stats["killed"] + stats.get("timeout", 0) + stats.get("segfault", 0)
    stats["score"] = stats["caught"] / tested if tested else 0.0
    return stats


def _module_of(mutant: str) -> str:
    """The entry of :data:`MODULES` that mutates ``mutant``'s file.

    Entries are named for what they test, not for the Python module (``reports``
    mutates ``ilrl.experiments.summary``), so the file is looked up in each
    entry's patterns; a mutant's name is its module's dotted path, then
    ``x_FUNCTION`` or ``xǁCLASSǁMETHOD``, then ``__mutmut_N``.
    """
    dotted = []
    for part in mutant.split("."):
        if part.startswith(("x_", "xǁ")):
            break
        dotted.append(part)
    stem = "src/" + "/".join(dotted)
    for module, (mutated, _tests) in MODULES.items():
        for candidate in (f"{stem}.py", f"{stem}/__init__.py"):
            if any(fnmatch.fnmatch(candidate, pattern) for pattern in mutated):
                return module
    raise SystemExit(f"no module of {list(MODULES)} mutates {mutant!r}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("modules", nargs="*", help=f"of {', '.join(MODULES)} (all)")
    parser.add_argument("--max-children", type=int, default=1, help="parallel mutants (1)")
    parser.add_argument(
        "--mutants",
        nargs="+",
        metavar="NAME",
        default=[],
        help="re-test only these mutants (names or shell patterns; one module)",
    )
    parser.add_argument(
        "--suspicious",
        action="store_true",
        help="re-test only the suspicious mutants, each spawned (one module)",
    )
    parser.add_argument("--results", action="store_true", help="report only, run nothing")
    parser.add_argument("--show", metavar="MUTANT", help="print one mutant's diff")
    args = parser.parse_args(argv)
    modules = args.modules or list(MODULES)
    unknown = [m for m in modules if m not in MODULES]
    if unknown:
        parser.error(f"unknown module(s) {unknown}; choose from {list(MODULES)}")
    if args.max_children < 1:
        parser.error(f"--max-children must be at least 1, got {args.max_children}")
    if (args.mutants or args.suspicious) and len(modules) != 1:
        parser.error(
            f"--mutants and --suspicious need exactly one module, got {args.modules or 'all'}"
        )
    if args.mutants and args.suspicious:
        parser.error("give --mutants or --suspicious, not both")
    if args.show:
        return mutmut(WORK / _module_of(args.show), "show", args.show).returncode
    summary = {}
    for module in modules:
        if not args.results:
            chosen = args.mutants
            if args.suspicious:
                last = results(module)
                chosen = last["suspicious"]
                if not chosen:
                    print(f"== {module}: no suspicious mutant to re-test", flush=True)
                    summary[module] = last
                    continue
            # The suspicious are re-tested spawned, in every module (few, and the
            # reason a fork ended them is the fork).
            work = prepare(module, spawn=args.suspicious)
            print(f"== {module}: mutmut run in {work.relative_to(ROOT)}", flush=True)
            mutmut(work, "run", "--max-children", str(args.max_children), *chosen)
        stats = results(module)
        summary[module] = stats
    print()
    print(f"{'module':<18} {'mutants':>8} {'killed':>7} {'survived':>9} {'no tests':>9} score")
    for module, s in summary.items():
        killed = s["caught"]
        print(
            f"{module:<18} {s['total']:>8} {killed:>7} {s['survived']:>9} "
            f"{len(s['no_tests']):>9}"
            f" {100 * s['score']:.1f}%"
        )
    for s in summary.values():
        for name in s["survivors"]:
            print(f"survived  {name}")
        for name in s["no_tests"]:
            print(f"no tests  {name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
