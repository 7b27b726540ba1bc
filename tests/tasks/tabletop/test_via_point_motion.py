"""The scripted robot's via-point motion, leg by leg, against via points worked out by hand.

The scene: boxes 0.05 m high (start_0 and start_1 0.05 m apart), a clearance
of 0.31 m, so that a carried box's bottom passes 0.03 m above it with the hand
at 0.31 + 0.025 + 0.03 = 0.365 m. Every leg is a minimum-jerk move
``a + (10u³ - 15u⁴ + 6u⁵)(b - a)`` over ``n`` samples, ``n`` the rate (100 Hz)
times 1.875 d / 0.25 m/s (0.4 s at least); the counts below are worked out
from that by hand. Then 0.2 s (20 samples) still at the last point.
"""

from __future__ import annotations

import numpy as np
import pytest

from ilrl.actions import Step
from ilrl.motion import Scene
from ilrl.tasks.tabletop.synthetic import ViaPointMotion

REFS = {
    "start_0": (0.1, 0.2, 0.125),
    "start_1": (0.1, 0.2, 0.175),
    "target_0": (0.4, 0.2, 0.125),
    "store_a_2": (0.6, 0.2, 0.45),  # a goal above the carrying height
    "store_b_0": (1e-6, 0.3, 0.125),  # 1e-6 m beside the hand of the push below
    "rest": (0.0, 0.0, 0.4),
}
RNG = np.random.default_rng(0)  # not used: a robot is repeatable


def _scene(hand):
    return Scene(np.array(hand), {k: np.array(v) for k, v in REFS.items()}, 0.1, 0.31)


def _expected(start, legs, dwell=20):
    """The start, then each ``(end, n)`` leg's ``n`` minimum-jerk samples, then ``dwell`` still."""
    a = np.array(start, dtype=float)
    hand = [a[None]]
    for end, n in legs:
        b = np.array(end, dtype=float)
        u = np.arange(1, n + 1) / n
        hand.append(a + (10 * u**3 - 15 * u**4 + 6 * u**5)[:, None] * (b - a))
        a = b
    hand.append(np.repeat(a[None], dwell, 0))
    return np.concatenate(hand)


def _check(motion, step, hand, legs, closed_before, closed_last, rate=100.0):
    traj = motion.generate(Step.parse(step), _scene(hand), RNG)
    expected = _expected(hand, legs)
    assert traj.hand.shape == expected.shape
    np.testing.assert_allclose(traj.hand, expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(traj.t, np.arange(len(expected)) / rate, rtol=0, atol=1e-12)
    assert traj.gripper[:-1].tolist() == [closed_before] * (len(expected) - 1)
    assert bool(traj.gripper[-1]) is closed_last
    assert set(traj.references) == set(REFS)


LOW = (0.4, 0.2, 0.13)  # the hand just above a box at the target


@pytest.mark.parametrize(
    ("settings", "hand", "legs"),
    [
        # By default up to the carrying height (0.235 m: 176), over (225), down (0.24 m: 180).
        ({}, LOW, [((0.4, 0.2, 0.365), 176), ((0.1, 0.2, 0.365), 225), ((0.1, 0.2, 0.125), 180)]),
        # Else only 0.08 m above the goal: up 0.075 m (56), over (225), down 0.08 m (60).
        (
            {"travel_high": False},
            LOW,
            [((0.4, 0.2, 0.205), 56), ((0.1, 0.2, 0.205), 225), ((0.1, 0.2, 0.125), 60)],
        ),
        # From above the carrying height it stays there: over 0.2236 m (168), down 0.275 m (206).
        ({}, (0.0, 0.0, 0.4), [((0.1, 0.2, 0.4), 168), ((0.1, 0.2, 0.125), 206)]),
    ],
)
def test_grasp_travels_high_and_descends_onto_the_box(settings, hand, legs):
    _check(ViaPointMotion(**settings), "grasp:start_0", hand, legs, False, True)


@pytest.mark.parametrize(
    ("hand", "step", "legs"),
    [
        (
            (0.1, 0.2, 0.125),
            "displace:target_0",
            [((0.1, 0.2, 0.365), 180), ((0.4, 0.2, 0.365), 225), ((0.4, 0.2, 0.125), 180)],
        ),
        # A hand above the carrying height stays there: over (225), down 0.275 m (206).
        ((0.1, 0.2, 0.4), "displace:target_0", [((0.4, 0.2, 0.4), 225), ((0.4, 0.2, 0.125), 206)]),
        # A goal above it is the height: up 0.325 m (244), over 0.5 m (375), no descent.
        (
            (0.1, 0.2, 0.125),
            "displace:store_a_2",
            [((0.1, 0.2, 0.45), 244), ((0.6, 0.2, 0.45), 375)],
        ),
    ],
)
def test_displace_lifts_over_and_lowers(hand, step, legs):
    _check(ViaPointMotion(), step, hand, legs, True, False)


def test_push_slides_at_the_hands_height_and_the_shortest_leg_takes_0_4_s():
    _check(
        ViaPointMotion(),
        "push:target_0",
        (0.1, 0.2, 0.125),
        [((0.4, 0.2, 0.125), 225)],
        True,
        False,
    )
    # 1e-6 m exactly (1e-6 - 0 is exact): still a leg, of 0.4 s.
    _check(
        ViaPointMotion(),
        "push:store_b_0",
        (0.0, 0.3, 0.125),
        [((1e-6, 0.3, 0.125), 40)],
        True,
        False,
    )


@pytest.mark.parametrize(
    ("settings", "legs"),
    [
        # Up to the carrying height (0.24 m: 180), then to rest, 0.44858 m (336).
        ({}, [((0.4, 0.2, 0.365), 180), (REFS["rest"], 336)]),
        # Else up 0.08 m (60), then to rest, 0.48788 m (366).
        ({"travel_high": False}, [((0.4, 0.2, 0.205), 60), (REFS["rest"], 366)]),
    ],
)
def test_retract_rises_and_goes(settings, legs):
    _check(
        ViaPointMotion(**settings),
        "retract:rest",
        (0.4, 0.2, 0.125),
        legs,
        False,
        False,
    )


def test_settings_and_an_unknown_primitive():
    motion = ViaPointMotion(rate=50.0, speed=0.5, approach=0.1, lift=0.05, dwell=0.1)
    # Carrying height 0.31 + 0.025 + 0.05: up 0.255 m (1.875 * 0.255 / 0.5 s at 50 Hz: 48).
    traj = motion.generate(Step.parse("displace:target_0"), _scene((0.1, 0.2, 0.13)), RNG)
    assert traj.hand[48].tolist() == pytest.approx([0.1, 0.2, 0.385], abs=1e-12)
    assert len(traj.t) == 1 + 48 + 56 + 49 + 5 and traj.t[1] == 1 / 50
    with pytest.raises(ValueError) as info:
        ViaPointMotion().generate(Step("wave", "rest"), _scene(LOW), RNG)
    assert str(info.value) == "ViaPointMotion has no primitive 'wave'"
