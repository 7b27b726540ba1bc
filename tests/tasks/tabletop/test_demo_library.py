from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("hmmlearn", exc_type=ModuleNotFoundError)

from ilrl.actions import Step
from ilrl.motion import MotionModel, Scene
from ilrl.tasks.tabletop import (
    FEATURES,
    LibraryFileError,
    PrimitiveLibrary,
    TabletopGeometry,
    cut_examples,
    segment_features,
)

JERK_BOUND = 40.0  # m/s^3; a person's point-to-point reach peaks at tens of m/s^3


def random_step(geometry: TabletopGeometry, rng: np.random.Generator, primitive: str):
    """A step of ``primitive`` in a random task, from where that primitive starts."""
    task = geometry.sample_task(rng)
    refs = geometry.references(task.start, task.target)
    places = [r for r in refs if r != "rest"]
    if primitive == "push":
        hand, reference = refs["start_0"], "target_0"
    elif primitive == "displace":
        hand = refs[str(rng.choice(["start_0", "start_1", "start_2", "store_a_0"]))]
        reference = str(rng.choice(places))
    elif primitive == "grasp":
        hand = refs[str(rng.choice(["rest", "target_0", "target_1", "store_b_0"]))]
        reference = str(rng.choice(places))
    else:
        hand, reference = refs[str(rng.choice(["target_0", "target_1", "start_0"]))], "rest"
    holding = 1 if primitive in ("displace", "push") else 0
    scene = Scene(hand, refs, geometry.table_height, geometry.clearance_height, holding)
    return Step(primitive, reference), scene


@pytest.mark.parametrize("primitive", ["grasp", "displace", "push", "retract"])
def test_generate_reaches_the_goal_smoothly(library, geometry, primitive):
    rng = np.random.default_rng(11)
    for _ in range(40):
        step, scene = random_step(geometry, rng, primitive)
        traj = library.generate(step, scene, rng)
        goal = scene.position(step.reference)
        assert np.linalg.norm(traj.hand[0] - scene.hand) < 1e-9
        assert np.linalg.norm(traj.hand[-1] - goal) < 0.003
        assert traj.references.keys() == scene.references.keys()
        dt = np.diff(traj.t)
        assert np.allclose(dt, 1.0 / library.output_rate)
        speed = np.linalg.norm(np.diff(traj.hand, axis=0), axis=1) / dt
        assert speed[0] < 0.01 and speed[-1] < 0.01  # at rest at both ends
        assert speed.max() < 1.0
        jerk = np.diff(traj.hand, 3, axis=0) / dt[0] ** 3
        assert np.abs(jerk).max() < JERK_BOUND
        # The gripper: closed while holding, switched at the last sample.
        holding = primitive in ("displace", "push")
        assert (traj.gripper[:-1] == holding).all()
        assert traj.gripper[-1] == (primitive == "grasp")


@pytest.mark.parametrize("primitive", ["displace", "grasp", "retract"])
def test_lifting_moves_clear_the_obstacle(library, geometry, primitive):
    # The scene does not say where the obstacle is: wherever the hand has left
    # the vertical above its start and goal, it is above the clearance height
    # (a carried box's bottom for displace, the empty hand otherwise).
    rng = np.random.default_rng(12)
    box_half = geometry.box_size / 2
    lowest = geometry.clearance_height + (box_half if primitive == "displace" else 0.0)
    for _ in range(60):
        step, scene = random_step(geometry, rng, primitive)
        traj = library.generate(step, scene, rng)
        goal = scene.position(step.reference)
        away = np.minimum(
            np.linalg.norm(traj.hand[:, :2] - scene.hand[:2], axis=1),
            np.linalg.norm(traj.hand[:, :2] - goal[:2], axis=1),
        )
        assert (traj.hand[away > 0.002, 2] > lowest).all()


def test_push_slides_straight_on_the_table(library, geometry):
    rng = np.random.default_rng(13)
    for _ in range(30):
        step, scene = random_step(geometry, rng, "push")
        traj = library.generate(step, scene, rng)
        goal = scene.position(step.reference)
        assert np.abs(traj.hand[:, 2] - scene.hand[2]).max() < 1e-9
        # On the straight line from start to goal, never beyond either end.
        d = goal - scene.hand
        s = (traj.hand - scene.hand) @ d / (d @ d)
        off = traj.hand - scene.hand - s[:, None] * d
        assert np.abs(off).max() < 1e-9 and s.min() >= -1e-9 and s.max() <= 1 + 1e-9


