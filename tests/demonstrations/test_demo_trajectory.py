from __future__ import annotations

import os
import stat
import zipfile

import numpy as np
import pytest

pytest.importorskip("hmmlearn", exc_type=ModuleNotFoundError)
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from ilrl.actions import ActionSequence
from ilrl.demonstrations import (
    FORMAT_VERSION,
    Demonstration,
    TrajectoryFileError,
    load_demonstration,
    load_trajectory,
    save_demonstration,
    save_trajectory,
)
from ilrl.demonstrations.trajectory import _trajectory_arrays
from ilrl.files import atomic_write
from ilrl.motion import Trajectory

PLAN = ActionSequence.parse("grasp:start_0 displace:target_0 retract:rest")


def random_trajectory(rng: np.random.Generator, n: int = 50, n_refs: int = 13) -> Trajectory:
    t = np.cumsum(rng.uniform(0.001, 0.05, n))
    hand = rng.normal(0.0, 0.3, (n, 3))
    gripper = rng.uniform(size=n) < 0.5
    refs = {f"ref_{i}": rng.normal(0.0, 0.3, 3) for i in range(n_refs)}
    return Trajectory(t, hand, gripper, refs)


def assert_same(a: Trajectory, b: Trajectory) -> None:
    # Exact, bit for bit: float64 survives the file unchanged.
    assert a.t.dtype == b.t.dtype == np.float64
    assert np.array_equal(a.t, b.t)
    assert np.array_equal(a.hand, b.hand)
    assert np.array_equal(a.gripper, b.gripper) and b.gripper.dtype == np.bool_
    assert sorted(a.references) == sorted(b.references)
    for name in a.references:
        assert np.array_equal(a.references[name], b.references[name])


@pytest.mark.parametrize("seed", range(5))
def test_trajectory_round_trip_is_exact(tmp_path, seed):
    rng = np.random.default_rng(seed)
    traj = random_trajectory(rng, n=int(rng.integers(1, 300)), n_refs=int(rng.integers(0, 14)))
    path = save_trajectory(tmp_path / "traj.npz", traj)
    assert path == tmp_path / "traj.npz" and path.is_file()
    assert_same(traj, load_trajectory(path))


finite = st.floats(allow_nan=False, allow_infinity=False, allow_subnormal=True, width=64)


@settings(max_examples=30, deadline=None)
@given(
    steps=arrays(np.float64, st.integers(1, 40), elements=st.floats(1e-9, 1e6)),
    points=st.data(),
)
def test_round_trip_of_arbitrary_values(tmp_path_factory, steps, points):
    n = len(steps)
    hand = points.draw(arrays(np.float64, (n, 3), elements=finite))
    gripper = points.draw(arrays(np.bool_, n))
    t = np.cumsum(steps) - 1e3
    if not (np.diff(t) > 0).all():  # float rounding can merge huge-and-tiny steps
        return
    refs = {"start_0": points.draw(arrays(np.float64, 3, elements=finite))}
    traj = Trajectory(t, hand, gripper, refs)
    path = tmp_path_factory.mktemp("rt") / "t.npz"
    assert_same(traj, load_trajectory(save_trajectory(path, traj)))


def test_path_is_used_as_given(tmp_path):
    traj = random_trajectory(np.random.default_rng(0))
    save_trajectory(tmp_path / "demo.traj", traj)
    assert (tmp_path / "demo.traj").is_file() and not (tmp_path / "demo.traj.npz").exists()
    assert_same(traj, load_trajectory(tmp_path / "demo.traj"))


def test_demonstration_round_trip(tmp_path):
    traj = random_trajectory(np.random.default_rng(1))
    meta = {"task": {"start": [0.1, -0.2], "target": [0.2, 0.1], "n_boxes": 3, "box_index": 0}}
    demo = Demonstration(traj, PLAN, meta)
    back = Demonstration.load(demo.save(tmp_path / "d.npz"))
    assert_same(traj, back.trajectory)
    assert back.intended == PLAN
    assert back.metadata == meta
    # An unknown intention round-trips as None; a trajectory file loads as a demonstration.
    assert (
        load_demonstration(save_demonstration(tmp_path / "e.npz", Demonstration(traj))).intended
        is None
    )
    plain = load_demonstration(save_trajectory(tmp_path / "f.npz", traj))
    assert plain.intended is None and plain.metadata == {}
    assert_same(traj, load_trajectory(tmp_path / "d.npz"))


def test_demonstration_validates_its_fields():
    traj = random_trajectory(np.random.default_rng(2))
    with pytest.raises(TypeError, match="Trajectory"):
        Demonstration("not a trajectory")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="ActionSequence"):
        Demonstration(traj, "grasp:start_0")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="JSON"):
        Demonstration(traj, PLAN, {"x": object()})


def write_arrays(path, **arrays):
    with open(path, "wb") as handle:
        np.savez(handle, **arrays)
    return path


def good_arrays() -> dict[str, np.ndarray]:
    return _trajectory_arrays(random_trajectory(np.random.default_rng(3), n=20), "ilrl.trajectory")


def test_missing_file(tmp_path):
    with pytest.raises(TrajectoryFileError, match="no such file"):
        load_trajectory(tmp_path / "nope.npz")


