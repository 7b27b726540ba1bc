"""The library's file, read with numpy alone, and its models against hand-computed likelihoods."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("hmmlearn", exc_type=ModuleNotFoundError)
from scipy.special import logsumexp
from scipy.stats import norm

from ilrl.tasks.tabletop.library import (
    FEATURES,
    LibraryFileError,
    PrimitiveLibrary,
    PrimitiveModel,
)

F = len(FEATURES)
PARTS = ("startprob", "transmat", "means", "covars", "duration", "occupancy")


def _model(name="grasp", n=2, shift=0.0):
    return PrimitiveModel(
        name,
        np.eye(n)[0],
        np.array([[0.75, 0.25], [0.0, 1.0]]) if n == 2 else np.ones((1, 1)),
        np.arange(n * F, dtype=float).reshape(n, F) / 10 + shift,
        np.full((n, F), 0.5) + np.arange(F) / 20,
        np.array([0.2, 1.5, 0.05]),
        np.full(n, 3.0),
    )


def _small():
    return PrimitiveLibrary(
        {"grasp": _model("grasp"), "push": _model("push", shift=1.0)},
        penalty=12.5,
        rate=10.0,
        output_rate=25.0,
        smoothing=0.5,
        tempo=2.0,
        reference_sigma=0.03,
    )


def _read(path):
    with np.load(path, allow_pickle=False) as archive:
        return {k: archive[k] for k in archive.files}


def _write(path, arrays):
    with open(path, "wb") as handle:
        np.savez(handle, **arrays)


def test_the_file_holds_every_setting_and_part(tmp_path):
    lib = _small()
    path = lib.save(tmp_path / "lib.npz")
    assert path == tmp_path / "lib.npz"
    arrays = _read(path)
    assert str(arrays["format"]) == "ilrl.primitive_library"
    assert arrays["version"].dtype == np.int64 and int(arrays["version"]) == 1
    config = json.loads(str(arrays["config"]))
    assert config == {
        "primitives": ["grasp", "push"],
        "features": list(FEATURES),
        "rate": 10.0,
        "output_rate": 25.0,
        "penalty": 12.5,
        "smoothing": 0.5,
        "tempo": 2.0,
        "reference_sigma": 0.03,
    }
    assert str(arrays["config"]) == json.dumps(config, sort_keys=True)
    assert set(arrays) == {"format", "version", "config"} | {
        f"{m}/{p}" for m in ("grasp", "push") for p in PARTS
    }
    for m in ("grasp", "push"):
        for p in PARTS:
            assert arrays[f"{m}/{p}"].dtype == np.float64
            np.testing.assert_array_equal(arrays[f"{m}/{p}"], getattr(lib.models[m], p))
    back = PrimitiveLibrary.load(path)
    assert list(back.models) == ["grasp", "push"]
    for name in ("penalty", "rate", "output_rate", "smoothing", "tempo", "reference_sigma"):
        assert getattr(back, name) == getattr(lib, name)
    # A str path works as well as a Path.
    assert PrimitiveLibrary.load(str(path)).penalty == 12.5


def test_each_bad_file_is_refused_by_what_is_wrong(tmp_path):
    good = _small().save(tmp_path / "good.npz")
    arrays = _read(good)
    path = tmp_path / "bad.npz"

    def refused(changed):
        _write(path, changed)
        with pytest.raises(LibraryFileError) as info:
            PrimitiveLibrary.load(path)
        return str(info.value).removeprefix(f"{path}: ")

    assert refused({**arrays, "format": np.array("something.else")}) == (
        "not a primitive-library file"
    )
    assert refused({**arrays, "format": np.array(["ilrl.primitive_library"])}) == (
        "not a primitive-library file"
    )
    assert refused({**arrays, "version": np.array([1])}).startswith("library format version")
    assert refused({**arrays, "version": np.array(2)}) == (
        "library format version array(2) is not supported (this ilrl reads version 1)"
    )
    for key in ("format", "version"):
        rest = {k: v for k, v in arrays.items() if k != key}
        assert refused(rest) == f"missing member {key!r}"
    config = json.loads(str(arrays["config"]))
    wrong = {**config, "features": ["progress"]}
    assert refused({**arrays, "config": np.array(json.dumps(wrong))}) == (
        f"the library was trained on features ['progress'], this ilrl computes {list(FEATURES)}"
    )
    assert refused({**arrays, "config": np.array("{not json")}).startswith("invalid library: ")
    no_rate = {k: v for k, v in config.items() if k != "rate"}
    assert refused({**arrays, "config": np.array(json.dumps(no_rate))}) == (
        "invalid library: 'rate'"
    )
    bad_tempo = {**config, "tempo": -1.0}
    assert refused({**arrays, "config": np.array(json.dumps(bad_tempo))}) == (
        "invalid library: tempo must be positive, got -1.0"
    )
    odd = {**config, "smoothing": None}
    assert refused({**arrays, "config": np.array(json.dumps(odd))}).startswith(
        "invalid library: float() argument"
    )
    more = {**config, "primitives": ["grasp", "push", "wave"]}
    assert refused({**arrays, "config": np.array(json.dumps(more))}) == (
        "missing member 'wave/startprob'"
    )
    # A file with pickled objects is not read.
    _write(path, {**arrays, "config": np.array([{"a": 1}], dtype=object)})
    with pytest.raises(LibraryFileError, match=r"bad\.npz: not a primitive-library file \("):
        PrimitiveLibrary.load(path)
    # Not a zip file at all (numpy takes it for a pickle), and a broken zip file.
    path.write_bytes(b"plain text")
    with pytest.raises(LibraryFileError, match=r"bad\.npz: not a primitive-library file \(This"):
        PrimitiveLibrary.load(path)
    path.write_bytes(b"PK\x03\x04 not really")
    with pytest.raises(LibraryFileError) as info:
        PrimitiveLibrary.load(path)
    assert str(info.value) == (
        f"{path}: the file is truncated or corrupted (BadZipFile: File is not a zip file)"
    )
    with pytest.raises(LibraryFileError) as info:
        PrimitiveLibrary.load(tmp_path)
    assert str(info.value) == f"{tmp_path}: no such file"


def test_the_hmm_scores_by_the_forward_algorithm():
    rng = np.random.default_rng(0)
    model = _model()
    x = rng.normal(0.3, 0.8, size=(7, F))
    # log b_s(x_t): independent diagonal Gaussians.
    logb = np.stack(
        [
            norm.logpdf(x, model.means[s], np.sqrt(model.covars[s])).sum(axis=1)
            for s in range(model.n_states)
        ],
        axis=1,
    )
    with np.errstate(divide="ignore"):
        alpha = np.log(model.startprob) + logb[0]
        for t in range(1, len(x)):
            alpha = logsumexp(alpha[:, None] + np.log(model.transmat), axis=0) + logb[t]
    hmm = model.hmm()
    assert hmm.n_components == 2 and hmm.n_features == F
    assert hmm.score(x) == pytest.approx(logsumexp(alpha), rel=1e-10)
    # Its parameters are copies: changing them leaves the model alone.
    hmm.means_[0, 0] = 99.0
    assert model.means[0, 0] == 0.0
    # A complete segment ends in the last state: log P(x, s_T = last) = alpha_T(last).
    lib = PrimitiveLibrary({"grasp": model, "one": _model("one", n=1)})
    scores = lib.log_likelihoods(x)
    assert scores["grasp"] == pytest.approx(alpha[-1], rel=1e-10)
    assert scores["one"] == pytest.approx(
        norm.logpdf(x, model.means[0], np.sqrt(model.covars[0])).sum(), rel=1e-10
    )
    # Shorter than the chain: it cannot be complete.
    assert lib.log_likelihoods(x[:1]) == {"grasp": -np.inf, "one": pytest.approx(logb[0, 0])}


@pytest.mark.parametrize(
    ("part", "value", "message"),
    [
        (
            "transmat",
            np.ones((2, 3)) / 3,
            r"transmat must be finite of shape \(2, 2\), got \(2, 3\)",
        ),
        ("means", np.zeros((2, F - 1)), r"means must be finite of shape \(2, 6\), got \(2, 5\)"),
        ("covars", np.full((2, F), np.nan), r"covars must be finite of shape \(2, 6\)"),
        ("duration", np.zeros(2), r"duration must be finite of shape \(3,\), got \(2,\)"),
        ("occupancy", np.zeros(3), r"occupancy must be finite of shape \(2,\), got \(3,\)"),
        ("covars", np.zeros((2, F)), "covariances must be positive"),
        ("occupancy", np.array([1.0, -0.1]), "covariances must be positive"),
        ("transmat", np.array([[0.5, 0.4], [0.0, 1.0]]), "probabilities must sum to 1"),
        ("startprob", np.array([0.5, 0.4]), "probabilities must sum to 1"),
    ],
)
def test_a_model_refuses_bad_parts_by_name(part, value, message):
    parts = {p: getattr(_model(), p) for p in PARTS}
    parts[part] = value
    with pytest.raises(ValueError, match=f"model 'grasp': {message}"):
        PrimitiveModel("grasp", **parts)


def test_a_models_parts_are_read_only_float_copies():
    means = np.zeros((1, F), dtype=np.float32)
    model = PrimitiveModel("push", [1], [[1]], means, np.ones((1, F)), [0, 0, 0], [0])
    assert model.means.dtype == np.float64 and model.startprob.dtype == np.float64
    means[0, 0] = 5.0
    assert model.means[0, 0] == 0.0
    for p in PARTS:
        with pytest.raises(ValueError, match="read-only"):
            getattr(model, p)[0] = 1.0
    assert model.n_states == 1


def test_library_settings_are_checked_and_kept_as_floats():
    with pytest.raises(ValueError, match="needs at least one primitive model"):
        PrimitiveLibrary({})
    with pytest.raises(ValueError, match="tempo must be positive, got 0"):
        PrimitiveLibrary({"grasp": _model()}, tempo=0)
    with pytest.raises(ValueError, match=r"reference_sigma must be positive, got -0\.01"):
        PrimitiveLibrary({"grasp": _model()}, reference_sigma=-0.01)
    lib = PrimitiveLibrary(
        {"grasp": _model()},
        penalty=3,
        rate=8,
        output_rate=40,
        smoothing=1,
        tempo=2,
        reference_sigma=1,
    )
    for name, value in (
        ("penalty", 3.0),
        ("rate", 8.0),
        ("output_rate", 40.0),
        ("smoothing", 1.0),
        ("tempo", 2.0),
        ("reference_sigma", 1.0),
    ):
        assert type(getattr(lib, name)) is float and getattr(lib, name) == value
    default = PrimitiveLibrary({"grasp": _model()})
    assert (default.penalty, default.rate, default.output_rate) == (100.0, 20.0, 50.0)
    assert (default.smoothing, default.tempo, default.reference_sigma) == (0.8, 1.0, 0.01)
    models = {"grasp": _model()}
    own = PrimitiveLibrary(models)
    models["push"] = _model("push")
    assert own.primitives == ("grasp",)  # a copy of the mapping
    with pytest.raises(TypeError, match=r"unknown settings \['speed'\]; choose from"):
        own.replace(speed=2)
    faster = own.replace(tempo=3.0)
    assert faster.tempo == 3.0 and faster.models == own.models and own.tempo == 1.0
