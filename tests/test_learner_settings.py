"""The learner's settings and plans: every refusal names the bad setting, its value and the fix.

The settings are a strict pydantic table (:class:`~ilrl.tables.Table`): a
refusal is a :class:`pydantic.ValidationError` (a ``ValueError``), and its
problems, as :func:`~ilrl.tables.problems` words them for the ``[learner]``
table, are compared whole (each refused setting is checked alone, and then
several at once), so a bound that moved (``>`` against ``>=``), a value that
is no longer shown, or a check that no longer runs is seen. No env is
needed: these are the checks made before a learner is built.
"""

from __future__ import annotations

import math

import pytest
from pydantic import ValidationError

from ilrl.actions import ActionSequence
from ilrl.decision import ACT, DEMONSTRATE, PROPOSE
from ilrl.extensions import Evidence, EvidenceSettings
from ilrl.learner import LearnerSettings, Plan
from ilrl.tables import problems

LIFT = ActionSequence.parse("grasp:start_0 displace:target_0 retract:rest")

#: Settings without the parts: the numbers can be checked one at a time.
BARE = dict(evidence=None)


def refusal(**fields) -> str:
    """The problems of ``LearnerSettings(**fields)``, one per line joined by ``"; "``."""
    with pytest.raises(ValueError) as info:
        LearnerSettings(**fields)
    assert isinstance(info.value, ValidationError)
    return "; ".join(problems(info.value, "learner", LearnerSettings))


# ------------------------------------------------------------------ numbers
POSITIVE = ["theta", "q_max", "state_scale"]
WIDTHS = ["success_lengthscale", "failure_lengthscale"]


@pytest.mark.parametrize("name", POSITIVE + WIDTHS)
@pytest.mark.parametrize(
    "value, message",
    [
        (-0.5, "[learner] {name}: must be in {range}, got -0.5"),
        (-3, "[learner] {name}: must be in {range}, got -3"),
        (1e300, "[learner] {name}: must be in {range}, got 1e+300"),
        (float("nan"), "[learner] {name}: expected a finite number, got nan"),
        (float("inf"), "[learner] {name}: expected a finite number, got inf"),
        (-float("inf"), "[learner] {name}: expected a finite number, got -inf"),
        (True, "[learner] {name}: expected a number, got true (a boolean)"),
        (False, "[learner] {name}: expected a number, got false (a boolean)"),
        (
            "0.3",
            "[learner] {name}: expected a number, got the string '0.3'; "
            "write a number without quotes",
        ),
        (None, "[learner] {name}: expected a number, got None (NoneType)"),
    ],
)
def test_a_positive_setting_is_refused_below_its_range_and_when_not_a_number(name, value, message):
    if name == "state_scale" and value is None:
        # ``None`` is the unscaled observation, a valid choice (the paper's).
        assert LearnerSettings(**BARE, state_scale=None).state_scale is None
        return
    bounds = "(0, 1e+06]" if name in POSITIVE else "[1e-06, 1e+06]"
    assert refusal(**BARE, **{name: value}) == message.format(name=name, range=bounds)


@pytest.mark.parametrize("name", POSITIVE + WIDTHS)
@pytest.mark.parametrize("value", [0, 0.0])
def test_a_positive_setting_is_refused_at_zero(name, value):
    bounds = "(0, 1e+06]" if name in POSITIVE else "[1e-06, 1e+06]"
    assert refusal(**BARE, **{name: value}) == (
        f"[learner] {name}: must be in {bounds}, got {value:g}"
    )


@pytest.mark.parametrize("name", POSITIVE)
@pytest.mark.parametrize("value", [1e-300, 5e-324, 0.25, 1, 7, 1e6])
def test_any_value_in_range_of_a_positive_setting_is_kept(name, value):
    s = LearnerSettings(**BARE, **{name: value})
    assert getattr(s, name) == value


@pytest.mark.parametrize("name", WIDTHS)
@pytest.mark.parametrize("value", [1e-6, 0.055, 0.25, 1, 7, 1e6])
def test_any_width_in_range_is_kept(name, value):
    s = LearnerSettings(**BARE, **{name: value})
    assert getattr(s, name) == value


@pytest.mark.parametrize("name", WIDTHS)
@pytest.mark.parametrize("value", [1e-300, 5e-324, 9.99e-7])
def test_a_width_below_its_floor_is_refused(name, value):
    assert refusal(**BARE, **{name: value}) == (
        f"[learner] {name}: must be in [1e-06, 1e+06], got {value:g}"
    )


def test_alpha_may_be_zero_but_not_below():
    assert LearnerSettings(alpha=0).alpha == 0
    assert LearnerSettings(alpha=0.0).alpha == 0.0
    assert LearnerSettings(alpha=5e-324).alpha == 5e-324
    assert refusal(alpha=-1e-9) == "[learner] alpha: must be in [0, 1e+06], got -1e-09"
    assert refusal(alpha=-2) == "[learner] alpha: must be in [0, 1e+06], got -2"
    assert refusal(alpha=float("inf")) == "[learner] alpha: expected a finite number, got inf"
    assert refusal(alpha=True) == "[learner] alpha: expected a number, got true (a boolean)"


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
            "[learner] theta: must be in (0, 1e+06], got 0",
            "[learner] alpha: must be in [0, 1e+06], got -1",
            "[learner] q_max: expected a finite number, got nan",
            "[learner] success_lengthscale: must be in [1e-06, 1e+06], got -1",
            "[learner] failure_lengthscale: expected a number, got true (a boolean)",
            "[learner] state_scale: must be in (0, 1e+06], got 0",
            "[learner] weighting: expected one of 'precision' or 'reduction', "
            "got the string 'mean'",
        ]
    )


