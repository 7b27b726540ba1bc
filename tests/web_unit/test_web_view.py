"""The generic teaching view, part by part (:class:`ilrl.web.view.GenericView`).

Small Gymnasium envs that declare one optional part each (a state and its
layout, reference positions, a picture, labelled scene layers, ``simulate``
with or without a trajectory, frames) show what the view makes of each,
and what it says where a part is missing or fails.
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import pytest

from ilrl.actions import ActionSequence, ActionSpace
from ilrl.motion import Trajectory
from ilrl.scene_labels import SceneLayers
from ilrl.tasks.layout import StateLayout
from ilrl.tasks.spaces import SequenceSpace
from ilrl.teaching import EpisodeFrames
from ilrl.web.view import MAX_TYPED, GenericView

GO = ActionSequence.parse("go:here stop:there")


class Env(gym.Env):
    """An env with only what the contract requires; tests add one part each."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"]}

    def __init__(self, max_length: int = 3, render_mode: str | None = None) -> None:
        self.action_sequence_space = ActionSpace(
            ["go", "stop"], ["here", "there"], max_length=max_length
        )
        self.action_space = SequenceSpace(self.action_sequence_space)
        self.observation_space = gym.spaces.Box(0.0, 1.0, (1,))
        self.render_mode = render_mode

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(1, dtype=np.float32), {}

    def step(self, action):
        return np.zeros(1, dtype=np.float32), 1.0, True, False, {"success": True}


class WithState(Env):
    state = np.array([2.0, 0.25, 1234567.0])
    state_layout = StateLayout((1, 2), context=(0,), names=("kind", "x", "far"))


def test_the_state_is_shown_by_its_feature_names():
    view = GenericView()
    env = WithState()
    assert view.features(env) == {"kind": "2", "x": "0.250", "far": "1234567.000"}
    assert view.describe(env) == (
        "The task of WithState, by its state: kind = 2, x = 0.250, far = 1234567.000. "
        "Task class: kind = 2."
    )


def test_a_state_without_names_of_its_size_is_numbered():
    env = WithState()
    env.state_layout = StateLayout((0,), names=("a",))
    assert GenericView().features(env) == {
        "state_0": "2",
        "state_1": "0.250",
        "state_2": "1234567.000",
    }
    assert GenericView().describe(env).endswith("state_2 = 1234567.000.")  # no task class


@pytest.mark.parametrize("state", [None, "abc", [object()]])
def test_a_state_that_is_no_numbers_shows_none(state):
    env = Env()
    env.state = state
    assert GenericView().features(env) == {}
    assert GenericView().describe(env) == (
        "The task of Env: the env shows no state (it has no `state`), so only the scene and "
        "the vocabulary describe it."
    )
    assert GenericView().features(None) == {}


def test_a_task_class_index_beyond_the_names_is_left_out():
    env = WithState()
    env.state_layout = StateLayout((1,), context=(0, 2), names=("kind", "x", "far"))
    assert GenericView().describe(env).endswith("Task class: kind = 2, far = 1234567.000.")


class Placed(Env):
    def reference_positions(self):
        return {"here": np.array([0.5, -0.25, 0.0]), "there": [[1.0], [2.0], [0.5]]}


def test_the_vocabulary_is_the_action_space_with_positions_where_known():
    v = GenericView().vocabulary(Placed())
    assert dict(v.primitives) == {
        "go": "a motion primitive of this task, aimed at a reference point",
        "stop": "a motion primitive of this task, aimed at a reference point",
    }
    assert dict(v.references) == {
        "here": "a reference point, now at (+0.500, -0.250, +0.000) m",
        "there": "a reference point, now at (+1.000, +2.000, +0.500) m",
    }
    assert v.example == "go:here stop:there"
    plain = GenericView().vocabulary(Env())
    assert set(plain.references.values()) == {"a reference point of this task"}


