"""The learner's settings and plans: every refusal names the bad setting, its value and the fix.

The messages are compared whole (each refused setting is checked alone, and
then several at once), so a bound that moved (``>`` against ``>=``), a value
that is no longer shown, or a check that no longer runs is seen. No env is
needed: these are the checks made before a learner is built.
"""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import pytest

from ilrl.actions import ActionSequence
from ilrl.decision import ACT, DEMONSTRATE, PROPOSE
from ilrl.extensions import BroadReach, BroadReachSettings, SafeSet, SafeSetSettings
from ilrl.learner import LearnerSettings, Plan

LIFT = ActionSequence.parse("grasp:start_0 displace:target_0 retract:rest")

#: Settings without the parts: the numbers can be checked one at a time.
BARE = dict(safe_set=None, broad_reach=None)


def refusal(**fields) -> str:
    with pytest.raises(ValueError) as info:
        LearnerSettings(**fields)
    message = str(info.value)
    prefix = "invalid LearnerSettings: "
    assert message.startswith(prefix)
    return message[len(prefix) :]


# ------------------------------------------------------------------ numbers
@pytest.mark.parametrize(
    "name", ["theta", "q_max", "success_lengthscale", "failure_lengthscale", "state_scale"]
)
@pytest.mark.parametrize(
    "value, message",
    [
        (0, "{name} must be > 0, got 0"),
        (0.0, "{name} must be > 0, got 0.0"),
        (-0.5, "{name} must be > 0, got -0.5"),
        (-3, "{name} must be > 0, got -3"),
        (float("nan"), "{name} must be a finite number, got nan"),
        (float("inf"), "{name} must be a finite number, got inf"),
        (-float("inf"), "{name} must be a finite number, got -inf"),
        (True, "{name} must be a finite number, got True"),
        (False, "{name} must be a finite number, got False"),
        ("0.3", "{name} must be a finite number, got '0.3'"),
        (None, "{name} must be a finite number, got None"),
    ],
)
def test_a_positive_setting_is_refused_at_zero_below_and_when_not_a_number(name, value, message):
    if name == "state_scale" and value is None:
        # ``None`` is the unscaled observation, a valid choice (the paper's).
        assert LearnerSettings(**BARE, state_scale=None).state_scale is None
        return
    assert refusal(**BARE, **{name: value}) == message.format(name=name)


@pytest.mark.parametrize(
    "name", ["theta", "q_max", "success_lengthscale", "failure_lengthscale", "state_scale"]
)
@pytest.mark.parametrize("value", [1e-300, 5e-324, 0.25, 1, 7, 1e300])
def test_any_finite_positive_value_of_a_positive_setting_is_kept(name, value):
    s = LearnerSettings(**BARE, **{name: value})
    assert getattr(s, name) == value


def test_alpha_may_be_zero_but_not_below():
    assert LearnerSettings(alpha=0).alpha == 0
    assert LearnerSettings(alpha=0.0).alpha == 0.0
    assert LearnerSettings(alpha=5e-324).alpha == 5e-324
    assert refusal(alpha=-1e-9) == "alpha must be >= 0, got -1e-09"
    assert refusal(alpha=-2) == "alpha must be >= 0, got -2"
    assert refusal(alpha=float("inf")) == "alpha must be a finite number, got inf"
    assert refusal(alpha=True) == "alpha must be a finite number, got True"


def test_every_problem_is_named_in_one_message_in_field_order():
    got = refusal(
        theta=0,
        alpha=-1,
        q_max=math.nan,
        success_lengthscale=-1.0,
        failure_lengthscale=True,
        state_scale=0,
        weighting="mean",
        **BARE,
    )
    assert got == "; ".join(
        [
            "theta must be > 0, got 0",
            "alpha must be >= 0, got -1",
            "q_max must be a finite number, got nan",
            "success_lengthscale must be > 0, got -1.0",
            "failure_lengthscale must be a finite number, got True",
            "state_scale must be > 0, got 0",
            "weighting must be one of ('precision', 'reduction'), got 'mean'",
        ]
    )


@pytest.mark.parametrize("weighting", ["precision", "reduction"])
def test_both_weightings_are_accepted(weighting):
    assert LearnerSettings(weighting=weighting).weighting == weighting


@pytest.mark.parametrize("weighting", ["Precision", "", "precision ", None])
def test_any_other_weighting_is_refused_with_the_choices(weighting):
    expected = f"weighting must be one of ('precision', 'reduction'), got {weighting!r}"
    assert refusal(weighting=weighting) == expected


# -------------------------------------------------------------------- parts
def test_a_safe_set_that_is_not_its_settings_is_refused():
    assert refusal(safe_set="yes", broad_reach=None) == (
        "safe_set must be SafeSetSettings or None, got 'yes'"
    )
    assert refusal(safe_set=2.0, broad_reach=None) == (
        "safe_set must be SafeSetSettings or None, got 2.0"
    )


def test_broad_reach_that_is_not_its_settings_is_refused():
    # An object that only looks like the settings (it has a strict bound) is named.
    fake = SimpleNamespace(strict_confidence=5.0)
    assert refusal(broad_reach=fake) == (
        f"broad_reach must be BroadReachSettings or None, got {fake!r}"
    )
    # And one that does not look like them at all gets the same message, not an AttributeError.
    assert refusal(broad_reach="on") == "broad_reach must be BroadReachSettings or None, got 'on'"
    assert refusal(safe_set=2.0) == "safe_set must be SafeSetSettings or None, got 2.0"


def test_broad_reach_without_a_safe_set_says_it_needs_one():
    assert refusal(safe_set=None) == "broad_reach widens the safe set, so it needs safe_set"


