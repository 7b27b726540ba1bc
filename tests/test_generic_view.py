"""The teaching view every task gets: on the sorting example, the Panda, an env offering nothing.

:class:`~ilrl.web.view.GenericView` is built from the task contract alone:
each test checks what it shows against what the env itself says (its state,
its action space, its ``simulate``), and that where the env cannot do
something (draw, dry-run, draw episodes) the view says so instead of
inventing it.
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import pytest

from ilrl.actions import ActionSequence
from ilrl.tasks.spaces import SequenceSpace
from ilrl.teaching import TeachingView
from ilrl.web.teacher import dry_run_warnings
from ilrl.web.view import MAX_TYPED, GenericView

sorting = pytest.importorskip("ilrl_sorting")

#: A sorting task whose slide into bin 2 runs into the tote.
TOTE_IN_THE_WAY = {"kind": 2, "item": 0.3, "tote": 0.9, "fragile": False}


@pytest.fixture
def station():
    env = sorting.SortingEnv()
    env.reset(seed=0, options=TOTE_IN_THE_WAY)
    return env


def test_it_is_a_teaching_view():
    assert isinstance(GenericView(), TeachingView)


def test_sorting_the_task_in_words_and_the_state_table(station):
    view = GenericView(sorting.SortingSegmenter())
    assert view.features(station) == {
        "kind": "2",
        "item_x": "0.300",
        "tote_x": "0.900",
        "fragile": "0",
    }
    text = view.describe(station)
    assert "kind = 2, item_x = 0.300, tote_x = 0.900, fragile = 0" in text
    assert text.endswith("Task class: kind = 2, fragile = 0.")  # the layout's context features
    scene = view.scene(station)  # the station draws nothing: the table stands in
    assert scene.image is None and scene.points == {}
    assert scene.alt.startswith("Scene") and "draws no picture" in scene.alt
    assert scene.features == view.features(station)


def test_sorting_the_vocabulary_is_the_action_space(station):
    vocabulary = GenericView().vocabulary(station)
    space = station.action_sequence_space
    assert tuple(vocabulary.primitives) == space.primitives
    assert tuple(vocabulary.references) == space.references
    assert vocabulary.references["bin_2"] == "a reference point, now at (+1.000, -0.300, +0.100) m"
    assert space.parse(vocabulary.example) == ActionSequence.parse("grasp:item retract:rest")


def test_sorting_a_dry_run_is_the_envs_simulate_and_changes_nothing(station):
    view = GenericView()
    before = station.state
    dry = view.dry_run(station, ActionSequence.parse("grasp:item slide:bin_2 retract:rest"))
    assert [s.does for s in dry.steps] == [
        "runs",
        "collides during this step; the robot stops",
        "not run: the robot stopped before it",
    ]
    assert [s.ran for s in dry.steps] == [True, True, False]
    assert not dry.success and dry.reward == -1.0 and dry.simulated
    assert (
        dry.outcome
        == "collided at step 2 (slide:bin_2): hit something on the belt; the robot stopped"
    )
    assert dry_run_warnings(dry)[0].startswith("step 2 slide:bin_2 collides")
    lift = view.dry_run(station, ActionSequence.parse("grasp:item place:bin_2 retract:rest"))
    assert lift.success and lift.outcome.startswith("success: the task is solved (reward +0.")
    assert dry_run_warnings(lift) == []
    assert np.array_equal(station.state, before)
    station.step("grasp:item place:bin_2 retract:rest")  # the episode was never stepped


def test_sorting_a_typed_sequence_is_an_exact_demonstration_with_the_envs_motion(station):
    view = GenericView(sorting.SortingSegmenter(), seed=3)
    sequence = view.parse(station, "  grasp:item place:bin_2 retract:rest ")
    demo = view.perform(station, sequence)
    assert demo.exact and demo.intended == sequence
    assert demo.trajectory == station.simulate(sequence)["trajectory"]
    assert demo.metadata["source"] == "typed" and demo.metadata["task"]["kind"] == "2"
    # The segmenter reads the performance back as what was typed.
    assert sorting.SortingSegmenter().segment(demo.trajectory) == sequence


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "an empty sequence: give at least one step, e.g. 'grasp:item retract:rest'"),
        ("x" * (MAX_TYPED + 1), f"too long (at most {MAX_TYPED}); give at most 12 steps"),
        ("grasp:moon", "moon"),
        (7, "a sequence must be text, got int"),
    ],
)
def test_sorting_bad_input_is_one_line_naming_the_fix(station, text, message):
    with pytest.raises(ValueError) as error:
        GenericView().parse(station, text)
    assert message in str(error.value) and "\n" not in str(error.value)


def test_sorting_draws_no_episodes_and_says_so(station):
    view = GenericView()
    assert not view.previews(station)
    with pytest.raises(ValueError, match="SortingEnv draws no episodes") as error:
        view.render_episode(station, ActionSequence.parse("grasp:item retract:rest"))
    assert "\n" not in str(error.value)


def test_a_trajectory_file_is_segmented_and_a_view_without_a_segmenter_says_so(station, tmp_path):
    from ilrl.demonstrations import save_demonstration

    teacher = sorting.SortingTeacher()
    path = save_demonstration(tmp_path / "shown.npz", teacher.demonstrate(station))
    demo, sequence = GenericView(sorting.SortingSegmenter()).read_file(station, str(path))
    assert sequence == teacher.plan(station) and demo.metadata["source"] == "file"
    with pytest.raises(ValueError, match="no segmenter"):
        GenericView().read_file(station, str(path))
    (tmp_path / "notes.npz").write_bytes(b"hi")
    with pytest.raises(ValueError, match=r"notes\.npz"):
        GenericView(sorting.SortingSegmenter()).read_file(station, str(tmp_path / "notes.npz"))


class Bare(gym.Env):
    """An env that declares only what the contract requires: no state, simulate or render."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(self) -> None:
        from ilrl.actions import ActionSpace

        self.action_sequence_space = ActionSpace(["go", "stop"], ["here", "there"], max_length=3)
        self.action_space = SequenceSpace(self.action_sequence_space)
        self.observation_space = gym.spaces.Box(0.0, 1.0, (1,))

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(1, dtype=np.float32), {}

    def step(self, action):
        return (
            np.zeros(1, dtype=np.float32),
            1.0,
            True,
            False,
            {"success": True, "collision": False},
        )