def test_a_refusal_is_a_value_error_naming_every_bad_field():
    with pytest.raises(ValueError) as info:
        LearnerSettings(theta=-1, weighting="mean")
    message = str(info.value)
    assert "theta" in message and "weighting" in message and "alpha" not in message


@pytest.mark.parametrize("weighting", ["precision", "reduction"])
def test_both_weightings_are_accepted(weighting):
    assert LearnerSettings(weighting=weighting).weighting == weighting


@pytest.mark.parametrize(
    "weighting, shown",
    [
        ("Precision", "the string 'Precision'"),
        ("", "the string ''"),
        ("precision ", "the string 'precision '"),
        (None, "None (NoneType)"),
    ],
)
def test_any_other_weighting_is_refused_with_the_choices(weighting, shown):
    expected = f"[learner] weighting: expected one of 'precision' or 'reduction', got {shown}"
    assert refusal(weighting=weighting) == expected


def test_an_unknown_setting_is_refused_with_the_valid_keys():
    keys = (
        "preset, theta, alpha, q_max, success_lengthscale, failure_lengthscale, state_scale, "
        "weighting, evidence"
    )
    assert refusal(model_kwargs={}) == f"[learner] unknown key 'model_kwargs'; valid keys: {keys}"
    assert refusal(thetta=0.3) == (
        f"[learner] unknown key 'thetta' (did you mean 'theta'?); valid keys: {keys}"
    )


def test_the_settings_are_frozen():
    s = LearnerSettings()
    with pytest.raises(ValidationError):
        s.theta = 0.5  # type: ignore[misc]
    assert s.theta == 0.25


# -------------------------------------------------------------------- parts
def test_evidence_that_is_not_its_settings_is_refused():
    assert refusal(evidence="yes") == (
        "[learner] evidence: expected a table of settings, got the string 'yes'"
    )
    assert refusal(evidence=2.0) == (
        "[learner] evidence: expected a table of settings, got 2.0 (float)"
    )


@pytest.mark.parametrize(
    "fields, message",
    [
        (dict(confidence=0), "[learner.evidence] confidence: must be in (0, 100], got 0"),
        (dict(confidence=101), "[learner.evidence] confidence: must be in (0, 100], got 101"),
        (dict(lengthscale=0.0), "[learner.evidence] lengthscale: must be in (0, 1e+06], got 0"),
        (
            dict(lengthscale=True),
            "[learner.evidence] lengthscale: expected a number, got true (a boolean)",
        ),
    ],
)
def test_bad_evidence_settings_are_refused_by_name(fields, message):
    with pytest.raises(ValidationError) as info:
        EvidenceSettings(**fields)
    assert problems(info.value, "learner.evidence", EvidenceSettings) == [message]


def test_the_evidence_settings_defaults():
    assert EvidenceSettings() == EvidenceSettings(confidence=2.0, lengthscale=0.25)
    assert LearnerSettings().evidence == EvidenceSettings()


def test_the_parts_follow_the_settings():
    s = LearnerSettings(evidence=EvidenceSettings(confidence=1.5, lengthscale=0.5))
    (part,) = s.parts()
    assert type(part) is Evidence and part.name == "evidence"
    assert part.settings == EvidenceSettings(confidence=1.5, lengthscale=0.5)
    (default,) = LearnerSettings().parts()
    assert type(default) is Evidence and default.settings == EvidenceSettings()
    assert LearnerSettings(**BARE).parts() == []
    assert LearnerSettings.paper().parts() == []
    # Fresh parts every time: two learners never share one.
    assert s.parts()[0] is not s.parts()[0]


def test_without_extensions_keeps_every_other_setting():
    s = LearnerSettings(theta=0.4, alpha=0.3, q_max=2.0, failure_lengthscale=0.1)
    bare = s.without_extensions()
    assert bare.evidence is None
    assert bare == LearnerSettings(
        theta=0.4, alpha=0.3, q_max=2.0, failure_lengthscale=0.1, evidence=None
    )
    assert s.evidence == EvidenceSettings()  # the original is unchanged


@pytest.mark.parametrize(
    "fields, needs",
    [
        ({}, True),
        (dict(**BARE), True),  # scaled by the groups
        (dict(state_scale=None), True),  # the evidence part models per task class
        (dict(state_scale=None, **BARE), False),  # the observation as it is
    ],
)
def test_a_layout_is_needed_exactly_when_the_state_is_scaled_or_modelled(fields, needs):
    assert LearnerSettings(**fields).needs_layout is needs
    assert LearnerSettings.paper().needs_layout is False


def test_the_papers_settings_are_as_written():
    p = LearnerSettings.paper()
    assert (p.theta, p.alpha, p.q_max) == (0.25, 1.0, 1.0)
    assert (p.success_lengthscale, p.failure_lengthscale) == (0.25, 0.055)
    assert (p.state_scale, p.weighting, p.evidence) == (None, "reduction", None)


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
