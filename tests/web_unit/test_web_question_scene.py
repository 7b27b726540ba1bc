"""The question's labelled scene, what the page says while an episode is drawn, and kept ports.

A station that draws its scene in layers gets each reference point on the
page with its pixel, its meaning and the box of the label drawn for it; a
view that says nothing of previews offers them; while a committed episode
is drawn the page says so; a kept address's port is any of 1..65535.
"""

from __future__ import annotations

import io
import json
import threading
import time
from typing import Any

import numpy as np
import pytest

sorting = pytest.importorskip("ilrl_sorting")

from test_web_teacher_jobs import LIFT, TASK, WAIT, CameraStation  # noqa: E402

from ilrl.actions import ActionSequence  # noqa: E402
from ilrl.learner import EpisodeOutcome  # noqa: E402
from ilrl.records import Episode  # noqa: E402
from ilrl.scene_labels import SceneLayers  # noqa: E402
from ilrl.teaching import EpisodeFrames, Frame, TeacherQuit  # noqa: E402
from ilrl.web.teacher import WebTeacher  # noqa: E402
from ilrl.web.view import GenericView  # noqa: E402


class LayeredStation(CameraStation):
    """The station with a camera that also draws its scene in layers, for labels."""

    def render_scene_layers(self, size):
        w, h = size
        image = np.full((h, w, 3), 60, dtype=np.uint8)
        return SceneLayers(image, {"item": (40.0, 50.0), "bin_2": (w - 60.0, h - 50.0)})


def asked(teacher: WebTeacher, env: Any) -> dict[str, Any]:
    def learn() -> None:
        try:
            teacher.demonstrate(env)
        except TeacherQuit:
            pass

    threading.Thread(target=learn, daemon=True).start()
    deadline = time.monotonic() + WAIT
    while (q := teacher.snapshot()["question"]) is None:
        assert time.monotonic() < deadline, "no question"
        time.sleep(0.01)
    return q


def test_each_reference_point_is_on_the_page_with_its_pixel_meaning_and_label_box():
    env = LayeredStation()
    env.reset(seed=0, options=TASK)
    view = GenericView(scene_size=(320, 240))
    t = WebTeacher(view, env, port=0, output=io.StringIO())
    try:
        q = asked(t, env)
        scene = view.scene(env)
        meanings = view.vocabulary(env).references
        boxes = {label.name: list(label.box) for label in scene.labels}
        assert set(boxes) == {"item", "bin_2"}
        assert q["scene"]["points"] == [
            {
                "name": "item",
                "x": 40.0,
                "y": 50.0,
                "meaning": meanings["item"],
                "box": boxes["item"],
            },
            {
                "name": "bin_2",
                "x": 260.0,
                "y": 190.0,
                "meaning": meanings["bin_2"],
                "box": boxes["bin_2"],
            },
        ]
        assert meanings["item"].startswith("a reference point, now at (+0.300, ")
        assert (q["scene"]["width"], q["scene"]["height"]) == (320, 240)
    finally:
        t.close()


class ViewWithoutPreviews(GenericView):
    """A task's view that says nothing of previews (the protocol does not ask it to)."""

    previews = None


def test_a_view_that_says_nothing_of_previews_offers_them():
    env = sorting.SortingEnv()
    env.reset(seed=0, options=TASK)
    t = WebTeacher(ViewWithoutPreviews(), env, port=0, output=io.StringIO())
    try:
        assert asked(t, env)["preview"] is True
    finally:
        t.close()


class Watched(CameraStation):
    """A camera station that notes what the page shows while it draws an episode."""

    teacher: WebTeacher | None = None
    seen: list[dict[str, Any]]

    def render_episode(self, sequence: Any) -> EpisodeFrames:
        self.seen = [self.teacher.snapshot()]
        image = np.zeros((8, 8, 3), dtype=np.uint8)
        return EpisodeFrames((Frame(image, 0.0, 0),), {}, fps=2.0)


def test_while_an_episode_is_drawn_the_page_says_so():
    env = Watched()
    env.reset(seed=0, options=TASK)
    t = WebTeacher(GenericView(), env, port=0, output=io.StringIO())
    env.teacher = t
    try:
        seq = ActionSequence.parse(LIFT)
        ep = Episode(5, (0.0,), "demonstrate", None, None, seq, 1.0, True, None, 1.0, {})
        t.on_outcome(EpisodeOutcome(ep, None, {"success": True}))
        (during,) = env.seen
        assert during["status"] == "working" and during["question"] is None
        assert during["working"] == "Episode 5 done: drawing it."
        assert during["counts"]["episodes"] == 0  # committed once it is drawn
        assert t.snapshot()["counts"]["episodes"] == 1
    finally:
        t.close()


@pytest.mark.parametrize("port", [1, 65535])
def test_a_kept_address_with_any_port_keeps_its_token(tmp_path, port):
    path = tmp_path / "console.json"
    path.write_text(json.dumps({"port": port, "token": "p" * 16}))
    t = WebTeacher(GenericView(), None, port=0, output=io.StringIO(), address=path)
    try:
        # Port 1 is a privileged one (and 65535 may be taken): either way the token stays.
        assert t.server.token == "p" * 16
    finally:
        t.close()
