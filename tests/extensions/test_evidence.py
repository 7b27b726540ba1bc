"""The evidence part: each answer is evidence about its state and sequence, and nothing more."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from ilrl.actions import ActionSequence, ActionSpace
from ilrl.decision import Decision
from ilrl.extensions import Evidence, EvidenceSettings, PartView
from ilrl.records import Episode
from ilrl.tasks.layout import StateLayout

SPACE = ActionSpace(["grasp", "lift", "push", "retract"], ["item", "goal", "rest"], max_length=4)
LAYOUT = StateLayout(continuous=(0, 1), context=(2,), local=("push",))
LIFT = ActionSequence.parse("grasp:item lift:goal retract:rest")
PUSH = ActionSequence.parse("grasp:item push:goal retract:rest")
OTHER = ActionSequence.parse("grasp:item lift:rest retract:rest")


def no_value(X):
    """A value model that knows nothing: the prior N(0, 1) everywhere."""
    return torch.zeros(X.shape[0], dtype=X.dtype), torch.ones(X.shape[0], dtype=X.dtype)


def part(layout=LAYOUT, value=no_value, **settings):
    evidence = Evidence(EvidenceSettings(**settings))
    evidence.attach(PartView(SPACE, layout, 3, 1.0, value))
    return evidence


def state(x, y, cls=0.0):
    return torch.tensor([x, y, cls], dtype=torch.float64)


def episode(n, s, executed, *, success=True, collision=False, proposal=None, approved=None):
    decision = Decision.PROPOSE if proposal is not None else Decision.DEMONSTRATE
    return Episode(
        episode=n,
        state=tuple(s.tolist()),
        decision=decision,
        approved=approved,
        proposal=proposal,
        executed=executed,
        reward=(0.8 if success else (-1.0 if collision else 0.0)),
        success=success,
        decision_score=None,
        time_s=0.0,
        metrics={"collision": collision},
    )


def lower(evidence, s, seq):
    return float(evidence.model.lower_bound(evidence.learner.inputs(s, [seq]), 2.0)[0])


GRID = [(x / 10, y / 10) for x in range(0, 6, 2) for y in range(0, 6, 2)]


def test_only_what_was_executed_is_an_outcome_a_rejection_is_not():
    e = part()
    s = state(0.1, 0.2)
    e.record(episode(1, s, PUSH, proposal=LIFT, approved=False), s)
    fits = {
        SPACE.decode(torch.tensor([code], dtype=torch.float64))[0]: g
        for (_, code), g in e.model.groups().items()
    }
    assert set(fits) == {PUSH}
    lift_group = e.model.group_of(e.learner.inputs(s, [LIFT])[0])
    push_group = e.model.group_of(e.learner.inputs(s, [PUSH])[0])
    assert lift_group is None and push_group.y.tolist() == [1.0]
    # nothing is said of a sequence that shares their steps
    assert e.model.group_of(e.learner.inputs(s, [OTHER])[0]) is None


def test_one_collision_does_not_stop_other_sequences_that_share_its_steps():
    e = part()
    for n, (x, y) in enumerate(GRID, start=1):
        e.record(episode(n, state(x, y), LIFT), state(x, y))
    crash = state(0.2, 0.2)
    e.record(episode(99, crash, PUSH, success=False, collision=True), crash)
    assert lower(e, crash, PUSH) < 0
    # the lift shares grasp:item and retract:rest with the push and still runs alone there
    assert lower(e, crash, LIFT) > 0
    assert lower(e, state(0.45, 0.05), LIFT) > 0


def test_one_contradicting_outcome_among_many_does_not_switch_autonomy_off():
    e = part()
    for n, (x, y) in enumerate(GRID, start=1):
        e.record(episode(n, state(x, y), LIFT, proposal=LIFT, approved=True), state(x, y))
    odd = state(0.2, 0.2)
    e.record(episode(50, odd, LIFT, success=False), odd)
    admitted = sum(lower(e, state(x, y), LIFT) > 0 for x, y in GRID)
    assert admitted >= len(GRID) - 2
    assert lower(e, state(0.45, 0.45), LIFT) > 0


def test_a_task_class_is_its_own_evidence():
    e = part()
    for n, (x, y) in enumerate(GRID, start=1):
        e.record(episode(n, state(x, y), LIFT), state(x, y))
    assert lower(e, state(0.2, 0.2, cls=1.0), LIFT) < 0
    assert e.candidates(state(0.2, 0.2, cls=1.0)) == []
    assert e.candidates(state(0.2, 0.2)) == [LIFT]


def test_admit_judges_tried_sequences_by_outcome_and_untried_by_value_never_local():
    e = part()
    s = state(0.2, 0.2)
    for n, (x, y) in enumerate(GRID, start=1):
        e.record(episode(n, state(x, y), LIFT), state(x, y))
    X = e.learner.inputs(s, [LIFT, OTHER, PUSH]).unsqueeze(-2)
    everything = torch.ones(3, dtype=torch.bool)
    # the value model: the lift looks bad, the others confidently good
    mean = torch.tensor([-0.5, 0.9, 0.9], dtype=torch.float64)
    variance = torch.full((3,), 0.01, dtype=torch.float64)
    admitted = e.admit(s, X, mean, variance, everything)
    # lift: tried, its outcome decides; other: untried, the value decides; push: untried and local
    assert admitted.tolist() == [True, True, False]
    # the value bound at exactly zero does not admit
    zero = torch.tensor([0.0, 0.2, 0.2], dtype=torch.float64)
    assert e.admit(s, X, zero, variance, everything).tolist() == [True, False, False]
    # what the parts before it refused stays refused
    assert not e.admit(s, X, mean, variance, torch.tensor([False, True, True]))[0]


def test_decision_weights_measure_each_positive_in_its_sequences_fitted_width():
    e = part()
    for n, (x, y) in enumerate(GRID, start=1):
        e.record(episode(n, state(x, y), LIFT), state(x, y))
    positives = torch.cat(
        [e.learner.inputs(state(0.1, 0.1), [LIFT]), e.learner.inputs(state(0.1, 0.1), [OTHER])]
    )
    w = e.decision_weights(positives)
    fit = e.model.fit_of(positives[0])
    assert w.shape == (2, 3)
    assert w[0, :2].tolist() == pytest.approx([0.25 / fit.lengthscale] * 2)
    assert w[0, 2] == 1.0 and w[1].tolist() == [1.0, 1.0, 1.0]


def test_the_proposal_is_the_tried_sequence_whose_approval_carries_furthest():
    e = part()
    for n, (x, y) in enumerate(GRID, start=1):
        e.record(episode(n, state(x, y), PUSH), state(x, y))
        e.record(episode(n, state(x, y), LIFT), state(x, y))
    s = state(0.2, 0.2)
    assert e.proposal(s, PUSH) == LIFT
    # a class where nothing was tried keeps the learner's proposal
    assert e.proposal(state(0.2, 0.2, cls=1.0), PUSH) == PUSH


def value_of(ratings):
    """A value model whose mean at each input is the rating of its sequence (else -1)."""

    def value(X):
        mean = [ratings.get(seq, -1.0) for seq in SPACE.decode(X[:, 3:])]
        return torch.tensor(mean, dtype=X.dtype), torch.full((X.shape[0],), 0.1, dtype=X.dtype)

    return value


NONSENSE = ActionSequence.parse("grasp:item grasp:goal retract:rest")


def test_where_only_a_local_sequence_works_it_asks_about_a_way_that_worked_elsewhere():
    # pushes work in class 0; a lift worked in class 1, to the rest point
    ratings = {LIFT: 0.4, NONSENSE: 0.6, OTHER: 0.3}
    e = part(value=value_of(ratings))
    for n, (x, y) in enumerate(GRID, start=1):
        e.record(episode(n, state(x, y), PUSH), state(x, y))
    s = state(0.2, 0.2)
    # nothing of grasp-lift-retract has worked anywhere yet: it asks about the push
    assert e.proposal(s, PUSH) == PUSH
    e.record(episode(50, state(0.3, 0.3, cls=1.0), OTHER), state(0.3, 0.3, cls=1.0))
    # now it asks about the push done by a lift, the way that worked in class 1; never
    # about grasp-grasp-retract, which nothing supports but the value model rates higher
    assert e.proposal(s, PUSH) == LIFT
    words, numbers = e.explain(s, LIFT)
    assert words.startswith(f"it asks about {LIFT}, not yet run in this kind of task, rather ")
    assert f"than {PUSH}, which has worked in it: a push step counts only close to" in words
    assert "in place of grasp:item push:goal retract:rest, value model mean 0.40" in numbers
    # not when the value model expects it to fail here (e.g. after its rejection)
    e_low = part(value=value_of({LIFT: -0.2, NONSENSE: 0.6}))
    for n, (x, y) in enumerate(GRID, start=1):
        e_low.record(episode(n, state(x, y), PUSH), state(x, y))
    e_low.record(episode(50, state(0.3, 0.3, cls=1.0), OTHER), state(0.3, 0.3, cls=1.0))
    assert e_low.proposal(s, PUSH) == PUSH


def test_a_sequence_without_local_steps_known_to_work_here_is_asked_about_first():
    e = part(value=value_of({OTHER: 0.9}))
    for n, (x, y) in enumerate(GRID, start=1):
        e.record(episode(n, state(x, y), PUSH), state(x, y))
        e.record(episode(n, state(x, y), LIFT), state(x, y))
    assert e.proposal(state(0.2, 0.2), PUSH) == LIFT


def test_the_alternatives_replace_or_drop_each_local_step_in_every_combination():
    e = part()
    two = ActionSequence.parse("grasp:item push:rest push:goal retract:rest")
    found = {str(seq) for seq in e._without_local(two)}
    # each push: left out, or grasp/lift/retract at its reference: 4 x 4 combinations
    assert len(found) == 16
    assert "grasp:item retract:rest" in found
    assert "grasp:item lift:rest lift:goal retract:rest" in found
    assert "grasp:item lift:goal retract:rest" in found
    assert not any("push" in seq for seq in found)


def test_the_explanation_gives_the_counts_and_how_sure_it_is():
    e = part()
    s = state(0.2, 0.2)
    assert e.explain(s, LIFT) == (
        f"it has not run {LIFT} in this kind of task yet (it acts alone only when 97.7 % sure)",
        f"outcome model of {LIFT} in this class: no outcome, prior N(0, 1)",
    )
    done = [(state(0.2, 0.2), True, False), (state(0.3, 0.2), False, False)]
    done.append((state(0.45, 0.45), False, True))
    for n, (at, success, collision) in enumerate(done, start=1):
        e.record(episode(n, at, LIFT, success=success, collision=collision), at)
    (fit,) = e.model.groups().values()
    # The posterior in closed form, from the fitted lengthscale and noise.
    S = np.array([at[:2].tolist() for at, _, _ in done])
    y = np.array([1.0, -1.0, -1.0])

    def k(a, b):
        return np.exp(-0.5 * ((a[:, None] - b[None]) ** 2).sum(-1) / fit.lengthscale**2)

    K = k(S, S) + fit.noise * np.eye(3)
    for query, where in (((0.2, 0.2), "some of them close to here"), ((0.0, 0.45), None)):
        q = np.array([query])
        mu = float((k(q, S) @ np.linalg.solve(K, y))[0])
        sd = math.sqrt(1 - float((k(q, S) @ np.linalg.solve(K, k(q, S).T))[0, 0]))
        near = float(np.sqrt(((S - q) ** 2).sum(-1)).min())
        if where is None:
            assert near > fit.lengthscale
            where = "but none of them close to here"
        sure = 0.5 * (1 + math.erf(mu / sd / math.sqrt(2)))
        words, numbers = e.explain(state(*query), LIFT)
        assert words == (
            f"it has run {LIFT} 3 times in this kind of task (1 worked, 1 failed, 1 collided), "
            f"{where}: it is {100 * sure:.0f} % sure that it works here, and it acts alone "
            f"only when 97.7 % sure"
        )
        assert numbers.startswith(
            f"outcome model of {LIFT} in this class: mean {mu:.2f}, sd {sd:.2f}, bound "
            f"mean - 2 sd = {mu - 2 * sd:.2f}; fitted lengthscale {fit.lengthscale:g} "
            f"(the nearest outcome {near:.3g} away), noise {fit.noise:g}, 3 outcomes"
        )


def test_it_needs_a_layout_and_known_local_primitives():
    with pytest.raises(ValueError, match="needs the env's state layout"):
        part(layout=None)
    bad = StateLayout(continuous=(0, 1), context=(2,), local=("slide",))
    with pytest.raises(ValueError, match=r"local primitives \['slide'\].*fix StateLayout.local"):
        part(layout=bad)


@pytest.mark.parametrize("field", ["confidence", "lengthscale"])
@pytest.mark.parametrize("value", [0.0, -1.0, True, "2"])
def test_settings_refuse_what_is_not_a_positive_number(field, value):
    with pytest.raises(ValueError, match=field):
        EvidenceSettings(**{field: value})
