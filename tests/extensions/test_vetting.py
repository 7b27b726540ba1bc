from __future__ import annotations

import pytest
import torch

from ilrl.actions import ActionSequence
from ilrl.extensions.vetting import Vetting
from ilrl.records import Episode

LIFT = ActionSequence.parse("grasp:start_0 displace:target_0 retract:rest")
PUSH = ActionSequence.parse("grasp:start_0 push:target_0 retract:rest")
LIFT_TOP = ActionSequence.parse("grasp:start_1 displace:target_0 retract:rest")
ONE_BOX = (0.0, 0.0)
TWO_BOXES_TOP = (0.5, 0.5)


def state(cls=ONE_BOX, xy=(0.1, 0.2, 0.3, 0.4)) -> torch.Tensor:
    return torch.tensor([*xy, *cls], dtype=torch.float64)


#: Episode outcomes as the learner records them: (decision, approved).
OUTCOMES = {
    "autonomous": ("act", None),
    "proposal_accepted": ("propose", True),
    "proposal_rejected": ("propose", False),
    "demonstration": ("demonstrate", None),
}


def episode(n, executed, decision="autonomous", proposal=None, success=True, cls=ONE_BOX):
    """An episode of outcome ``decision`` (a demonstration with a proposal: it was rejected)."""
    if decision == "demonstration" and proposal is not None:
        decision = "proposal_rejected"
    kind, approved = OUTCOMES[decision]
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
        metrics={"collision": not success, "work": 0.2},
    )


def feed(vetting: Vetting, episodes) -> None:
    for ep in episodes:
        vetting.observe(ep, torch.tensor(ep.state, dtype=torch.float64))


def test_nothing_reaches_before_the_teacher_has_shown_a_state_sensitive_sequence():
    # Three approved pushes look exactly like three approved lifts: neither reaches.
    v = Vetting(context=(4, 5), required=3)
    feed(v, [episode(1, PUSH, "demonstration")])
    feed(v, [episode(n, PUSH, "proposal_accepted", proposal=PUSH) for n in (2, 3)])
    assert v.vetted[((0.0, 0.0), str(PUSH))] == 3
    assert not v.reaches(state(), PUSH)


def test_a_rejection_blames_the_rejected_steps_and_clears_the_shown_ones():
    v = Vetting(context=(4, 5), required=3, proven=3)
    feed(v, [episode(1, PUSH, "demonstration")])
    # The push worked before in this class; here it is rejected and a lift shown.
    feed(v, [episode(2, LIFT, "demonstration", proposal=PUSH)])
    assert v.blamed == {"push:target_0"}
    assert v.exonerated == {"displace:target_0"}
    assert v.is_tainted(state(), PUSH) and not v.is_tainted(state(), LIFT)
    feed(v, [episode(n, LIFT, "proposal_accepted", proposal=LIFT) for n in (3, 4)])
    assert v.reaches(state(), LIFT)  # three vetted successes, its steps cleared
    assert not v.reaches(state(), PUSH)  # tainted here, and its push step is blamed
    # Proven primitives carry to other classes, the vetting does not.
    assert v.is_proven("grasp") and v.is_proven("displace") and not v.is_proven("push")
    assert not v.reaches(state(TWO_BOXES_TOP), LIFT_TOP)
    feed(
        v,
        [
            episode(n, LIFT_TOP, "proposal_accepted", proposal=LIFT_TOP, cls=TWO_BOXES_TOP)
            for n in (5, 6, 7)
        ],
    )
    assert v.reaches(state(TWO_BOXES_TOP), LIFT_TOP)


def test_a_wrong_sequence_for_the_class_blames_nothing():
    # The top box's lift proposed for a single box never worked in that class: a
    # plain mistake, not a sign that its steps depend on the positions.
    v = Vetting(context=(4, 5), required=1)
    feed(v, [episode(1, LIFT, "demonstration", proposal=LIFT_TOP)])
    assert v.blamed == set() and v.exonerated == set()
    assert v.is_tainted(state(), LIFT_TOP)


def test_autonomous_successes_are_not_vetting_and_failures_taint():
    v = Vetting(context=(4, 5), required=1)
    feed(v, [episode(1, PUSH, "demonstration")])
    feed(v, [episode(2, LIFT, "demonstration", proposal=PUSH)])
    feed(v, [episode(3, LIFT)])  # autonomous: the learner's own choice proves less
    assert v.vetted[((0.0, 0.0), str(LIFT))] == 1
    feed(v, [episode(4, LIFT, success=False)])
    assert not v.reaches(state(), LIFT)