def test_the_example_is_one_step_where_one_is_all_a_sequence_may_have():
    assert GenericView().vocabulary(Env(max_length=1)).example == "go:here"
    env = Env()
    env.action_sequence_space = ActionSpace(["go"], ["here"], max_length=3)
    assert GenericView().vocabulary(env).example == "go:here"


class NotYet(Env):
    def reference_positions(self):
        raise RuntimeError("no task yet")


def test_positions_not_known_yet_are_none():
    assert GenericView()._positions(NotYet()) == {}
    assert GenericView()._positions(None) == {}
    env = Env()
    env.reference_positions = "not callable"
    assert GenericView()._positions(env) == {}


# ---------------------------------------------------------------- scenes
class Pictured(WithState):
    def render(self):
        frame = np.zeros((4, 5, 4), dtype=np.float64)
        frame[..., 0] = 200.7
        frame[..., 3] = 99
        return frame


def test_a_rendered_picture_is_shown_unlabelled_as_rgb_bytes():
    scene = GenericView().scene(Pictured(render_mode="rgb_array"))
    assert scene.image.shape == (4, 5, 3) and scene.image.dtype == np.uint8
    assert scene.image.flags["C_CONTIGUOUS"] and int(scene.image[0, 0, 0]) == 200
    assert scene.points == {} and scene.labels == ()
    assert scene.alt == (
        "Scene as Pictured renders it at the start of the episode; its reference points are "
        "not marked on it; the state: kind 2, x 0.250, far 1234567.000"
    )


def test_a_picture_of_an_env_made_to_draw_none_is_not_shown():
    scene = GenericView().scene(Pictured())
    assert scene.image is None
    assert scene.alt == (
        "Scene: Pictured draws no picture (it renders no rgb_array), so the state's features "
        "are shown as a table: kind 2, x 0.250, far 1234567.000"
    )
    bare = GenericView().scene(Env())
    assert bare.alt == (
        "Scene: Env draws no picture (it renders no rgb_array), so the state's features are "
        "shown as a table"
    )


@pytest.mark.parametrize(
    "frame", [None, np.zeros((4, 5)), np.zeros((4, 5, 2)), [[[1, 2, 3]]], np.zeros((2, 3, 3, 1))]
)
def test_what_is_no_rgb_picture_is_not_shown(frame):
    env = Env(render_mode="rgb_array")
    env.render = lambda: frame
    assert GenericView().scene(env).image is None