def test_an_env_that_offers_nothing_extra_is_taught_and_the_view_invents_nothing():
    env = Bare()
    env.reset(seed=0)
    view = GenericView()
    assert "shows no state" in view.describe(env)
    assert view.scene(env).image is None and view.scene(env).features == {}
    vocabulary = view.vocabulary(env)
    assert vocabulary.example == "go:here stop:there"
    sequence = view.parse(env, vocabulary.example)
    dry = view.dry_run(env, sequence)
    assert not dry.simulated and dry.outcome.startswith(
        "not tried beforehand: Bare has no simulate"
    )
    assert dry_run_warnings(dry) == []  # nothing is known to go wrong, and none is invented
    demo = view.perform(env, sequence)
    assert demo.exact and demo.intended == sequence and demo.metadata["performed"] is False
    assert not view.previews(env)


class Stops(Bare):
    """An env whose ``simulate`` stops after the first step without a collision."""

    def simulate(self, sequence):
        return {"success": False, "collision": False, "reward": 0.0, "steps_run": 1,
                "reason": "out of reach in step 0"}  # fmt: skip


def test_a_step_where_the_robot_stops_without_a_collision_is_named_with_the_reason():
    env = Stops()
    env.reset(seed=0)
    dry = GenericView().dry_run(env, ActionSequence.parse("go:here go:there stop:there"))
    assert [s.does for s in dry.steps] == [
        "the robot stops during this step (out of reach in step 0)",
        "not run: the robot stopped before it",
        "not run: the robot stopped before it",
    ]
    assert dry.outcome == "failed: out of reach in step 0 (reward +0.000)"
    assert dry_run_warnings(dry)[0] == (
        "step 1 go:here the robot stops during this step (out of reach in step 0); "
        "steps 2-3 will not run"
    )