def test_truncated_file_is_refused(tmp_path):
    path = save_trajectory(tmp_path / "t.npz", random_trajectory(np.random.default_rng(4), n=500))
    data = path.read_bytes()
    for cut in (10, len(data) // 2, len(data) - 10):
        path.write_bytes(data[:cut])
        with pytest.raises(TrajectoryFileError, match=r"truncated or corrupted|not a valid"):
            load_trajectory(path)


def test_corrupted_file_is_refused(tmp_path):
    path = save_trajectory(tmp_path / "t.npz", random_trajectory(np.random.default_rng(5), n=500))
    data = bytearray(path.read_bytes())
    middle = len(data) // 2
    data[middle : middle + 16] = bytes(16)  # zeros over compressed data: the CRC fails
    path.write_bytes(bytes(data))
    with pytest.raises(TrajectoryFileError):
        load_trajectory(path)


def test_not_a_numpy_file(tmp_path):
    path = tmp_path / "t.npz"
    path.write_text("grasp:start_0 displace:target_0\n")
    with pytest.raises(TrajectoryFileError):
        load_trajectory(path)


def test_missing_member(tmp_path):
    arrays = good_arrays()
    del arrays["hand"]
    with pytest.raises(TrajectoryFileError, match=r"missing member\(s\) \['hand'\]"):
        load_trajectory(write_arrays(tmp_path / "t.npz", **arrays))


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("hand", np.zeros((20, 2)), "'hand' must be float64 of shape"),
        ("hand", np.zeros((20, 3), dtype=np.float32), "'hand' must be float64"),
        ("gripper", np.zeros(19, dtype=bool), "'gripper' must be bool"),
        ("gripper", np.zeros(20), "'gripper' must be bool"),
        ("t", np.zeros((20, 1)), "'t' must be a non-empty float64 vector"),
        ("reference_points", np.zeros((2, 3)), "'reference_points' must be"),
        ("version", np.array(FORMAT_VERSION + 1), "version 2 is not supported"),
        ("format", np.array("something.else"), "is not an ilrl trajectory file"),
    ],
)
def test_invalid_members(tmp_path, key, value, message):
    arrays = good_arrays()
    arrays[key] = value
    with pytest.raises(TrajectoryFileError, match=message):
        load_trajectory(write_arrays(tmp_path / "t.npz", **arrays))


def test_non_monotonic_time(tmp_path):
    arrays = good_arrays()
    t = arrays["t"].copy()
    t[7] = t[6]
    arrays["t"] = t
    with pytest.raises(TrajectoryFileError, match=r"strictly increasing; t\[6\]"):
        load_trajectory(write_arrays(tmp_path / "t.npz", **arrays))
    arrays["t"] = np.where(np.arange(20) == 3, np.nan, good_arrays()["t"])
    with pytest.raises(TrajectoryFileError, match="finite"):
        load_trajectory(write_arrays(tmp_path / "u.npz", **arrays))


def test_object_arrays_are_never_unpickled(tmp_path):
    arrays = good_arrays()
    arrays["reference_names"] = np.array([object()] * 13, dtype=object)
    path = tmp_path / "t.npz"
    with open(path, "wb") as handle:
        np.savez(handle, **arrays)
    with pytest.raises(TrajectoryFileError):
        load_trajectory(path)


def test_invalid_demonstration_members(tmp_path):
    traj = random_trajectory(np.random.default_rng(6))
    path = save_demonstration(tmp_path / "d.npz", Demonstration(traj, PLAN))
    with zipfile.ZipFile(path) as archive:
        arrays = {n[:-4]: np.load(archive.open(n)) for n in archive.namelist()}
    arrays["intended"] = np.array("grasp start_0")
    with pytest.raises(TrajectoryFileError, match="invalid 'intended'"):
        load_demonstration(write_arrays(tmp_path / "e.npz", **arrays))
    arrays["intended"] = np.array(str(PLAN))
    arrays["metadata"] = np.array("{not json")
    with pytest.raises(TrajectoryFileError, match="not valid JSON"):
        load_demonstration(write_arrays(tmp_path / "f.npz", **arrays))
    del arrays["metadata"]
    with pytest.raises(TrajectoryFileError, match="missing member"):
        load_demonstration(write_arrays(tmp_path / "g.npz", **arrays))


def test_atomic_write_leaves_old_file_on_failure(tmp_path):
    traj = random_trajectory(np.random.default_rng(7))
    path = save_trajectory(tmp_path / "t.npz", traj)
    before = path.read_bytes()

    def crash(handle):
        handle.write(b"half a file")
        raise KeyboardInterrupt  # whatever interrupts the write

    with pytest.raises(KeyboardInterrupt):
        atomic_write(path, crash)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.npz"]  # no temporary left
    with pytest.raises(KeyboardInterrupt):
        atomic_write(tmp_path / "new.npz", crash)
    assert not (tmp_path / "new.npz").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.npz"]


def test_atomic_write_replaces_and_makes_an_ordinary_file(tmp_path):
    a = random_trajectory(np.random.default_rng(8))
    b = random_trajectory(np.random.default_rng(9))
    path = save_trajectory(tmp_path / "t.npz", a)
    save_trajectory(path, b)
    assert_same(b, load_trajectory(path))
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~mask


def test_missing_hmmlearn_names_the_extra():
    import subprocess
    import sys
    from pathlib import Path

    import ilrl

    code = (
        "import sys; sys.modules['hmmlearn'] = None\n"
        "try:\n"
        "    import ilrl.tasks.tabletop.library\n"
        "except ImportError as e:\n"
        "    print(e)\n"
    )
    src = str(Path(ilrl.__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": src}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env
    )
    assert "pip install ilrl[demos]" in out.stdout