def test_generate_is_reproducible_and_varies(library, geometry):
    task = geometry.sample_task(np.random.default_rng(14))
    scene = geometry.scene(task)  # the hand at rest
    step = Step("grasp", "start_0")
    a = library.generate(step, scene, np.random.default_rng(1))
    b = library.generate(step, scene, np.random.default_rng(1))
    c = library.generate(step, scene, np.random.default_rng(2))
    assert np.array_equal(a.hand, b.hand) and np.array_equal(a.t, b.t)
    assert len(a) != len(c) or not np.array_equal(a.hand, c.hand)


def test_tempo_speeds_up_generation(library, geometry):
    step, scene = random_step(geometry, np.random.default_rng(19), "displace")
    fast = library.replace(tempo=2.0)
    assert library.tempo == 1.0 and fast.models is not library.models
    with pytest.raises(TypeError, match="unknown settings"):
        library.replace(speed=2)
    slow = library.generate(step, scene, np.random.default_rng(0))
    quick = fast.generate(step, scene, np.random.default_rng(0))
    assert quick.duration == pytest.approx(slow.duration / 2, rel=0.05)
    assert np.linalg.norm(quick.hand[-1] - slow.hand[-1]) < 1e-9
    with pytest.raises(ValueError, match="tempo"):
        PrimitiveLibrary(library.models, tempo=0.0)


def test_generate_rejects_unknown_names(library, geometry):
    _, scene = random_step(geometry, np.random.default_rng(15), "grasp")
    with pytest.raises(ValueError, match="no model of primitive 'wave'"):
        library.generate(Step("wave", "rest"), scene, np.random.default_rng(0))
    with pytest.raises(ValueError, match="unknown reference point 'moon'"):
        library.generate(Step("grasp", "moon"), scene, np.random.default_rng(0))


def test_classify_single_primitives(library, geometry):
    from ilrl.tasks.tabletop import HumanMotion, HumanStyle

    rng = np.random.default_rng(20)
    for primitive in ("grasp", "displace", "push", "retract"):
        for _ in range(5):
            step, scene = random_step(geometry, rng, primitive)
            if np.linalg.norm(scene.position(step.reference)[:2] - scene.hand[:2]) < 0.05:
                continue  # no way to go: any primitive looks alike
            person = HumanMotion(HumanStyle.sample(rng)).generate(step, scene, rng)
            assert library.classify(person) == primitive


def test_library_is_a_motion_model(library):
    assert isinstance(library, MotionModel)
    assert library.primitives == ("grasp", "displace", "push", "retract")


def test_save_load_round_trip(library, geometry, tmp_path):
    path = library.save(tmp_path / "lib.npz")
    back = PrimitiveLibrary.load(path)
    for name, model in library.models.items():
        other = back.models[name]
        for part in ("startprob", "transmat", "means", "covars", "duration", "occupancy"):
            assert np.array_equal(getattr(model, part), getattr(other, part))
    for name in ("penalty", "rate", "output_rate", "smoothing", "tempo", "reference_sigma"):
        assert getattr(back, name) == getattr(library, name)
    rng = np.random.default_rng(16)
    for primitive in ("grasp", "displace", "push", "retract"):
        step, scene = random_step(geometry, rng, primitive)
        a = library.generate(step, scene, np.random.default_rng(3))
        b = back.generate(step, scene, np.random.default_rng(3))
        assert np.array_equal(a.hand, b.hand) and np.array_equal(a.gripper, b.gripper)


