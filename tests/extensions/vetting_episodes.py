"""Episodes as the learner records them, for the tests of the vetting record and broad reach."""

from __future__ import annotations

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
