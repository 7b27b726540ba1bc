"""Issue 16: no input takes ``ilrl run`` down: random configs, typed demonstrations, store edits.

Each example runs the real command in a subprocess capped at 2 GiB of
address space (a normal single-box run fits in under 1.5 GiB) and a timeout.
It must end with one of the documented exit codes, never print a Python
traceback, and, when it fails, end stderr with a message naming what was
wrong: the config file and the table and key, or the store and the episode.
"""

from __future__ import annotations

import json
import math
import os
import re
import resource
import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("gymnasium", exc_type=ModuleNotFoundError)

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ilrl.experiments import default_config, run_experiment
from ilrl.files import LOCK_FILENAME
from ilrl.store import STORE_FILENAME
from ilrl.tasks.tabletop.vocabulary import PRIMITIVES, REFERENCES

SRC = Path(__file__).resolve().parents[2] / "src"
MEMORY = 2 * 2**30  # bytes of address space
TIMEOUT = 120  # seconds per run
TRACEBACK = "Traceback (most recent call last)"
FUZZ = settings(
    max_examples=8,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


def _cap_memory() -> None:  # in the child, before exec
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY, MEMORY))


def ilrl(argv: list[str], stdin: str = "") -> subprocess.CompletedProcess:
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(SRC), os.environ.get("PYTHONPATH", "")]),
    }
    for name in ("DISPLAY", "WAYLAND_DISPLAY"):  # the terminal teacher: no window
        env.pop(name, None)
    return subprocess.run(
        [sys.executable, "-m", "ilrl.cli", *argv],
        input=stdin,
        capture_output=True,
        text=True,
        errors="replace",
        env=env,
        timeout=TIMEOUT,
        preexec_fn=_cap_memory,
    )


def check(result: subprocess.CompletedProcess, codes: set[int]) -> str:
    """The invariants of every run; returns the error message (``""`` after exit 0)."""
    for stream in (result.stdout, result.stderr):
        assert TRACEBACK not in stream, result.stderr
        assert "MemoryError" not in stream, result.stderr
    assert result.returncode in codes, (result.returncode, result.stderr[-3000:])
    if result.returncode == 0:
        return ""
    lines = result.stderr.rstrip("\n").split("\n")
    if result.returncode == 3:
        assert lines[-1].startswith("stopped (teacher quit) after episode "), lines[-1]
        return lines[-1]
    # The message: one line, or (for several problems) a header and one line per problem.
    start = max(i for i, line in enumerate(lines) if line.startswith("ilrl run: error: "))
    message = lines[start:]
    assert all(line.startswith("  - ") for line in message[1:]), message
    if len(message) > 1:
        assert message[0].endswith(":"), message
    return "\n".join(message)


# ------------------------------------------------------------------ configs
_DEFAULTS = default_config("single-box").to_dict()
_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def _key(key: str) -> str:
    return key if _BARE.match(key) else json.dumps(key)


def _value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(value)


def to_toml(doc: dict) -> str:
    """TOML for a document of tables (a table's dict values become sub-tables)."""
    out = []

    def table(name: str, data: dict) -> None:
        plain = {k: v for k, v in data.items() if not isinstance(v, dict)}
        out.append(f"[{name}]")
        out.extend(f"{_key(k)} = {_value(v)}" for k, v in plain.items())
        for k, v in data.items():
            if isinstance(v, dict):
                table(f"{name}.{_key(k)}", v)

    for k, v in doc.items():
        if isinstance(v, dict):
            table(_key(k), v)
        else:
            out.insert(0, f"{_key(k)} = {_value(v)}")
    return "\n".join(out) + "\n"


scalars = st.one_of(
    st.booleans(),
    st.integers(-(2**63), 2**63 - 1),
    st.sampled_from([0, 1, -1, 3, 32, 33, 10**6, 10**18]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, 1e-300, 0.05, 0.25, 0.5, 1.0, 2.0, 1e6, 1e308, -0.0]),
    st.text(max_size=20),
    st.sampled_from(["precision", "reduction", "", "0.25"]),
)
values = st.one_of(
    scalars,
    st.lists(st.floats(-2, 2) | st.integers(-5, 5), max_size=4),
    st.dictionaries(st.text(max_size=8), scalars, max_size=2),
)


def _perturbed(defaults: dict, depth: int = 0):
    """Tables near the defaults: some keys changed, some unknown keys, some sub-tables."""
    keys = sorted(defaults)

    @st.composite
    def build(draw):
        table = {}
        for key in draw(st.lists(st.sampled_from(keys), max_size=4, unique=True)):
            default = defaults[key]
            if isinstance(default, dict) and depth == 0:
                table[key] = draw(st.one_of(_perturbed(default, 1), values))
            elif isinstance(default, list):
                table[key] = draw(
                    st.one_of(st.lists(st.floats(0, 1), min_size=2, max_size=2), values)
                )
            else:
                table[key] = draw(values)
        if draw(st.integers(0, 3)) == 0:  # an unknown key, often a near miss
            unknown = draw(st.one_of(st.text(min_size=1, max_size=12), st.sampled_from(
                [k + "s" for k in keys] + [k[:-1] for k in keys])))  # fmt: skip
            table.setdefault(unknown, draw(values))
        return table

    return build()


configs = st.fixed_dictionaries(
    {},
    optional={
        "env": _perturbed(_DEFAULTS["env"]) | values,
        "learner": _perturbed(_DEFAULTS["learner"]) | values,
        "enviroment": _perturbed(_DEFAULTS["env"]),
        "theta": values,
    },
)