def test_load_refuses_bad_files(library, tmp_path):
    with pytest.raises(LibraryFileError, match="no such file"):
        PrimitiveLibrary.load(tmp_path / "missing.npz")
    path = library.save(tmp_path / "lib.npz")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(LibraryFileError, match="truncated or corrupted"):
        PrimitiveLibrary.load(path)
    with open(path, "wb") as handle:
        np.savez(handle, format=np.array("ilrl.primitive_library"), version=np.array(9))
    with pytest.raises(LibraryFileError, match="missing member 'config'"):
        PrimitiveLibrary.load(path)
    with open(path, "wb") as handle:
        np.savez(
            handle,
            format=np.array("ilrl.primitive_library"),
            version=np.array(9),
            config=np.array("{}"),
        )
    with pytest.raises(LibraryFileError, match="version"):
        PrimitiveLibrary.load(path)
    library.save(path)
    with np.load(path) as archive:
        arrays = {k: archive[k] for k in archive.files}
    arrays["grasp/transmat"] = arrays["grasp/transmat"][:3]
    with open(path, "wb") as handle:
        np.savez(handle, **arrays)
    with pytest.raises(LibraryFileError, match="transmat must be finite of shape"):
        PrimitiveLibrary.load(path)
    del arrays["grasp/transmat"]
    with open(path, "wb") as handle:
        np.savez(handle, **arrays)
    with pytest.raises(LibraryFileError, match="missing member 'grasp/transmat'"):
        PrimitiveLibrary.load(path)


def test_default_is_loaded_from_the_shipped_file_and_cached(monkeypatch):
    """Loaded, not retrained (how fast: benchmarks/demonstrations.py), and kept."""
    from ilrl.tasks.tabletop.library import _default_library

    def no_training(*args, **kwargs):
        raise AssertionError("the default library was retrained instead of loaded")

    _default_library.cache_clear()
    try:
        with monkeypatch.context() as m:
            m.setattr(PrimitiveLibrary, "build_default", no_training)
            first = PrimitiveLibrary.default()
            assert PrimitiveLibrary.default() is first
        assert set(first.models) == {"grasp", "displace", "push", "retract"}
    finally:
        _default_library.cache_clear()


def test_training_is_deterministic():
    a = PrimitiveLibrary.build_default(seed=3, n_tasks=12)
    b = PrimitiveLibrary.build_default(seed=3, n_tasks=12)
    for name in a.models:
        assert np.array_equal(a.models[name].means, b.models[name].means)
        assert np.array_equal(a.models[name].transmat, b.models[name].transmat)


@pytest.mark.slow
def test_shipped_default_is_build_default_seed_0(library):
    fresh = PrimitiveLibrary.build_default()
    for name, model in library.models.items():
        for part in ("startprob", "transmat", "means", "covars", "duration", "occupancy"):
            np.testing.assert_allclose(
                getattr(fresh.models[name], part), getattr(model, part), rtol=1e-6, atol=1e-8
            )


def test_train_validates_examples():
    with pytest.raises(ValueError, match="shape n x 6"):
        PrimitiveLibrary.train([("grasp", np.zeros((20, 2)), 1.0, 0.1)])
    with pytest.raises(ValueError, match="at least 2 examples"):
        PrimitiveLibrary.train([("grasp", np.zeros((20, len(FEATURES))), 1.0, 0.1)])


def test_features_are_invariant_to_where_the_task_is(library, geometry):
    rng = np.random.default_rng(17)
    step, scene = random_step(geometry, rng, "displace")
    traj = library.generate(step, scene, rng)
    shift = np.array([0.3, -0.2, 0.7])
    f0 = segment_features(traj.hand, traj.gripper, 0.0)
    f1 = segment_features(traj.hand + shift, traj.gripper, 0.7)
    np.testing.assert_allclose(f0, f1, atol=1e-9)


def test_cut_examples_follow_the_step_ends(library, geometry):
    from ilrl.actions import ActionSequence
    from ilrl.tasks.tabletop import perform

    seq = ActionSequence.parse("grasp:start_0 displace:target_0 retract:rest")
    task = geometry.sample_task(np.random.default_rng(18), n_boxes=1)
    traj, ends = perform(seq, geometry.scene(task), library, np.random.default_rng(0))
    examples = cut_examples(traj, seq, ends)
    assert [e[0] for e in examples] == ["grasp", "displace", "retract"]
    grasp, displace, retract = (e[1] for e in examples)
    gripper = FEATURES.index("gripper")
    assert grasp[-1, gripper] == 1 and (grasp[:-1, gripper] == 0).all()
    assert displace[-1, gripper] == 0 and (displace[:-1, gripper] == 1).all()
    assert (retract[:, gripper] == 0).all()
    with pytest.raises(ValueError, match="3 steps but 2 step ends"):
        cut_examples(traj, seq, ends[:2])
