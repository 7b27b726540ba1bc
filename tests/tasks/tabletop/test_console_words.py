"""What the tabletop tells a teacher, word for word, and the package's lazy names."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("gymnasium", exc_type=ModuleNotFoundError)

import ilrl.tasks.tabletop as tabletop
from ilrl.actions import ActionSpace
from ilrl.tasks.tabletop.console import TabletopView
from ilrl.tasks.tabletop.sceneinfo import describe_task
from ilrl.tasks.tabletop.vocabulary import (
    PRIMITIVE_MEANINGS,
    REFERENCES,
    reference_meaning,
)

PLACE_WORDS = {
    "start": "where the stack stands at the start (red: the box to move)",
    "target": "the target (green square)",
    "store_a": "storage place a (yellow square)",
    "store_b": "storage place b (yellow square)",
}
LEVEL_WORDS = ("on the table (level 0)", "one box up (level 1)", "two boxes up (level 2)")


def test_every_reference_point_is_explained():
    assert reference_meaning("rest") == (
        "the hand's resting pose above the front edge, where every episode starts"
    )
    for place, words in PLACE_WORDS.items():
        for level, where in enumerate(LEVEL_WORDS):
            assert reference_meaning(f"{place}_{level}") == f"{words}, {where}"
    assert len({reference_meaning(r) for r in REFERENCES}) == 13


def test_the_views_vocabulary_follows_the_envs_action_space(env):
    view = TabletopView(seed=0)
    words = view.vocabulary(env)
    assert dict(words.primitives) == PRIMITIVE_MEANINGS
    assert list(words.primitives) == ["grasp", "displace", "push", "retract"]
    assert dict(words.references) == {r: reference_meaning(r) for r in REFERENCES}
    assert words.example == "grasp:start_0 displace:target_0 retract:rest"
    # A primitive it has no words for is named by itself.
    env.action_sequence_space = ActionSpace(("grasp", "wave"), ("rest", "start_0"), 4)
    words = view.vocabulary(env)
    assert dict(words.primitives) == {"grasp": PRIMITIVE_MEANINGS["grasp"], "wave": "wave"}
    assert list(words.references) == ["rest", "start_0"]


def test_the_view_describes_the_task_as_a_sentence(env):
    env.reset(seed=0, options={"n_boxes": 3, "box_index": 1})
    text = describe_task(env)
    assert text.startswith("move box 1 (0 = bottom) of a stack of 3 and every box above it from (")
    assert TabletopView(seed=0).describe(env) == "M" + text[1:] + "."
    env.reset(seed=0, options={"n_boxes": 1})
    assert TabletopView(seed=0).describe(env).startswith("Move the box from (")


def test_the_envs_scene_is_the_tasks_references_and_config(env):
    from ilrl.tasks.tabletop import TabletopStackEnv, TaskConfig

    config = TaskConfig(table_height=0.3, obstacle_height=0.15)
    raised = TabletopStackEnv(config=config)
    try:
        raised.reset(seed=1)
        refs = raised.reference_positions()
        scene = raised.scene()
        np.testing.assert_array_equal(scene.hand, refs["rest"])
        assert set(scene.references) == set(refs)
        for name, p in refs.items():
            np.testing.assert_array_equal(scene.references[name], p)
        assert scene.table_height == 0.3
        assert scene.clearance_height == pytest.approx(0.3 + 0.15 + config.clearance_margin)
        assert scene.holding == 0
        held = raised.scene(hand=[0.1, 0.2, 0.5], holding=2)
        assert held.hand.dtype == np.float64 and held.hand.tolist() == [0.1, 0.2, 0.5]
        assert held.holding == 2
    finally:
        raised.close()


def test_the_package_imports_its_names_when_first_used():
    for name in ("StackTask", "TaskConfig", "TabletopStackEnv", "PrimitiveLibrary"):
        vars(tabletop).pop(name, None)  # as if never looked up (the look-up puts it back)
        value = getattr(tabletop, name)
        module = value.__module__
        assert module.startswith("ilrl.tasks.tabletop.")
        assert getattr(__import__(module, fromlist=[name]), name) is value
        assert tabletop.__dict__[name] is value  # kept: the next look-up is plain
    with pytest.raises(AttributeError) as info:
        tabletop.NoSuchThing  # noqa: B018
    assert str(info.value) == "module 'ilrl.tasks.tabletop' has no attribute 'NoSuchThing'"
    names = dir(tabletop)
    assert names == sorted(names)
    assert set(tabletop.__all__) <= set(names)
    assert "_HOMES" in names
