"""The plugin's env from an ``[env]`` table, and files and answers the earlier tests left open."""

from __future__ import annotations

import io

import numpy as np
import pytest

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("hmmlearn", exc_type=ModuleNotFoundError)

from ilrl.actions import ActionSequence
from ilrl.demonstrations import Demonstration, save_demonstration
from ilrl.tasks.tabletop import SymbolicTabletop, TaskState, TerminalTeacher, plugin
from ilrl.tasks.tabletop.console import TabletopView
from ilrl.tasks.tabletop.library import PrimitiveLibrary

S = ActionSequence.parse
CLEAR = ((-0.25, -0.2), (0.25, -0.2))


def test_the_env_takes_every_setting_of_its_table():
    table = plugin.EnvTable(
        obstacle_center=(0.4, 0.45),
        obstacle_size=(0.15, 0.25),
        obstacle_height=0.07,
        max_boxes=2,
        store_a=(0.15, 0.85),
        store_b=(0.85, 0.8),
    )
    env = plugin.make_env(table, max_length=5, frame_rate=3.0)
    try:
        c = env.config
        assert c.max_boxes == 2
        assert c.obstacle_center == (0.4, 0.45) and c.obstacle_size == (0.15, 0.25)
        assert c.obstacle_height == 0.07
        np.testing.assert_allclose(c.storage, ((0.15, 0.85), (0.85, 0.8)))
        assert env.action_sequence_space.max_length == 5
        assert env.frame_rate == 3.0
        default = plugin.make_env(plugin.EnvTable())
        try:
            assert default.action_sequence_space.max_length == 12
            assert default.config.max_boxes == 3
        finally:
            default.close()
    finally:
        env.close()


def test_a_file_whose_motion_reads_as_no_sequence_is_refused_by_name(library, tmp_path):
    from ilrl.tasks.tabletop import ScriptedTeacher
    from ilrl.tasks.tabletop.vocabulary import action_space

    env = SymbolicTabletop(None, TaskState(*CLEAR, 1, 0))
    recorded = ScriptedTeacher(seed=1).demonstrate(env)  # three steps
    path = save_demonstration(tmp_path / "three.npz", recorded)
    env.action_sequence_space = action_space(max_length=2)
    with pytest.raises(ValueError) as info:
        TabletopView(library).read_file(env, str(path))
    message = str(info.value)
    assert message.startswith("three.npz: its motion reads as no sequence of this task (")
    assert "max_length=2" in message


def test_the_choice_between_label_and_segmentation_offers_help(library, tmp_path):
    env = SymbolicTabletop(None, TaskState(*CLEAR, 3, 0))
    from ilrl.tasks.tabletop import ScriptedTeacher

    recorded = ScriptedTeacher(seed=3).demonstrate(env)
    label = S("grasp:start_0 displace:target_0 retract:rest")
    path = save_demonstration(tmp_path / "demo.npz", Demonstration(recorded.trajectory, label, {}))
    out = io.StringIO()
    teacher = TerminalTeacher(io.StringIO(f"{path}\n?\n2\n"), out, library, picture="none")
    demo = teacher.demonstrate(env)
    text = out.getvalue()
    assert "Which one? [1/2] Primitives (a step is primitive:reference" in text
    assert "Please answer 1 or 2" not in text
    assert demo.exact and demo.intended == label


def test_a_failing_dry_run_does_not_stop_the_question():
    class _NoDryRun(SymbolicTabletop):
        def simulate(self, sequence):
            raise RuntimeError("no simulator here")

    env = _NoDryRun(None, TaskState(*CLEAR, 1, 0))
    out = io.StringIO()
    teacher = TerminalTeacher(io.StringIO("y\n"), out, picture="none")
    assert teacher.judge(env, S("grasp:start_0 push:target_0 retract:rest")) is True
    assert "Approve it? [y/n, ? for help] " in out.getvalue()


def test_a_loaded_model_keeps_its_name(library, tmp_path):
    back = PrimitiveLibrary.load(library.save(tmp_path / "lib.npz"))
    assert {name: m.primitive for name, m in back.models.items()} == {
        n: n for n in ("grasp", "displace", "push", "retract")
    }


def test_help_at_the_demonstration_prompt(library):
    env = SymbolicTabletop(None, TaskState(*CLEAR, 1, 0))
    out = io.StringIO()
    lift = "grasp:start_0 displace:target_0 retract:rest"
    teacher = TerminalTeacher(io.StringIO(f"?\n{lift}\n"), out, library, picture="none")
    assert teacher.demonstrate(env).intended == S(lift)
    text = out.getvalue()
    assert "or ? for help: Primitives (a step is primitive:reference" in text
    assert "Not a valid sequence" not in text