def test_positions_do_not_split_a_class():
    v = Vetting(context=(4, 5), required=1)
    feed(v, [episode(1, PUSH, "demonstration"), episode(2, LIFT, "demonstration", proposal=PUSH)])
    assert v.reaches(state(xy=(0.9, 0.9, 0.0, 0.0)), LIFT)


def test_the_lists_of_a_class_hold_its_tainted_and_reaching_sequences():
    v = Vetting(context=(4, 5), required=1)
    feed(v, [episode(1, PUSH, "demonstration"), episode(2, LIFT, "demonstration", proposal=PUSH)])
    assert v.tainted_in(state()) == [PUSH]
    assert v.reaching(state()) == [LIFT]
    assert v.tainted_in(state(TWO_BOXES_TOP)) == [] and v.reaching(state(TWO_BOXES_TOP)) == []


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="required"):
        Vetting(context=(4, 5), required=0)
    v = Vetting(context=(7,), required=1)
    with pytest.raises(ValueError, match="out of range"):
        v.reaches(state(), LIFT)
    with pytest.raises(ValueError, match="1-d"):
        v.reaches(state().unsqueeze(0), LIFT)
    with pytest.raises(TypeError, match="tensor"):
        v.reaches([0.0] * 6, LIFT)
    for context in [(-1,), (4.0,), (True,)]:
        with pytest.raises(ValueError, match="feature indices"):
            Vetting(context=context, required=1)


# ------------------------------------------------------------- proven primitives
SPLIT_A = ActionSequence.parse(
    "grasp:start_1 displace:store_a_0 grasp:start_0 push:target_0 grasp:store_a_0 "
    "displace:target_1 retract:rest"
)
SPLIT_B = ActionSequence.parse(
    "grasp:start_1 displace:store_b_0 grasp:start_0 displace:target_0 grasp:store_b_0 "
    "displace:target_1 retract:rest"
)
THREE_BOXES_BASE = (1.0, 0.0)


def test_a_vetted_sequence_of_proven_primitives_reaches():
    v = Vetting(context=(4, 5), required=1, proven=3)
    feed(v, [episode(1, LIFT, "demonstration")])
    feed(v, [episode(2, LIFT, "proposal_accepted", proposal=LIFT)])
    assert not v.reaches(state(), LIFT)  # grasp, displace and retract have 2 successes
    feed(v, [episode(3, LIFT)])  # the learner's own success proves nothing
    assert v.primitive_successes["displace"] == 2 and not v.reaches(state(), LIFT)
    feed(v, [episode(4, LIFT, "proposal_accepted", proposal=LIFT)])
    assert v.is_proven("displace") and v.reaches(state(), LIFT)
    # A proven primitive carries to sequences and classes it was never shown in,
    # but a sequence still needs its own vetting in the class.
    assert not v.reaches(state(TWO_BOXES_TOP), LIFT_TOP)
    feed(v, [episode(5, LIFT_TOP, "demonstration", cls=TWO_BOXES_TOP)])
    assert v.reaches(state(TWO_BOXES_TOP), LIFT_TOP)
    assert not v.is_proven("push")


def test_a_primitive_the_teacher_replaced_is_never_proven():
    v = Vetting(context=(4, 5), required=1, proven=2)
    feed(v, [episode(n, PUSH, "demonstration") for n in (1, 2)])
    assert v.reaches(state(), PUSH)  # two pushes look like two lifts
    feed(v, [episode(3, LIFT, "demonstration", proposal=PUSH)])
    assert v.suspect == {"push"} and not v.is_proven("push")
    assert not v.reaches(state(), PUSH)
    # Another push step, never blamed itself, is not proven either.
    push_away = ActionSequence.parse("grasp:start_0 push:store_a_0 retract:rest")
    feed(v, [episode(n, push_away, "demonstration", cls=TWO_BOXES_TOP) for n in (4, 5, 6)])
    assert not v.blamed & {str(step) for step in push_away}
    assert not v.reaches(state(TWO_BOXES_TOP), push_away)


def test_a_step_replaced_by_one_of_the_same_primitive_leaves_the_primitive_proven():
    # The teacher swapped the push for a lift and storage a for storage b: push
    # is suspect; displace and grasp did the job in other steps.
    v = Vetting(context=(4, 5), required=1, proven=1)
    feed(v, [episode(1, SPLIT_A, "demonstration", cls=THREE_BOXES_BASE)])
    feed(v, [episode(2, SPLIT_B, "demonstration", proposal=SPLIT_A, cls=THREE_BOXES_BASE)])
    assert {"displace:store_a_0", "grasp:store_a_0", "push:target_0"} == v.blamed
    assert v.suspect == {"push"}
    assert v.is_proven("displace") and v.is_proven("grasp")
    assert v.reaches(state(THREE_BOXES_BASE), SPLIT_B)
    feed(v, [episode(3, LIFT, "demonstration")])
    assert v.reaches(state(), LIFT)


