"""A teacher's recorded answers, replayed into a learner (a person's session as a test).

A run's ``episodes.csv`` (or any table with the columns ``episode``,
``decision``, ``approved``, ``proposal`` and ``executed``) says what a teacher
answered in each episode: which proposals they approved or rejected and what
they demonstrated, and, where a person had a say over the autonomous
episodes, which of the robot's own sequences they let run (``act``,
approved 1), stopped (``act``, approved 0) or marked wrong afterwards (the
optional column ``corrects``: the episode that corrects it, in its state).
:func:`episodes_from_answers` re-simulates those answers
in the states the run's seed gives, and :func:`replay_answers` feeds them to a
learner as its experience, exactly as ``--resume`` would, so that a person's
session can be continued by a scripted teacher, or by another learner, and
the same answers give the same model.

Example:
    >>> rows = read_answers("person_single_box_seed0.csv")
    >>> replay_answers(learner, rows)       # episodes 1..21 as the person answered
    >>> outcomes = list(learner.run(30))    # then the learner's own teacher goes on
"""

from __future__ import annotations

import csv
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ilrl.actions import ActionSequence
from ilrl.decision import Decision
from ilrl.records import Episode, metrics_from_info
from ilrl.seeding import int_seed
from ilrl.tasks.contract import action_space_of, step_problem

__all__ = ["AnswersError", "episodes_from_answers", "read_answers", "replay_answers"]

#: The columns a table of answers needs.
COLUMNS = ("episode", "decision", "approved", "proposal", "executed")


class AnswersError(ValueError):
    """A table of answers that cannot be replayed; the message names the row and the fix."""


def read_answers(path: str | Path) -> list[dict[str, str]]:
    """The rows of a CSV file of answers (see the module docs).

    Raises:
        AnswersError: If the file lacks one of :data:`COLUMNS`.
    """
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        missing = [c for c in COLUMNS if c not in (reader.fieldnames or ())]
        if missing:
            raise AnswersError(
                f"{path}: the answers need the columns {', '.join(COLUMNS)}; "
                f"{', '.join(missing)} missing"
            )
        return list(reader)


def _approved(row: Mapping[str, str], episode: int) -> bool | None:
    text = (row.get("approved") or "").strip().lower()
    if text in ("", "none"):
        return None
    if text in ("1", "true"):
        return True
    if text in ("0", "false"):
        return False
    raise AnswersError(f"episode {episode}: approved must be 1, 0 or empty, got {text!r}")


def episodes_from_answers(env: Any, rows: Iterable[Mapping[str, str]], seed: int) -> list[Episode]:
    """The episodes a teacher's answers make, re-simulated in the run's states.

    Each episode's state is the env's reset with the seed the learner uses
    (:func:`~ilrl.seeding.int_seed` of ``seed``, the episode and ``"env"``);
    its executed sequence is stepped there for the reward and the metrics. A
    correction (``corrects`` set) is in the state of the episode it corrects,
    which must be an earlier autonomous one whose executed sequence is the
    correction's ``proposal``.

    Args:
        env: The task's env (reset and stepped).
        rows: The answers, consecutive from episode 1.
        seed: The run's seed.

    Raises:
        AnswersError: For a gap in the episodes, an unknown decision, a
            proposal row whose approval does not match what was executed, or a
            correction of an episode that was not autonomous.
    """
    space = action_space_of(env)
    episodes: list[Episode] = []
    for expected, row in enumerate(rows, start=1):
        try:
            number = int(row["episode"])
        except (KeyError, ValueError):
            raise AnswersError(f"row {expected}: episode must be an integer") from None
        if number != expected:
            raise AnswersError(
                f"the answers must be consecutive from episode 1: expected {expected}, got {number}"
            )
        try:
            decision = Decision(row["decision"])
        except ValueError:
            raise AnswersError(
                f"episode {number}: decision must be act, propose or demonstrate, "
                f"got {row['decision']!r}"
            ) from None
        approved = _approved(row, number)
        proposal = row.get("proposal") or None
        try:
            executed = space.validate(ActionSequence.parse(row["executed"]))
            proposed = space.validate(ActionSequence.parse(proposal)) if proposal else None
        except (TypeError, ValueError) as exc:
            raise AnswersError(f"episode {number}: {exc}") from None
        corrects = _corrects(row, number, episodes, proposed)
        obs, _ = env.reset(seed=int_seed(seed, number if corrects is None else corrects, "env"))
        _, reward, _, _, info = env.step(executed)
        problem = step_problem(info, reward)
        if problem is not None:
            raise AnswersError(f"episode {number}: the env's step({executed}): {problem}")
        try:
            episodes.append(
                Episode(
                    episode=number,
                    state=tuple(float(v) for v in np.asarray(obs, dtype=np.float64).reshape(-1)),
                    decision=decision,
                    approved=approved,
                    proposal=proposed,
                    executed=executed,
                    reward=float(reward),
                    success=bool(info["success"]),
                    decision_score=None,
                    time_s=0.0,
                    metrics=metrics_from_info(info),
                    corrects=corrects,
                )
            )
        except (TypeError, ValueError) as exc:
            raise AnswersError(str(exc)) from None
    return episodes


def _corrects(
    row: Mapping[str, str], number: int, earlier: list[Episode], proposal: ActionSequence | None
) -> int | None:
    """The earlier autonomous episode a row corrects (its ``corrects`` cell), if any."""
    text = (row.get("corrects") or "").strip()
    if not text:
        return None
    try:
        corrects = int(text)
    except ValueError:
        raise AnswersError(
            f"episode {number}: corrects must be an earlier episode's number or empty, got {text!r}"
        ) from None
    if not 1 <= corrects < number:
        raise AnswersError(
            f"episode {number}: corrects must name an earlier episode (1..{number - 1}), "
            f"got {corrects}"
        )
    wrong = earlier[corrects - 1]
    if wrong.outcome != "autonomous":
        raise AnswersError(
            f"episode {number} corrects episode {corrects}, which was "
            f"{wrong.outcome.replace('_', ' ')}; only an autonomous episode is marked wrong"
        )
    if proposal != wrong.executed:
        raise AnswersError(
            f"episode {number} corrects episode {corrects}: its proposal must be what that "
            f"episode executed, {wrong.executed}; got {proposal}"
        )
    return corrects


def replay_answers(learner: Any, rows: Iterable[Mapping[str, str]]) -> list[Episode]:
    """Feed a teacher's answers to ``learner`` as its first episodes (see the module docs).

    Returns:
        The replayed episodes; the learner's next episode is the one after them.
    """
    episodes = episodes_from_answers(learner.env, rows, learner.seed)
    learner.replay(episodes)
    return episodes
