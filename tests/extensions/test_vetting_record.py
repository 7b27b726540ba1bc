"""The vetting record over several episodes: evidence accumulates, classes are exact.

Each test builds the record by hand from the rules of :mod:`ilrl.extensions.vetting`
(the reference is the episode list itself) and checks what it must hold after
each episode, not only after the last.
"""

from __future__ import annotations

import dataclasses

import pytest
import torch

from ilrl.actions import ActionSequence
from ilrl.extensions.vetting import Vetting
from ilrl.records import Episode

LIFT = ActionSequence.parse("grasp:start_0 displace:target_0 retract:rest")
PUSH = ActionSequence.parse("grasp:start_0 push:target_0 retract:rest")
PUSH_A = ActionSequence.parse("grasp:start_0 push:store_a_0 retract:rest")
LIFT_A = ActionSequence.parse("grasp:start_0 displace:store_a_0 retract:rest")
CLASS = (0.0, 0.0)


def state(cls=CLASS) -> torch.Tensor:
    return torch.tensor([0.1, 0.2, 0.3, 0.4, *cls], dtype=torch.float64)


def episode(n, executed, kind="act", *, approved=None, proposal=None, success=True, cls=CLASS):
    return Episode(
        episode=n,
        state=tuple(state(cls).tolist()),
        decision=kind,
        approved=approved,
        proposal=proposal,
        executed=executed,
        reward=0.8 if success else -1.0,
        success=success,
        decision_score=None,
        time_s=0.0,
    )


def shown(n, executed, rejected=None, cls=CLASS):
    """A demonstration; with ``rejected``, after the teacher rejected that proposal."""
    if rejected is None:
        return episode(n, executed, "demonstrate", cls=cls)
    return episode(n, executed, "propose", approved=False, proposal=rejected, cls=cls)


def feed(v: Vetting, *episodes: Episode) -> None:
    for ep in episodes:
        v.observe(ep, torch.tensor(ep.state, dtype=torch.float64))


def test_the_defaults():
    v = Vetting(context=(4, 5), required=1)
    assert v.proven == 10 and v.required == 1


def test_feature_zero_may_name_the_class():
    v = Vetting(context=(0,), required=1)
    s = torch.tensor([2.0, 0.5], dtype=torch.float64)
    ep = Episode(
        episode=1,
        state=(2.0, 0.5),
        decision="demonstrate",
        approved=None,
        proposal=None,
        executed=LIFT,
        reward=0.8,
        success=True,
        decision_score=None,
        time_s=0.0,
    )
    v.observe(ep, s)
    assert v.vetted[((2.0,), str(LIFT))] == 1


@pytest.mark.parametrize("required", [True, False, 1.0, "1"])
def test_required_must_be_an_integer_not_a_bool(required):
    with pytest.raises(ValueError, match=r"required must be an integer >= 1, got"):
        Vetting(context=(4, 5), required=required)


def test_a_state_that_is_not_a_tensor_is_named():
    v = Vetting(context=(4, 5), required=1)
    with pytest.raises(TypeError, match=r"state must be a tensor of features, got list"):
        v.reaches([0.0] * 6, LIFT)


def test_a_context_feature_just_past_the_state_is_refused_by_name():
    v = Vetting(context=(4, 6), required=1)  # a state of 6 features has indices 0..5
    with pytest.raises(ValueError, match="context feature 6 is out of range for a state of 6"):
        v.reaches(state(), LIFT)


def test_context_values_are_one_class_to_nine_decimals():
    # A feature computed two ways differs in its last bits; that must not split a class.
    v = Vetting(context=(4, 5), required=1, proven=1)
    feed(v, shown(1, LIFT, cls=(0.5, 0.25)), episode(2, PUSH, success=False, cls=(0.5, 0.25)))
    near = state((0.5 + 4e-10, 0.25 - 4e-10))
    assert v.reaches(near, LIFT) and v.reaches(state((0.5, 0.25)), LIFT)
    assert v.reaching(near) == [LIFT] and v.tainted_in(near) == [PUSH]
    assert v.is_tainted(near, PUSH)
    # Beyond 9 decimals' rounding it is another class.
    assert v.reaching(state((0.5 + 2e-9, 0.25))) == []