def test_a_failure_after_successes_blames_the_least_proven_step():
    v = Vetting(context=(4, 5), required=1, proven=2)
    feed(v, [episode(n, LIFT, "demonstration") for n in (1, 2, 3)])
    feed(v, [episode(n, PUSH, "demonstration") for n in (4, 5)])
    assert v.reaches(state(), PUSH)
    feed(v, [episode(6, PUSH, success=False)])  # a collision where its path was blocked
    # grasp:start_0 and retract:rest worked in five successes, push:target_0 in two.
    assert v.blamed == {"push:target_0"} and v.suspect == {"push"}
    assert not v.reaches(state(), PUSH) and v.reaches(state(), LIFT)
    # A sequence that never worked in the class blames nothing when it fails.
    feed(v, [episode(7, LIFT_TOP, success=False)])
    assert v.blamed == {"push:target_0"}


@pytest.mark.parametrize("proven", [0, -1, 2.0, True])
def test_proven_must_be_a_positive_integer(proven):
    with pytest.raises(ValueError, match="proven must be an integer >= 1"):
        Vetting(context=(4, 5), required=1, proven=proven)


def test_the_steps_shown_after_a_rejection_are_cleared_without_being_proven():
    v = Vetting(context=(4, 5), required=1, proven=100)
    feed(v, [episode(1, PUSH, "demonstration")])
    feed(v, [episode(2, LIFT, "demonstration", proposal=PUSH)])
    # grasp:start_0 and retract:rest are in both: not exonerated, but cleared.
    assert v.exonerated == {"displace:target_0"}
    assert v.cleared == {str(step) for step in LIFT}
    assert not v.is_proven("displace") and v.reaches(state(), LIFT)
    # The top box's lift has an uncleared step of an unproven primitive.
    feed(v, [episode(3, LIFT_TOP, "demonstration", cls=TWO_BOXES_TOP)])
    assert not v.reaches(state(TWO_BOXES_TOP), LIFT_TOP)


def test_when_no_step_of_a_failure_stands_out_all_are_blamed():
    # Only pushes were ever shown: the collision singles out no step.
    v = Vetting(context=(4, 5), required=1, proven=2)
    feed(v, [episode(n, PUSH, "demonstration") for n in (1, 2)])
    feed(v, [episode(3, PUSH, success=False)])
    assert v.blamed == {str(step) for step in PUSH}
    assert v.suspect == {"grasp", "push", "retract"}
    feed(v, [episode(n, LIFT, "demonstration") for n in (4, 5, 6)])
    assert not v.reaches(state(), LIFT)  # the cautious side of knowing nothing


def test_ties_in_a_steps_own_successes_are_broken_by_its_primitives():
    v = Vetting(context=(4, 5), required=1, proven=2)
    odd = ActionSequence.parse(
        "grasp:start_0 displace:store_a_0 grasp:store_a_0 push:target_0 retract:rest"
    )
    feed(v, [episode(n, LIFT, "demonstration") for n in (1, 2, 3)])
    feed(v, [episode(n, odd, "demonstration") for n in (4, 5)])
    feed(v, [episode(6, odd, success=False)])
    # Three steps have 2 successes each; of their primitives push has 2, grasp
    # and displace 5.
    assert [v.step_successes[str(step)] for step in odd] == [5, 2, 2, 2, 5]
    assert v.blamed == {"push:target_0"}


def test_a_failure_makes_its_primitive_suspect_even_where_another_step_of_it_was_cleared():
    v = Vetting(context=(4, 5), required=1, proven=2)
    push_a = ActionSequence.parse("grasp:start_0 push:store_a_0 retract:rest")
    push_b = ActionSequence.parse("grasp:start_0 push:store_b_0 retract:rest")
    feed(v, [episode(1, push_a, "demonstration")])
    feed(v, [episode(2, push_b, "demonstration", proposal=push_a)])  # exonerates push:store_b_0
    feed(v, [episode(n, LIFT, "demonstration") for n in (3, 4, 5)])
    feed(v, [episode(n, PUSH, "demonstration") for n in (6, 7)])
    assert "push" not in v.suspect and v.reaches(state(), PUSH)
    feed(v, [episode(8, PUSH, success=False)])
    assert v.failed_steps == {"push:target_0"} and "push" in v.suspect
    assert not v.is_proven("push")