class Layered(WithState):
    """An env that draws its scene in layers: two points inside the picture, one outside."""

    def __init__(self, **kw: Any) -> None:
        super().__init__(render_mode="rgb_array", **kw)
        self.asked: list[Any] = []

    def render_scene_layers(self, size):
        self.asked.append(size)
        w, h = size
        image = np.full((h, w, 3), 40, dtype=np.uint8)
        keep = np.zeros((h, w), dtype=bool)
        keep[h // 2 - 5 : h // 2 + 5, w // 2 - 5 : w // 2 + 5] = True
        points = {"here": (30.0, 40.0), "there": (w - 30.0, h - 40.0), "away": (w + 5.0, 10.0)}
        return SceneLayers(image, points, {"the box": keep})


def test_scene_layers_are_labelled_at_the_views_size_and_points_outside_left_out():
    env = Layered()
    view = GenericView(scene_size=(320, 240))
    scene = view.scene(env)
    assert env.asked == [(320, 240)]
    assert scene.image.shape == (240, 320, 3)
    assert set(scene.points) == {"here", "there"}
    assert {label.name for label in scene.labels} == {"here", "there"}
    assert scene.image.std() > 0  # the labels are drawn in
    assert scene.alt == (
        "Scene as Layered renders it at the start of the episode, with the box outlined, its "
        "reference points labelled: here, there; the state: kind 2, x 0.250, far 1234567.000"
    )
    assert scene.features == view.features(env)


@pytest.mark.parametrize(
    ("point", "kept"),
    [
        ((0.0, 0.0), True),
        ((319.0, 239.0), True),
        ((320.0, 10.0), False),
        ((10.0, 240.0), False),
        ((-1.0, 10.0), False),
        ((10.0, -0.5), False),
    ],
)
def test_a_point_is_labelled_only_inside_the_picture(point, kept):
    env = Layered()
    env.render_scene_layers = lambda size: SceneLayers(
        np.zeros((240, 320, 3), dtype=np.uint8), {"here": point}
    )
    scene = GenericView(scene_size=(320, 240)).scene(env)
    assert ("here" in scene.points) is kept
    assert scene.alt.startswith("Scene as Layered renders it at the start of the episode, its")


def test_scene_layers_of_an_env_made_to_draw_none_or_that_fail_are_not_used():
    env = Layered()
    env.render_mode = None
    assert GenericView().scene(env).image is None and env.asked == []
    for failure in (RuntimeError("no task"), ValueError("size")):
        failing = Layered()

        def fail(size, failure=failure):
            raise failure

        failing.render_scene_layers = fail
        failing.render = lambda: np.zeros((2, 2, 3), dtype=np.uint8)
        scene = GenericView().scene(failing)
        assert scene.image.shape == (2, 2, 3) and scene.labels == ()
    other = Layered()
    other.render_scene_layers = lambda size: "a picture"
    other.render = lambda: None
    assert GenericView().scene(other).image is None
    assert GenericView(scene_size=(100.7, 80.2)).scene_size == (100, 80)


# ------------------------------------------------------------ sequences
def test_typed_text_is_checked_and_parsed():
    view = GenericView()
    env = Env()
    assert view.parse(env, " go:here\tstop:there\n") == GO
    with pytest.raises(ValueError) as caught:
        view.parse(env, "   ")
    assert (
        str(caught.value) == "an empty sequence: give at least one step, e.g. 'go:here stop:there'"
    )
    view.parse(env, "go:here" + " " * (MAX_TYPED - 7))  # at the limit once stripped
    with pytest.raises(ValueError) as caught:
        view.parse(env, "go:here " * 250 + "go")
    assert str(caught.value) == (
        "a sequence of 2002 characters is too long (at most 2000); give at most 3 steps"
    )
    with pytest.raises(ValueError, match="a sequence must be text, got list"):
        view.parse(env, ["go:here"])


class Simulates(Env):
    def __init__(self, info: dict[str, Any], **kw: Any) -> None:
        super().__init__(**kw)
        self.info = info

    def simulate(self, sequence):
        return dict(self.info)


def does(info: dict[str, Any], text: str = "go:here go:there stop:there") -> list[str]:
    dry = GenericView().dry_run(Simulates(info), ActionSequence.parse(text))
    return [s.does for s in dry.steps]


def test_a_dry_run_runs_every_step_when_nothing_stops_it():
    dry = GenericView().dry_run(Simulates({"success": True, "reward": 2}), GO)
    assert dry.simulated and dry.success and dry.reward == 2.0
    assert [s.does for s in dry.steps] == ["runs", "runs"] and all(s.ran for s in dry.steps)
    assert dry.outcome == "success: the task is solved (reward +2.000)"
    assert dry.sequence == "go:here stop:there"


def test_a_collision_step_stops_the_robot_there():
    assert does({"collision": True, "collision_step": 1, "steps_run": 2}) == [
        "runs",
        "collides during this step; the robot stops",
        "not run: the robot stopped before it",
    ]
    # A collision step is where the robot stops, whatever steps_run says.
    assert does({"collision": True, "collision_step": 0, "steps_run": 3}) == [
        "collides during this step; the robot stops",
        "not run: the robot stopped before it",
        "not run: the robot stopped before it",
    ]
    assert does({"collision": True, "collision_step": np.int64(2)})[2].startswith("collides")


def test_steps_after_those_run_did_not_run():
    assert does({"steps_run": 2, "reason": "blocked"}) == [
        "runs",
        "the robot stops during this step (blocked)",
        "not run: the robot stopped before it",
    ]
    assert does({"steps_run": np.int32(1)}) == [
        "the robot stops during this step",
        "not run: the robot stopped before it",
        "not run: the robot stopped before it",
    ]
    # None run: none is where it stopped; all ran, or a count that is no count: all ran.
    assert does({"steps_run": 0}) == ["not run: the robot stopped before it"] * 3
    assert does({"steps_run": 3}) == ["runs"] * 3
    assert does({"steps_run": "2"}) == ["runs"] * 3
    assert does({"collision_step": True}) == ["runs"] * 3
    assert does({"collision_step": "1"}) == ["runs"] * 3


def test_success_with_a_collision_is_no_success_and_a_reward_that_is_no_number_is_0():
    view = GenericView()
    dry = view.dry_run(Simulates({"success": True, "collision": True, "reward": "high"}), GO)
    assert not dry.success and dry.reward == 0.0
    assert view.dry_run(Simulates({"reward": np.float32(0.5)}), GO).reward == 0.5
    assert (
        view.dry_run(Simulates({}), GO).reward == 0.0
        and not view.dry_run(Simulates({}), GO).success
    )


def test_a_dry_run_without_simulate_says_so_and_runs_nothing():
    dry = GenericView().dry_run(Env(), GO)
    assert not dry.simulated and not dry.success and dry.reward == 0.0
    assert dry.outcome == (
        "not tried beforehand: Env has no simulate(sequence), so what it does is known only "
        "once the robot runs it"
    )
    assert [(s.step, s.does) for s in dry.steps] == [
        ("go:here", "not tried beforehand"),
        ("stop:there", "not tried beforehand"),
    ]
    assert dry.sequence == "go:here stop:there"
    assert not GenericView().can_dry_run(Env()) and GenericView().can_dry_run(Simulates({}))


@pytest.mark.parametrize(
    ("info", "outcome"),
    [
        ({"success": True}, "success: the task is solved"),
        ({"success": True, "reward": True}, "success: the task is solved"),
        ({"success": True, "reward": -0.5}, "success: the task is solved (reward -0.500)"),
        ({}, "failed: the task is not solved"),
        ({"reason": ""}, "failed: the task is not solved"),
        ({"reason": "dropped", "reward": 1}, "failed: dropped (reward +1.000)"),
        ({"collision": True}, "collided; the robot stopped"),
        ({"collision": True, "reason": "hit"}, "collided: hit; the robot stopped"),
        (
            {"collision": True, "collision_step": 1, "sequence": GO},
            "collided at step 2 (stop:there); the robot stopped",
        ),
        (
            {"collision": True, "collision_step": 0, "sequence": "a:b c:d", "reason": 7},
            "collided at step 1 (a:b): 7; the robot stopped",
        ),
        ({"collision": True, "collision_step": 2, "sequence": GO}, "collided; the robot stopped"),
        ({"collision": True, "collision_step": -1, "sequence": GO}, "collided; the robot stopped"),
        ({"collision": True, "collision_step": 0}, "collided; the robot stopped"),
        ({"collision": True, "collision_step": 0.0, "sequence": GO}, "collided; the robot stopped"),
    ],
)
def test_the_outcome_in_words(info, outcome):
    assert GenericView().outcome(info) == outcome


# ------------------------------------------------------------- episodes
class Draws(Env):
    def render_episode(self, sequence):
        return EpisodeFrames((), {"drawn": str(sequence)})


def test_frames_are_the_envs_and_an_env_without_them_says_so():
    view = GenericView()
    assert view.previews(Draws()) and not view.previews(Env())
    assert view.render_episode(Draws(), GO).info == {"drawn": "go:here stop:there"}
    with pytest.raises(ValueError) as caught:
        view.render_episode(Env(), GO)
    assert str(caught.value) == (
        "Env draws no episodes (it has no render_episode(sequence)), so there is no preview; "
        "Check lists what each step will do"
    )


# ------------------------------------------------------- demonstrations
def test_a_typed_demonstration_without_a_performance_stands_at_the_origin():
    env = Placed()
    env.state = np.array([1.0])
    demo = GenericView(seed=4).perform(env, GO)
    assert demo.exact and demo.intended == GO
    assert demo.metadata == {
        "source": "typed",
        "seed": 4,
        "task": {"state_0": "1"},
        "performed": False,
    }
    t = demo.trajectory
    assert np.array_equal(t.t, np.zeros(1)) and np.array_equal(t.hand, np.zeros((1, 3)))
    assert t.gripper.shape == (1,) and not t.gripper.any()
    assert set(t.references) == {"here", "there"}
    assert np.array_equal(t.references["here"], [0.5, -0.25, 0.0])
    assert GenericView().perform(Env(), GO).metadata == {
        "source": "typed",
        "seed": 0,
        "performed": False,
    }


def test_a_typed_demonstration_takes_simulates_trajectory():
    trajectory = Trajectory(np.array([0.0, 1.0]), np.ones((2, 3)), np.array([False, True]), {})
    demo = GenericView().perform(Simulates({"trajectory": trajectory}), GO)
    assert demo.trajectory is trajectory and "performed" not in demo.metadata
    other = GenericView().perform(Simulates({"trajectory": "no"}), GO)
    assert other.metadata["performed"] is False


def test_a_typed_demonstration_is_validated_by_the_action_space():
    with pytest.raises(ValueError):
        GenericView().perform(Env(max_length=1), GO)


class Segmenter:
    """Reads every trajectory as ``go:here`` (or as what it is told)."""

    def __init__(self, reads: Any = "go:here") -> None:
        self.reads = reads

    def segment(self, trajectory):
        if isinstance(self.reads, Exception):
            raise self.reads
        return ActionSequence.parse(self.reads)


def saved(tmp_path, intended: ActionSequence | None = None, metadata: dict | None = None) -> str:
    from ilrl.demonstrations import Demonstration, save_demonstration

    trajectory = Trajectory(np.array([0.0, 1.0]), np.zeros((2, 3)), np.array([False, True]), {})
    path = tmp_path / "shown.npz"
    save_demonstration(path, Demonstration(trajectory, intended, metadata or {"by": "me"}))
    return str(path)


def test_a_file_is_read_with_its_segmentation_and_what_it_says_it_shows(tmp_path):
    path = saved(tmp_path, GO, {"by": "me", "source": "camera"})
    demo, sequence = GenericView(Segmenter()).read_file(Env(), path)
    assert sequence == ActionSequence.parse("go:here")
    assert demo.intended == GO and not demo.exact
    assert demo.metadata == {"by": "me", "source": "file", "segmented": "go:here"}
    plain, _ = GenericView(Segmenter()).read_file(Env(), saved(tmp_path))
    assert plain.intended is None


def test_a_file_without_a_segmenter_or_that_is_no_trajectory_says_so(tmp_path):
    with pytest.raises(ValueError) as caught:
        GenericView().read_file(Env(), saved(tmp_path))
    assert str(caught.value) == "this console has no segmenter to read a file with; type the steps"
    missing = str(tmp_path / "missing.npz")
    with pytest.raises(ValueError) as caught:
        GenericView(Segmenter()).read_file(Env(), missing)
    assert str(caught.value) == f"{missing}: no such file"


@pytest.mark.parametrize(
    "reads", ["jump:here", "go:here go:here go:here go:here", TypeError("no motion")]
)
def test_a_motion_that_reads_as_no_sequence_of_the_task_is_named_by_the_file(tmp_path, reads):
    with pytest.raises(ValueError) as caught:
        GenericView(Segmenter(reads)).read_file(Env(), saved(tmp_path))
    message = str(caught.value)
    assert message.startswith("shown.npz: its motion reads as no sequence of this task (")
    assert message.endswith(")") and str(tmp_path) not in message
    if isinstance(reads, Exception):
        assert message == "shown.npz: its motion reads as no sequence of this task (no motion)"