def test_broad_reach_without_state_scale_says_it_needs_it():
    assert refusal(state_scale=None) == (
        "broad_reach scales the continuous features, so it needs state_scale (and a state layout)"
    )


def test_broad_reach_without_safe_set_or_scale_names_both():
    assert refusal(safe_set=None, state_scale=None) == (
        "broad_reach widens the safe set, so it needs safe_set; "
        "broad_reach scales the continuous features, so it needs state_scale (and a state layout)"
    )


def test_the_strict_bound_may_equal_the_safe_sets_but_not_fall_below_it():
    same = LearnerSettings(
        safe_set=SafeSetSettings(3.0), broad_reach=BroadReachSettings(strict_confidence=3.0)
    )
    assert same.broad_reach.strict_confidence == same.safe_set.confidence == 3.0
    assert refusal(
        safe_set=SafeSetSettings(3.0), broad_reach=BroadReachSettings(strict_confidence=2.5)
    ) == (
        "broad_reach.strict_confidence (2.5) can only tighten the safe set: give a value "
        ">= safe_set.confidence (3.0)"
    )


def test_the_local_scale_may_equal_the_state_scale_but_not_fall_below_it():
    same = LearnerSettings(state_scale=0.5, broad_reach=BroadReachSettings(local_scale=0.5))
    assert same.broad_reach.local_scale == same.state_scale == 0.5
    assert refusal(state_scale=0.8, broad_reach=BroadReachSettings(local_scale=0.6)) == (
        "broad_reach.local_scale (0.6) can only narrow the local primitives' state kernel: "
        "give a value >= state_scale (0.8)"
    )
    for bad in (0.0, -1.0, float("nan"), True, "1"):
        with pytest.raises(ValueError, match=r"^broad_reach\.local_scale must be a number > 0"):
            BroadReachSettings(local_scale=bad)


def test_the_parts_follow_the_settings_in_order():
    s = LearnerSettings(
        safe_set=SafeSetSettings(1.5), broad_reach=BroadReachSettings(strict_confidence=4.0)
    )
    safe, reach = s.parts()
    assert type(safe) is SafeSet and safe.confidence == 1.5
    # Broad reach's reach model is bounded by the safe set's kappa.
    assert type(reach) is BroadReach and reach.confidence == 1.5
    assert reach.settings == BroadReachSettings(strict_confidence=4.0)
    (only,) = LearnerSettings(safe_set=SafeSetSettings(0.5), broad_reach=None).parts()
    assert type(only) is SafeSet and only.confidence == 0.5
    assert LearnerSettings(**BARE).parts() == []
    assert LearnerSettings.paper().parts() == []
    # Fresh parts every time: two learners never share one.
    assert s.parts()[0] is not s.parts()[0]


def test_without_extensions_keeps_every_other_setting():
    s = LearnerSettings(theta=0.4, alpha=0.3, q_max=2.0, failure_lengthscale=0.1)
    bare = s.without_extensions()
    assert bare.safe_set is None and bare.broad_reach is None
    assert bare == dataclasses.replace(s, safe_set=None, broad_reach=None)
    assert s.safe_set == SafeSetSettings()  # the original is unchanged


@pytest.mark.parametrize(
    "fields, needs",
    [
        ({}, True),
        (dict(**BARE), True),  # scaled by the groups
        (dict(state_scale=None, **BARE), False),  # the observation as it is
    ],
)
def test_a_layout_is_needed_exactly_when_the_state_is_scaled_or_reached(fields, needs):
    assert LearnerSettings(**fields).needs_layout is needs
    assert LearnerSettings.paper().needs_layout is False


def test_the_papers_settings_are_as_written():
    p = LearnerSettings.paper()
    assert (p.theta, p.alpha, p.q_max) == (0.25, 1.0, 1.0)
    assert (p.success_lengthscale, p.failure_lengthscale) == (0.25, 0.055)
    assert (p.state_scale, p.weighting, p.safe_set, p.broad_reach) == (
        None,
        "reduction",
        None,
        None,
    )
    assert p.model_kwargs == {}


# -------------------------------------------------------------------- plans
@pytest.mark.parametrize("kind", [ACT, PROPOSE, DEMONSTRATE, "act", "propose", "demonstrate"])
def test_a_plan_takes_a_decision_or_its_value(kind):
    seq = None if kind in (DEMONSTRATE, "demonstrate") else LIFT
    plan = Plan(kind, seq, 0.5, "why", "score", 0.25)
    assert (
        plan.kind
        is {"act": ACT, "propose": PROPOSE, "demonstrate": DEMONSTRATE}[
            str(getattr(kind, "value", kind))
        ]
    )
    assert (plan.sequence, plan.score, plan.reason, plan.cause, plan.threshold) == (
        seq,
        0.5,
        "why",
        "score",
        0.25,
    )


def test_a_plan_refuses_an_unknown_kind_by_name():
    with pytest.raises(ValueError) as info:
        Plan("explore", LIFT)  # type: ignore[arg-type]
    assert str(info.value) == (
        "a plan's kind must be 'act', 'propose' or 'demonstrate', got 'explore'"
    )
    assert info.value.__cause__ is None and info.value.__suppress_context__


@pytest.mark.parametrize("kind", ["act", "propose"])
def test_a_plan_to_act_or_propose_needs_its_sequence(kind):
    with pytest.raises(ValueError) as info:
        Plan(kind)
    assert str(info.value) == f"a plan to {kind} needs a sequence"


def test_a_plan_to_ask_for_a_demonstration_needs_none():
    plan = Plan(DEMONSTRATE)
    assert (plan.sequence, plan.score, plan.reason, plan.cause, plan.threshold) == (
        None,
        None,
        "",
        "",
        None,
    )
