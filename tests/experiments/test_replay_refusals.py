"""``ilrl replay``'s refusals of a bad ``--out`` or run, each by its whole one-line message.

Written against the mutants that ``scripts/mutate.py experiments-replay`` left
alive. These refusals come before the store is read, so a file named
``experience.sqlite`` stands for a run; each message must name the path given
and suggest a file that would do.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from ilrl.experiments.replay import ReplayError, replay_episode


@pytest.fixture
def run(tmp_path: Path) -> Path:
    run = tmp_path / "run"
    run.mkdir()
    (run / "experience.sqlite").write_bytes(b"")
    return run


def refusal(run: Path, out: Path | str) -> str:
    with pytest.raises(ReplayError) as caught:
        replay_episode(run, 1, out)
    return str(caught.value)


def test_an_out_that_is_not_an_animation_gets_a_name_that_would_be(run: Path, tmp_path: Path):
    cases = {
        tmp_path / "clip.png": tmp_path / "clip.gif",
        tmp_path / "clip": tmp_path / "clip.gif",
        # ".gif" alone is a hidden file's name without a suffix: the example prefixes "ep".
        tmp_path / ".gif": tmp_path / "ep.gif",
        tmp_path / ".MP4": tmp_path / "ep.MP4",
    }
    for out, example in cases.items():
        message = f"--out {out}: give a .gif or .mp4 file, e.g. {example}"
        assert refusal(run, out) == message, out
    assert refusal(run, "") == "--out .: give a .gif or .mp4 file, e.g. ep.gif"


def test_an_out_in_a_missing_directory_or_that_is_one_is_refused(run: Path, tmp_path: Path):
    missing = tmp_path / "no" / "ep.gif"
    assert refusal(run, missing) == (
        f"--out {missing}: the directory {tmp_path / 'no'} does not exist; create it"
    )
    folder = tmp_path / "frames.gif"
    folder.mkdir()
    assert refusal(run, folder) == (
        f"--out {folder} is a directory; give a file name, e.g. {folder / 'ep.gif'}"
    )


def test_the_run_may_be_its_directory_or_its_store(run: Path, tmp_path: Path):
    out = tmp_path / "clip.png"
    expected = f"--out {out}: give a .gif or .mp4 file, e.g. {tmp_path / 'clip.gif'}"
    assert refusal(run / "experience.sqlite", out) == expected
    assert refusal(run, out) == expected
    assert refusal(tmp_path / "elsewhere", out) == (
        f"no experience store at {tmp_path / 'elsewhere'}; give the directory of a run"
    )
    empty = tmp_path / "empty"
    empty.mkdir()
    assert refusal(empty, out) == (
        f"no experience store at {empty / 'experience.sqlite'}; give the directory of a run"
    )