def test_successes_are_counted_one_per_episode():
    v = Vetting(context=(4, 5), required=1)
    key = (CLASS, str(LIFT))
    feed(v, episode(1, LIFT))
    assert v.successes[key] == 1
    feed(v, episode(2, LIFT), shown(3, LIFT))
    assert v.successes[key] == 3 and v.vetted[key] == 1


def test_blame_exoneration_and_clearing_accumulate_over_rejections():
    v = Vetting(context=(4, 5), required=1, proven=100)
    # The push worked, then was rejected and a lift shown.
    feed(v, shown(1, PUSH), shown(2, LIFT, rejected=PUSH))
    assert v.blamed == {"push:target_0"}
    assert v.exonerated == {"displace:target_0"}
    assert v.cleared == {str(s) for s in LIFT}
    # Another push worked, then was rejected and another lift shown.
    feed(v, shown(3, PUSH_A), shown(4, LIFT_A, rejected=PUSH_A))
    assert v.blamed == {"push:target_0", "push:store_a_0"}
    assert v.exonerated == {"displace:target_0", "displace:store_a_0"}
    assert v.cleared == {str(s) for s in LIFT} | {str(s) for s in LIFT_A}


def test_one_earlier_success_is_enough_to_blame_a_failure():
    v = Vetting(context=(4, 5), required=1, proven=2)
    feed(v, shown(1, LIFT), shown(2, LIFT), shown(3, PUSH))
    feed(v, episode(4, PUSH, success=False))
    assert v.blamed == {"push:target_0"}


def test_failures_blame_and_keep_the_earlier_blame():
    v = Vetting(context=(4, 5), required=1, proven=100)
    feed(v, shown(1, PUSH), shown(2, LIFT, rejected=PUSH))
    assert v.blamed == {"push:target_0"}
    # The lift of storage a worked twice and then failed: its least proven step
    # (displace:store_a_0, 2 successes against 3 and more) is blamed too.
    feed(v, shown(3, LIFT_A), shown(4, LIFT_A), episode(5, LIFT_A, success=False))
    assert v.failed_steps == {"displace:store_a_0"}
    assert v.blamed == {"push:target_0", "displace:store_a_0"}
    # A second failure, of the push of storage a, adds its own step.
    feed(v, shown(6, PUSH_A), episode(7, PUSH_A, success=False))
    assert v.failed_steps == {"displace:store_a_0", "push:store_a_0"}
    assert v.blamed == {"push:target_0", "displace:store_a_0", "push:store_a_0"}


def test_a_blamed_step_keeps_a_sequence_from_reaching_even_where_it_was_cleared():
    v = Vetting(context=(4, 5), required=1, proven=100)
    # displace:target_0 is cleared (shown after the push was rejected) ...
    feed(v, shown(1, PUSH), shown(2, LIFT, rejected=PUSH))
    assert "displace:target_0" in v.cleared and v.reaches(state(), LIFT)
    # ... and later blamed, when a lift that had worked was rejected for a push.
    other = (0.5, 0.5)
    feed(v, shown(3, LIFT, cls=other), shown(4, PUSH, rejected=LIFT, cls=other))
    assert "displace:target_0" in v.blamed and "displace:target_0" in v.cleared
    assert not v.reaches(state(), LIFT)


# ---------------------------------------- which step a failure blames, revised
# The Panda's words: a vertical hand (grasp) cannot reach a far item, a leaning
# one (reach) can; drop and place work wherever the item is held.
GRASP_DROP = ActionSequence.parse("grasp:item drop:bin retract:rest")
REACH_DROP = ActionSequence.parse("reach:item drop:bin retract:rest")
GRASP_SHELF = ActionSequence.parse("grasp:item place:shelf retract:rest")
STURDY, FRAGILE = (0.0, 0.0), (1.0, 0.0)


def test_a_failures_guess_gives_way_to_the_step_the_teacher_replaced():
    v = Vetting(context=(4, 5), required=1, proven=100)
    feed(v, shown(1, GRASP_DROP, cls=STURDY))
    feed(v, *(shown(n, GRASP_SHELF, cls=FRAGILE) for n in (2, 3)))
    # Out of reach: of its steps drop:bin has the fewest successes, so it is the guess.
    feed(v, episode(4, GRASP_DROP, success=False, cls=STURDY))
    assert v.blamed == v.failed_steps == {"drop:bin"}
    # The teacher replaces grasp:item by reach:item and keeps drop:bin: the
    # step that depends on the state is grasp:item, which explains the failure too.
    feed(v, shown(5, REACH_DROP, rejected=GRASP_DROP, cls=STURDY))
    assert v.replaced == {"grasp:item"}
    assert v.blamed == v.failed_steps == {"grasp:item"}
    assert v.suspect == {"grasp"}
    # So the leaning hand's sequence, its steps cleared, reaches across the class.
    assert v.reaches(state(STURDY), REACH_DROP)