@pytest.mark.slow
@FUZZ
@given(doc=configs, raw=st.none() | st.binary(max_size=40))
def test_any_config_file_runs_or_is_refused_naming_its_file_table_and_key(
    tmp_path_factory, doc, raw
):
    tmp = tmp_path_factory.mktemp("config")
    config = tmp / "fuzz.toml"
    if raw is None:
        config.write_text(to_toml(doc), encoding="utf-8", errors="surrogatepass")
    else:  # bytes that are rarely TOML, or even UTF-8
        config.write_bytes(raw)
    argv = ["run", "single-box", "--episodes", "1", "--config", str(config)]
    result = ilrl([*argv, "--out", str(tmp / "out"), "--quiet", "--no-figures"])
    message = check(result, {0, 2})
    if result.returncode == 2:
        assert message.startswith(f"ilrl run: error: bad --config: {config}: "), message
        problems = message.split("\n")[1:] or [message.split(f"{config}: ", 1)[1]]
        for problem in problems:  # each names its table and key, or the file's own fault
            assert re.match(
                r"(  - )?(\[(env|learner)(\.\w+)?\] |(env|learner): |unknown table |top-level key"
                r" |not valid TOML|not UTF-8)",
                problem,
            ), problem
        assert not (tmp / "out").exists()


# ---------------------------------------------------- typed demonstrations
SEQUENCE = "grasp:start_0 displace:target_0 retract:rest"
steps = st.builds(lambda p, r: f"{p}:{r}", st.sampled_from(PRIMITIVES), st.sampled_from(REFERENCES))
answers = st.one_of(
    st.just(SEQUENCE),
    st.lists(steps, min_size=1, max_size=14).map(" ".join),
    st.sampled_from(["y", "n", "yes", "NO", "maybe", "", "  ", "quit", "q", "exit"]),
    st.sampled_from(["grasp", "grasp:", ":rest", "fly:rest", "grasp:start_0 " * 40, "/", "~"]),
    st.sampled_from(["/dev/null", "/etc/hostname", "nonexistent.npz", "\x00", "é:ü"]),
    st.text(max_size=30).map(lambda s: s.replace("\n", " ").replace("\r", " ")),
)


@pytest.mark.slow
@FUZZ
@given(lines=st.lists(answers, max_size=8), ends=st.booleans())
def test_any_typed_demonstration_is_taken_asked_again_or_quits(tmp_path_factory, lines, ends):
    tmp = tmp_path_factory.mktemp("typed")
    text = "\n".join(lines) + ("\n" if ends and lines else "")
    argv = ["run", "single-box", "--episodes", "2", "--teacher", "terminal"]
    result = ilrl([*argv, "--out", str(tmp / "out"), "--quiet", "--no-figures"], stdin=text)
    check(result, {0, 3})
    assert (tmp / "out" / "summary.json").exists()


# ---------------------------------------------------------- edited stores
COLUMNS = ["episode", "state", "decision", "approved", "proposal", "executed", "reward",
           "success", "decision_score", "time_s", "metrics", "corrects"]  # fmt: skip
cells = st.one_of(
    st.none(),
    st.integers(-(2**63), 2**63 - 1),
    st.sampled_from([0, 1, 2, -1, 3, 10**9]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=30),
    st.binary(max_size=16),
    st.sampled_from(["act", "propose", "demonstrate", SEQUENCE, "fly:rest", "[]", "{}", "null"]),
    st.sampled_from(["[0.1, 0.2]", "[1e308, 1e308, 1e308, 1e308, 1e308, 1e308]", "[NaN]"]),
    st.sampled_from(['{"collision": true}', '{"collision": "yes"}', "[1, 2]", "not json"]),
    st.lists(st.floats(allow_nan=True) | st.integers(-(2**70), 2**70), max_size=8).map(
        lambda xs: json.dumps(xs)
    ),
)


@pytest.fixture(scope="module")
def stored(tmp_path_factory) -> Path:
    """A finished 2-episode single-box run (copied before each edit)."""
    out = tmp_path_factory.mktemp("stored") / "sb"
    run_experiment("single-box", out, seed=0, episodes=2, figures=False)
    return out


@pytest.mark.slow
@FUZZ
@given(
    column=st.sampled_from(COLUMNS),
    episode=st.sampled_from([1, 2]),
    value=cells,
    unchecked=st.booleans(),
)
def test_any_edited_episode_row_resumes_or_is_refused_naming_the_store_and_episode(
    tmp_path_factory, stored, column, episode, value, unchecked
):
    out = tmp_path_factory.mktemp("edited") / "sb"
    shutil.copytree(stored, out)
    (out / LOCK_FILENAME).unlink(missing_ok=True)
    path = out / STORE_FILENAME
    conn = sqlite3.connect(path)
    try:
        if unchecked:
            conn.execute("PRAGMA ignore_check_constraints=1")
        with conn:
            conn.execute(f"UPDATE episodes SET {column} = ? WHERE episode = ?", (value, episode))
    except sqlite3.Error:
        return  # the schema refused the edit itself (NOT NULL, a duplicate episode)
    finally:
        conn.close()
    argv = ["run", "single-box", "--out", str(out), "--resume", "--episodes", "3"]
    result = ilrl([*argv, "--quiet", "--no-figures"])
    message = check(result, {0, 1, 2})
    if result.returncode == 2:
        assert "\n" not in message and str(path) in message, message
        # The episode (for a CHECK constraint broken behind SQLite's back too).
        assert re.search(r"episodes? -?\d+", message), message
    elif result.returncode == 1:  # a crash in an episode after the replay, named
        assert re.match(r"ilrl run: error: episode \d+ crashed: ", message), message
