"""The tabletop's teaching view: dry runs that say what each step does, and exact demonstrations.

Checked on the PyBullet env: which steps do nothing (a push with an empty
hand, a grasp at an empty place, a retract where the hand already is), which
step collides and which never run; and that a typed demonstration with a
step that does nothing is executed exactly as typed by the learner (issue
17: it used to be silently replaced by its segmentation).
"""

from __future__ import annotations

import io

import pytest

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("hmmlearn", exc_type=ModuleNotFoundError)

from ilrl.actions import ActionSequence
from ilrl.learner import InteractiveLearner, LearnerSettings
from ilrl.tasks.tabletop import TabletopStackEnv, TerminalTeacher
from ilrl.tasks.tabletop.console import TabletopView

S = ActionSequence.parse
#: Start and target on either side of the obstacle: a push collides, a lift succeeds.
ACROSS = {"start": (0.2, 0.5), "target": (0.8, 0.5), "n_boxes": 1, "box_index": 0}


@pytest.fixture
def across():
    env = TabletopStackEnv(max_boxes=2)
    env.reset(seed=1, options=ACROSS)
    yield env
    env.close()


def test_the_dry_run_says_what_every_step_does(across, library):
    view = TabletopView(library)
    good = view.dry_run(across, S("grasp:start_0 displace:target_0 retract:rest"))
    assert good.success and not good.idle_steps
    assert [s.does for s in good.steps] == [
        "grasps the box at start_0",
        "lifts and carries the box to target_0",
        "opens the gripper and moves the hand to rest",
    ]
    assert good.outcome.startswith("success")
    idle = view.dry_run(across, S("push:target_0 grasp:store_a_0 retract:rest retract:rest"))
    assert [s.does_nothing for s in idle.steps] == [True, True, False, True]
    assert "holds nothing" in idle.steps[0].does and "closes on nothing" in idle.steps[1].does
    assert "already at rest" in idle.steps[3].does
    crash = view.dry_run(across, S("grasp:start_0 push:target_0 retract:rest"))
    assert [s.ran for s in crash.steps] == [True, True, False]
    assert "hits the obstacle" in crash.steps[1].does
    assert crash.outcome == (
        "collided with the obstacle at step 2 (push:target_0); the robot stopped there"
    )
    # The dry run changed nothing: the episode's own step gives what it predicted.
    _, reward, *_ = across.step(S("grasp:start_0 push:target_0 retract:rest"))
    assert reward == crash.reward == -1.0


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "an empty sequence"),
        ("   ", "an empty sequence"),
        ("jump:start_0", "unknown primitive 'jump'"),
        ("grasp:moon", "unknown reference point 'moon'"),
        ("grasp", "malformed step"),
        ("x" * 3000, "too long"),
    ],
)
def test_bad_typed_sequences_are_named(across, text, message):
    with pytest.raises(ValueError, match=message):
        TabletopView().parse(across, text)


def test_a_typed_demonstration_is_executed_as_typed(library):
    """The issue's case: ``push:target_0 retract:rest`` was stored as ``displace:target_0 ...``."""
    typed = "push:target_0 retract:rest"
    env = TabletopStackEnv(max_boxes=1)
    out = io.StringIO()
    # "n" first: the idle step is shown and the person declines; then confirms.
    teacher = TerminalTeacher(io.StringIO(f"?\n{typed}\nn\n{typed}\ny\n"), out, library, "none")
    learner = InteractiveLearner(env, teacher, library, LearnerSettings(), seed=0)
    outcome = learner.run_episode()
    env.close()
    text = out.getvalue()
    assert outcome.episode.decision == "demonstrate"
    assert str(outcome.episode.executed) == typed  # never its segmentation
    assert str(outcome.demonstration.intended) == typed
    assert "the hand holds nothing here, so it only moves to target_0 [does nothing]" in text
    assert text.count("1 step(s) do nothing. Use this sequence anyway?") == 2
    # help lists the primitives and reference points with their meanings
    assert "push       slide what the hand holds" in text and "store_b_2" in text
    # why it asks, and the outcome with its reason after the episode
    assert (
        "--- Episode 1: the robot asks because it has not succeeded at anything yet, so it "
        "needs you to show it once." in text
    )
    assert "--- Episode 1 (demonstration): executed push:target_0 retract:rest: failed:" in text