class Panda:
    """The Panda shelf env, made as the console makes it (with pictures)."""

    @staticmethod
    def make(**kwargs: Any) -> Any:
        pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
        from ilrl.tasks.panda.env import PandaShelfEnv

        env = PandaShelfEnv(**kwargs)
        env.reset(seed=0, options={"fragile": False, "distance": 0.5, "bearing": 0.0})
        return env


def test_panda_its_own_picture_its_state_and_a_dry_run_by_simulate():
    env = Panda.make(render_mode="rgb_array")
    try:
        view = GenericView()
        scene = view.scene(env)
        # The Panda's own labelled picture, at the view's size, every reference point labelled.
        assert scene.image.shape == (384, 512, 3) and scene.image.dtype == np.uint8
        assert scene.image.std() > 5  # a picture, not a blank
        assert scene.alt.startswith("Scene as PandaShelfEnv renders it")
        names = set(env.unwrapped.reference_positions())
        assert {label.name for label in scene.labels} == set(scene.points) == names
        assert set(scene.features) == {"fragile", "distance", "bearing"}
        assert view.features(env)["distance"] == "0.500"
        assert "Task class: fragile = 0." in view.describe(env)
        from ilrl.tasks.panda.teachers import ScriptedTeacher

        plan = ScriptedTeacher().plan(env)
        dry = view.dry_run(env, plan)
        assert dry.success and all(s.does == "runs" for s in dry.steps)
        assert dry_run_warnings(dry) == []
        assert view.previews(env)
        frames = view.render_episode(env, plan)
        assert 4 <= len(frames.frames) <= 24 and frames.info["success"]
        steps = [f.step for f in frames.frames]
        assert steps == sorted(steps) and steps[0] == 0 and steps[-1] <= len(plan)
        demo = view.perform(env, plan)
        assert demo.exact and len(demo.trajectory) > 1
    finally:
        env.close()


def test_panda_without_render_mode_shows_the_table_only():
    env = Panda.make()
    try:
        scene = GenericView().scene(env)
        assert scene.image is None and "draws no picture" in scene.alt
        assert scene.features["fragile"] == "0"
    finally:
        env.close()


def test_every_task_offers_the_web_teacher():
    from ilrl.tasks.registry import installed_tasks

    tasks = installed_tasks()
    for name in ("tabletop", "panda", "sorting"):
        assert tasks[name].teacher_kinds[-1] == "web" or "web" in tasks[name].teachers
        assert "web" in tasks[name].teacher_kinds
    assert tasks["sorting"].teacher_kinds == ("scripted", "web")


def test_the_sorting_web_teacher_is_the_generic_console():
    pytest.importorskip("starlette", exc_type=ModuleNotFoundError)
    pytest.importorskip("uvicorn", exc_type=ModuleNotFoundError)
    import io

    from ilrl.experiments.config import default_config
    from ilrl.experiments.run import RunError, make_env, make_teacher

    config = default_config("sorting")
    env = make_env(config)
    teacher = make_teacher(
        "web", sorting.SortingSegmenter(), 0, env=env, config=config,
        output=io.StringIO(), options={"port": 0},
    )  # fmt: skip
    try:
        assert isinstance(teacher.view, GenericView)
        assert teacher.view.segmenter is not None
    finally:
        teacher.close()
    with pytest.raises(RunError, match="the web teacher takes host and port, not colour"):
        make_teacher("web", None, 0, env=env, config=config, options={"colour": 1})
    with pytest.raises(RunError, match="choose one of scripted, web"):
        make_teacher("terminal", None, 0, env=env, config=config)
