"""The console view renders an episode at its own frame size and leaves the env's alone."""

from __future__ import annotations

import pytest

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)

from ilrl.actions import ActionSequence
from ilrl.tasks.tabletop import TabletopStackEnv
from ilrl.tasks.tabletop.console import TabletopView


def test_episode_frames_at_the_views_size_and_the_env_unchanged():
    env = TabletopStackEnv(max_boxes=1, frame_rate=2.0, frame_size=(32, 24))
    try:
        env.reset(seed=2)
        sequence = ActionSequence.parse("grasp:start_0 displace:target_0 retract:rest")
        view = TabletopView(seed=0, frame_size=(48, 36))
        frames = view.render_episode(env, sequence)
        assert frames.frames and all(f.image.shape == (36, 48, 3) for f in frames.frames)
        assert frames.info["success"]
        assert env.frame_size == (32, 24)
        own = env.render_episode(sequence)
        assert all(f.image.shape == (24, 32, 3) for f in own.frames)
        assert len(own.frames) == len(frames.frames)
    finally:
        env.close()
