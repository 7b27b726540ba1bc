"""Frames of an episode from the env: on_frame, render_episode and render_scene.

Taking frames must change nothing in the simulation (bit for bit), and the
labelled reference points must be where the picture shows them.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("gymnasium", exc_type=ModuleNotFoundError)

from ilrl.tasks.tabletop import TabletopStackEnv
from ilrl.teaching import Frame

SEQUENCES = [
    "grasp:start_0 displace:target_0 retract:rest",
    "grasp:start_0 push:target_0 retract:rest",  # across the obstacle: a collision
    "push:target_0 retract:rest",  # the hand holds nothing
]


def same_run(a: dict, b: dict) -> None:
    assert a["reward"] == b["reward"] and a["work"] == b["work"]
    assert a["collision"] == b["collision"] and a["events"] == b["events"]
    assert np.array_equal(a["box_positions"], b["box_positions"])
    assert np.array_equal(a["trajectory"].hand, b["trajectory"].hand)


@pytest.mark.parametrize("sequence", SEQUENCES)
def test_frames_change_nothing_in_the_simulation(sequence):
    env = TabletopStackEnv(max_boxes=2)
    try:
        env.reset(seed=11, options={"start": (0.2, 0.5), "target": (0.8, 0.5), "n_boxes": 2})
        plain = env.simulate(sequence)
        rendering = env.render_episode(sequence)
        same_run(plain, dict(rendering.info))
        frames: list[Frame] = []
        env.on_frame = frames.append
        _, reward, *_, info = env.step(sequence)
        same_run(plain, info)
        assert reward == plain["reward"]
        assert len(frames) == len(rendering.frames)
        for a, b in zip(frames, rendering.frames, strict=True):
            assert np.array_equal(a.image, b.image) and a.time == b.time and a.step == b.step
    finally:
        env.close()


def test_frames_follow_the_episode_in_time_and_steps():
    env = TabletopStackEnv(max_boxes=1, frame_rate=5.0, frame_size=(160, 120))
    try:
        env.reset(seed=2)
        sequence = env.to_sequence(SEQUENCES[0])
        r = env.render_episode(sequence)
        times = [f.time for f in r.frames]
        steps = [f.step for f in r.frames]
        duration = float(r.info["trajectory"].t[-1])
        assert times[0] == 0.0 and times == sorted(times) and times[-1] == pytest.approx(duration)
        # One frame per 1/5 s of simulated time, plus the first and the last.
        assert len(r.frames) == pytest.approx(duration * 5 + 2, abs=1.01)
        assert steps == sorted(steps) and steps[-1] == len(sequence)
        assert {f.image.shape for f in r.frames} == {(120, 160, 3)}
        assert r.fps == 5.0
        # The box moves between the first and the last frame, the picture with it.
        assert not np.array_equal(r.frames[0].image, r.frames[-1].image)
    finally:
        env.close()


def test_the_labelled_points_are_where_the_picture_shows_them():
    env = TabletopStackEnv(max_boxes=1)
    try:
        env.reset(seed=5)
        before = env.simulate(SEQUENCES[0])
        image, points = env.render_scene((480, 360))
        assert image.shape == (360, 480, 3)
        # The highlighted box stands on start_0: red; target_0 is on the green marker.
        r, g, b = (int(v) for v in image[round(points["start_0"][1]), round(points["start_0"][0])])
        assert r > 120 and g < 60 and b < 60, (r, g, b)
        target = points["target_0"]
        r, g, b = (int(v) for v in image[round(target[1]), round(target[0])])
        assert g > 150 and r < 100 and b < 120, (r, g, b)
        # Picturing the scene changes nothing, before or after the step.
        same_run(before, env.simulate(SEQUENCES[0]))
        env.step(SEQUENCES[0])
        again, _ = env.render_scene((480, 360))
        assert np.array_equal(again, image)
        with pytest.raises(RuntimeError, match="episode is over"):
            env.step(SEQUENCES[0])
    finally:
        env.close()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"frame_rate": 0}, "frame_rate"),
        ({"frame_rate": True}, "frame_rate"),
        ({"frame_size": (8, 8)}, "frame_size"),
        ({"frame_size": (100,)}, "frame_size"),
    ],
)
def test_frame_settings_are_validated(kwargs, match):
    with pytest.raises(ValueError, match=match):
        TabletopStackEnv(**kwargs)
