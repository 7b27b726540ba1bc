"""Training of the primitive HMMs against references worked out by hand.

A one-state HMM is a single Gaussian, so EM ends at the frames' mean and
variance; data of well-separated blocks make a left-to-right HMM's states the
blocks, its transitions the counted block lengths and its Viterbi occupancy
the mean block lengths; the duration model is the least-squares line through
the examples' (path length, duration) points.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("hmmlearn", exc_type=ModuleNotFoundError)

from ilrl.tasks.tabletop.library import (
    _COVAR_FLOOR,
    FEATURES,
    PrimitiveLibrary,
    PrimitiveModel,
    _fit_model,
    _left_to_right_init,
)

F = len(FEATURES)


def _blocks(rng, lengths, levels, noise=0.05):
    """One sequence: block ``s`` holds ``lengths[s]`` frames near ``levels[s]`` in every feature."""
    parts = [
        lvl + noise * rng.standard_normal((n, F)) for n, lvl in zip(lengths, levels, strict=True)
    ]
    return np.concatenate(parts)


def test_one_state_is_the_frames_mean_and_variance():
    rng = np.random.default_rng(0)
    scale = np.array([1.0, 2.0, 0.5, 3.0, 1.5, 0.0])  # the last feature is constant
    sequences = [rng.standard_normal((n, F)) * scale + 4.0 for n in (300, 500, 400, 350)]
    examples = [(x, 1.0 + 0.1 * i, 0.2 * i) for i, x in enumerate(sequences)]
    model = _fit_model("grasp", examples, n_states=1, n_iter=5)
    X = np.concatenate(sequences)
    assert model.primitive == "grasp" and model.n_states == 1
    np.testing.assert_allclose(model.means[0], X.mean(0), rtol=1e-9, atol=1e-9)
    # hmmlearn's covariance prior (0.01 over 1550 frames) shifts the variance a little.
    np.testing.assert_allclose(model.covars[0, :5], X.var(0)[:5], rtol=1e-3)
    # A constant feature's variance is floored.
    assert model.covars[0, 5] == _COVAR_FLOOR[5]
    assert model.startprob.tolist() == [1.0]
    assert model.transmat.tolist() == [[1.0]]
    # Every frame is in the one state: the mean sequence length.
    assert model.occupancy[0] == pytest.approx(X.shape[0] / 4)


def test_separated_blocks_give_counted_transitions_and_occupancy():
    rng = np.random.default_rng(1)
    levels = (0.0, 5.0, 10.0)
    lengths = [rng.integers(6, 20, size=3) for _ in range(12)]
    sequences = [_blocks(rng, n, levels) for n in lengths]
    examples = [(x, 1.0, 0.1) for x in sequences]
    model = _fit_model("displace", examples, n_states=3, n_iter=30)
    L = np.array(lengths)
    for s in range(3):
        np.testing.assert_allclose(model.means[s], levels[s], atol=0.05)
        block = np.concatenate(
            [x[sum(n[:s]) : sum(n[: s + 1])] for x, n in zip(sequences, L, strict=True)]
        )
        expected = np.maximum(block.var(0), _COVAR_FLOOR)
        np.testing.assert_allclose(model.covars[s], expected, rtol=0.05)
    # Left to right: stay or go one on; the last state absorbs.
    stay = (L[:, :2].sum(0) - len(L)) / L[:, :2].sum(0)
    expected = np.array([[stay[0], 1 - stay[0], 0.0], [0.0, stay[1], 1 - stay[1]], [0, 0, 1.0]])
    np.testing.assert_allclose(model.transmat, expected, atol=1e-6)
    assert model.transmat[1, 0] == 0.0 and model.transmat[0, 2] == 0.0
    assert model.transmat[2].tolist() == [0.0, 0.0, 1.0]
    assert model.startprob.tolist() == [1.0, 0.0, 0.0]
    np.testing.assert_allclose(model.occupancy, L.mean(0))


def test_duration_model_is_the_least_squares_line_through_every_example():
    rng = np.random.default_rng(2)
    distances = rng.uniform(0.05, 0.6, size=9)
    durations = 0.4 + 1.5 * distances + 0.05 * rng.standard_normal(9)
    examples = [
        (_blocks(rng, (5, 5), (0.0, 3.0)), t, d) for t, d in zip(durations, distances, strict=True)
    ]
    # Too short for two states: left out of the HMM, not of the duration model.
    examples[3] = (np.zeros((1, F)), durations[3], distances[3])
    model = _fit_model("push", examples, n_states=2, n_iter=10)
    slope, intercept = np.polyfit(distances, durations, 1)
    np.testing.assert_allclose(model.duration[:2], [intercept, slope], rtol=1e-9)
    residual = durations - (intercept + slope * distances)
    assert model.duration[2] == pytest.approx(np.sqrt(np.mean(residual**2)), rel=1e-9)
    # The occupancy averages over the 8 sequences the HMM saw.
    assert model.occupancy.sum() == pytest.approx(10.0)


def test_too_few_long_examples_are_refused_by_name():
    long, short = np.zeros((4, F)), np.zeros((2, F))
    with pytest.raises(ValueError) as info:
        _fit_model("retract", [(long, 1.0, 0.1), (short, 1.0, 0.1)], n_states=3, n_iter=5)
    assert str(info.value) == (
        "primitive 'retract' needs at least 2 examples of >= 3 frames to train, got 1"
    )
    # Exactly n_states frames is long enough.
    model = _fit_model("retract", [(long[:3] + 1, 1.0, 0.1), (long[:3], 2.0, 0.3)], 3, 5)
    assert model.n_states == 3


def test_left_to_right_start_values_by_hand():
    x = np.arange(12.0)[:, None] * np.ones(F)  # frames 0..11, every feature alike
    y = 100.0 + np.arange(6.0)[:, None] * np.ones(F)
    startprob, transmat, means, covars = _left_to_right_init([x, y], 3)
    # Thirds: x in 0-3, 4-7, 8-11; y in 100-101, 102-103, 104-105.
    parts = [
        np.r_[0:4, 100:102],
        np.r_[4:8, 102:104],
        np.r_[8:12, 104:106],
    ]
    for s, p in enumerate(parts):
        np.testing.assert_allclose(means[s], np.mean(p))
        np.testing.assert_allclose(covars[s], np.var(p) + _COVAR_FLOOR)
    stay = 1.0 - 3 / 9.0  # three states over a mean length of 9 frames
    np.testing.assert_allclose(
        transmat, [[stay, 1 - stay, 0.0], [0.0, stay, 1 - stay], [0.0, 0.0, 1.0]]
    )
    assert startprob.tolist() == [1.0, 0.0, 0.0]


def test_left_to_right_start_values_of_short_and_long_sequences():
    # Two frames over three states: the rounded cuts 0, 1, 1, 2 give the middle
    # state frame 1 rather than nothing.
    x = np.array([[0.0] * F, [6.0] * F])
    _, transmat, means, _ = _left_to_right_init([x, x], 3)
    np.testing.assert_allclose(means[:, 0], [0.0, 6.0, 6.0])
    assert transmat[0, 0] == pytest.approx(0.3)  # 1 - 3/2 clipped up
    _, transmat, _, _ = _left_to_right_init([np.zeros((400, F)), np.zeros((200, F))], 2)
    assert transmat[0, 0] == pytest.approx(0.97)  # 1 - 2/300 clipped down
    assert transmat[0, 1] == pytest.approx(0.03)
    assert transmat[1].tolist() == [0.0, 1.0]


def test_train_groups_examples_by_primitive_in_vocabulary_order():
    rng = np.random.default_rng(3)

    def ex(name, level, n=6):
        return (name, _blocks(rng, (n, n), (level, level + 2.0)), 1.0, 0.1)

    examples = [ex("push", 0.0), ex("zoom", 1.0), ex("grasp", 2.0), ex("push", 0.5)]
    examples += [ex("grasp", 2.5), ex("zoom", 1.5), ex("aim", 3.0), ex("aim", 3.5)]
    lib = PrimitiveLibrary.train(examples, n_states=2, n_iter=5, penalty=7.5)
    assert list(lib.models) == ["grasp", "push", "aim", "zoom"]
    assert lib.penalty == 7.5
    assert all(m.n_states == 2 for m in lib.models.values())
    # Each model saw its own examples only.
    np.testing.assert_allclose(lib.models["push"].means[0], 0.25, atol=0.05)
    np.testing.assert_allclose(lib.models["aim"].means[1], 5.25, atol=0.05)
    default = PrimitiveLibrary.train(examples[:1] + examples[3:4] + examples[2:3] + examples[4:5])
    assert default.penalty == 100.0
    assert all(m.n_states == 8 for m in default.models.values())
    with pytest.raises(ValueError, match=r"shape n x 6, got \(5,\)"):
        PrimitiveLibrary.train([("push", np.zeros(5), 1.0, 0.1)])
    with pytest.raises(ValueError, match=r"shape n x 6, got \(4, 5\)"):
        PrimitiveLibrary.train([("push", np.zeros((4, 5)), 1.0, 0.1)])


def test_expected_durations_by_hand():
    transmat = np.array([[0.5, 0.5, 0.0], [0.0, 0.9, 0.1], [0.0, 0.0, 1.0]])
    model = PrimitiveModel(
        "grasp",
        np.array([1.0, 0.0, 0.0]),
        transmat,
        np.zeros((3, F)),
        np.ones((3, F)),
        np.array([0.1, 1.0, 0.01]),
        np.array([2.0, 10.0, 4.0]),
    )
    np.testing.assert_allclose(model.expected_durations(), [2.0, 10.0, 1000.0])
