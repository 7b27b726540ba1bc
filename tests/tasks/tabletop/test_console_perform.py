"""The console view's typed sequences: parsed within limits, performed exactly, seeded."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("hmmlearn", exc_type=ModuleNotFoundError)

from ilrl.actions import ActionSequence
from ilrl.tasks.tabletop import SymbolicTabletop, TaskState
from ilrl.tasks.tabletop.console import MAX_TYPED, TabletopView
from ilrl.tasks.tabletop.synthetic import perform

S = ActionSequence.parse
LIFT = "grasp:start_0 displace:target_0 retract:rest"


def _env():
    return SymbolicTabletop(None, TaskState((-0.25, -0.2), (0.25, -0.2), 1, 0))


def test_parse_refuses_what_is_no_text_or_too_long():
    view = TabletopView()
    env = _env()
    with pytest.raises(ValueError) as info:
        view.parse(env, 42)
    assert str(info.value) == "a sequence must be text, got int"
    # Exactly MAX_TYPED characters are read (then refused as steps, not as length).
    longest = " ".join([LIFT] * (MAX_TYPED // len(LIFT) + 1))[:MAX_TYPED]
    assert len(longest) == MAX_TYPED
    with pytest.raises(ValueError) as info:
        view.parse(env, longest)
    assert "too long" not in str(info.value)
    with pytest.raises(ValueError) as info:
        view.parse(env, longest + "x")
    assert str(info.value) == (
        f"a sequence of {MAX_TYPED + 1} characters is too long (at most {MAX_TYPED}); "
        "give at most 12 steps"
    )
    assert view.parse(env, f"  {LIFT}\n") == S(LIFT)


def test_perform_gives_the_sequence_exactly_with_the_views_seed(library):
    env = _env()
    demo = TabletopView(library, seed=4).perform(env, S(LIFT))
    assert demo.intended == S(LIFT) and demo.exact is True
    assert demo.metadata == {
        "task": {"start": [-0.25, -0.2], "target": [0.25, -0.2], "n_boxes": 1, "box_index": 0},
        "source": "typed",
    }
    # The same performance as the library's own with that seed, in the env's scene.
    from ilrl.tasks.tabletop.sceneinfo import _scene

    refs = env.reference_positions()
    expected, _ = perform(S(LIFT), _scene(env, refs), library, np.random.default_rng(4))
    np.testing.assert_array_equal(demo.trajectory.hand, expected.hand)
    np.testing.assert_array_equal(demo.trajectory.gripper, expected.gripper)
    # It starts at rest, where every episode starts.
    np.testing.assert_allclose(demo.trajectory.hand[0], refs["rest"])
    other = TabletopView(library, seed=5).perform(env, S(LIFT))
    assert not np.array_equal(other.trajectory.hand, demo.trajectory.hand)
