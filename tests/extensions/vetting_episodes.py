"""Episodes as the learner records them, for the tests of the vetting record and broad reach."""

from __future__ import annotations

import torch

from ilrl.actions import ActionSequence
from ilrl.records import Episode

#: A one-box state: the four positions, then the class (box count, box).
STATE = (0.1, 0.2, 0.3, 0.4, 0.0, 0.0)


def record(
    n: int,
    executed: ActionSequence,
    decision: str = "act",
    *,
    success: bool = True,
    proposal: ActionSequence | None = None,
    collision: bool = False,
    state: tuple[float, ...] = STATE,
) -> Episode:
    """Episode ``n``: a rejected proposal answered by ``executed`` when ``proposal`` is given."""
    return Episode(
        episode=n,
        state=state,
        decision=decision,
        approved=False if proposal is not None else None,
        proposal=proposal,
        executed=executed,
        reward=0.8 if success else -1.0,
        success=success,
        decision_score=None,
        time_s=0.0,
        metrics={"collision": collision},
    )


def learner_after(env, episodes, **reach):
    """A learner that plans only, after ``episodes`` (``(sequence, decision, success)``) at the
    state of ``env.reset(seed=0)``; its broad-reach part, built with ``reach``; that state's
    features."""
    from ilrl.extensions import BroadReachSettings
    from ilrl.learner import InteractiveLearner, LearnerSettings

    obs, _ = env.reset(seed=0)
    state = tuple(float(v) for v in obs)
    settings = LearnerSettings(broad_reach=BroadReachSettings(**reach))
    learner = InteractiveLearner(env, None, None, settings)
    learner.replay([
        record(n, seq, decision, success=success, state=state)
        for n, (seq, decision, success) in enumerate(episodes, start=1)
    ])  # fmt: skip
    (part,) = [p for p in learner.parts if p.name == "broad_reach"]
    return learner, part, learner.features(obs)


def candidate_rows(learner, state, seqs) -> torch.Tensor:
    """The ``b x 1 x d`` candidate rows of ``seqs`` at ``state``, as the learner builds them."""
    A = learner.space.encode(seqs, dtype=state.dtype)
    return torch.cat([state.expand(len(seqs), -1), A], -1).unsqueeze(1)