def test_a_failure_with_a_step_already_blamed_blames_only_that_step():
    v = Vetting(context=(4, 5), required=1, proven=100)
    feed(v, shown(1, GRASP_DROP, cls=STURDY), shown(2, REACH_DROP, rejected=GRASP_DROP, cls=STURDY))
    assert v.blamed == {"grasp:item"} and v.failed_steps == set()
    feed(v, shown(3, GRASP_SHELF, cls=FRAGILE))
    # place:shelf is the least proven step, but grasp:item is known to depend on
    # the state: it explains the failure, and now also failed (its primitive is suspect).
    feed(v, episode(4, GRASP_SHELF, success=False, cls=FRAGILE))
    assert v.blamed == v.failed_steps == {"grasp:item"}
    assert "place:shelf" not in v.blamed


def test_a_guess_that_no_replaced_step_explains_stays():
    v = Vetting(context=(4, 5), required=1, proven=100)
    feed(v, shown(1, PUSH), shown(2, LIFT), shown(3, LIFT))
    feed(v, episode(4, PUSH, success=False))  # push:target_0 is the least proven
    assert v.blamed == {"push:target_0"}
    # A later replacement of a step the failed push does not hold changes nothing for it.
    feed(v, shown(5, LIFT_A), shown(6, PUSH_A, rejected=LIFT_A))
    assert v.replaced == {"displace:store_a_0"}
    assert v.blamed == {"push:target_0", "displace:store_a_0"}
    assert v.failed_steps == {"push:target_0"}


# ------------------------------------------------ failures known to be harmless
def test_a_blamed_step_is_harmless_once_it_failed_without_a_collision_and_never_with_one():
    v = Vetting(context=(4, 5), required=1, proven=100)
    feed(v, shown(1, GRASP_DROP, cls=STURDY), shown(2, REACH_DROP, rejected=GRASP_DROP, cls=STURDY))
    # Blamed by the rejection alone: what its failure would do is unknown.
    assert v.blamed == {"grasp:item"} and v.harmless == set()
    # Out of reach, nothing hit: its failures are harmless so far.
    feed(v, shown(3, GRASP_SHELF, cls=FRAGILE), episode(4, GRASP_SHELF, success=False, cls=FRAGILE))
    assert v.failed_safely == {str(s) for s in GRASP_SHELF}
    assert v.harmless == {"grasp:item"}
    # One collision of a sequence with the step, and it is not.
    crash = dataclasses.replace(
        episode(5, GRASP_DROP, success=False, cls=STURDY), metrics={"collision": True}
    )
    feed(v, crash)
    assert v.collided == {str(s) for s in GRASP_DROP}
    assert v.harmless == set()


PAD = ActionSequence.parse("reach:item place:pad grasp:pad place:shelf retract:rest")


def test_a_rejection_answered_by_a_shorter_sequence_blames_and_taints_nothing():
    v = Vetting(context=(4, 5), required=1, proven=100)
    feed(v, shown(1, PAD, cls=FRAGILE))
    # Near the shelf the teacher prefers the direct sequence, two steps shorter:
    # the pad plan was roundabout there, not wrong.
    feed(v, shown(2, GRASP_SHELF, rejected=PAD, cls=FRAGILE))
    assert v.blamed == v.replaced == set() and v.exonerated == set()
    assert not v.is_tainted(state(FRAGILE), PAD)
    assert v.reaching(state(FRAGILE)) == []  # its steps are neither cleared nor proven
    # Answered by a longer sequence, the rejection says the proposal fails there.
    feed(v, shown(3, GRASP_SHELF, cls=FRAGILE), shown(4, PAD, rejected=GRASP_SHELF, cls=FRAGILE))
    assert v.replaced == {"grasp:item"} and v.is_tainted(state(FRAGILE), GRASP_SHELF)
    assert v.reaching(state(FRAGILE)) == [PAD]
