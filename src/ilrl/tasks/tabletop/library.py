"""The primitive library: one hidden Markov model per motion primitive.

Each primitive is a left-to-right Gaussian HMM (``hmmlearn``) over
goal-directed features of a trajectory segment, resampled to a fixed rate
(:data:`RATE` Hz). For a segment from its first sample ``p0`` to its last
``p1``, each frame has (see :func:`segment_features`):

==========  =================================================================
feature     meaning
==========  =================================================================
progress    horizontal progress from ``p0`` to ``p1``: 0 at the start, 1 at the end
rise        height above the straight chord from ``p0`` to ``p1``, in dm
height      height above the lowest reference point (the table-level grasp height), dm
speed       speed divided by the segment's mean speed
climb       vertical velocity divided by the segment's mean speed
gripper     1 where the gripper is closed, else 0
==========  =================================================================

All of them are invariant to where the task is on the table and to how
fast the person moves, so that one model serves every task and teacher.
The same models are used three ways:

- :meth:`PrimitiveLibrary.segment` cuts a demonstration into primitives: a
  dynamic programme over candidate boundaries (gripper changes and pauses)
  maximises the summed likelihood of complete segments (each HMM must end in
  its last state; a segment's gripper pattern must fit its primitive, see
  :data:`GRIPPER_PATTERN`), with a per-segment penalty and a prior that
  segments end at reference points; it labels each segment with its most
  likely primitive and assigns the segment's end point the nearest reference
  point (:ref:`method-demonstrations`).
- :meth:`PrimitiveLibrary.generate` turns a step into a smooth trajectory:
  the HMM's state means laid out over the examples' mean state durations,
  smoothed, and mapped onto the actual start and goal, above the obstacle's
  clearance height where the move lifts (the executor runs these).
- :meth:`PrimitiveLibrary.train` fits the models to example segments
  (:func:`cut_examples` makes them from performed sequences).

Files (``.npz``, read with ``allow_pickle=False``): ``format``
(``"ilrl.primitive_library"``), ``version`` (1), ``config`` (a JSON object:
primitives, feature names, rate, output rate, penalty, smoothing, tempo,
reference sigma), and per
primitive ``<name>/startprob`` (``N``), ``<name>/transmat`` (``N x N``),
``<name>/means`` and ``<name>/covars`` (``N x F``, diagonal), and
``<name>/duration`` (``3``: seconds = a + b * path length, residual std) and
``<name>/occupancy`` (``N``: mean frames per state).
"""

from __future__ import annotations

import itertools
import json
import logging
import os
import zipfile
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path

import numpy as np
from scipy.ndimage import gaussian_filter1d

from ilrl.actions import ActionSequence, Step
from ilrl.files import atomic_write
from ilrl.motion import Scene, Trajectory
from ilrl.tasks.tabletop.vocabulary import PRIMITIVES

try:  # hmmlearn is an optional dependency: the `demos` extra.
    from hmmlearn.hmm import GaussianHMM
except ImportError as _error:  # pragma: no cover - exercised only without the extra
    raise ImportError(
        "the tabletop primitive library needs hmmlearn: install it with `pip install ilrl[demos]`"
    ) from _error

__all__ = [
    "FEATURES",
    "GRIPPER_PATTERN",
    "RATE",
    "LibraryFileError",
    "PrimitiveLibrary",
    "PrimitiveModel",
    "Segment",
    "Segmentation",
    "cut_examples",
    "debounce",
    "resample",
    "segment_features",
]

#: Names of the per-frame features, in column order.
FEATURES: tuple[str, ...] = ("progress", "rise", "height", "speed", "climb", "gripper")

#: Frames per second the features are computed at.
RATE = 20.0

_FORMAT = "ilrl.primitive_library"
_VERSION = 1
_DEFAULT_FILE = "primitive_library.npz"
# Variance floors per feature: no state may claim more certainty than the
# measurement allows (1 mm-ish positions, a switching gripper), which keeps
# one odd frame from dominating a segment's likelihood.
_COVAR_FLOOR = np.array([0.002, 0.004, 0.004, 0.02, 0.02, 0.01])
_SPEED_CAP = 5.0
# The gripper during each primitive: (state throughout, state at the last frame).
# Every primitive switches the gripper at most once, at its very end
# (docs/method.md, the primitives); a segment inconsistent with this cannot be that primitive.
GRIPPER_PATTERN: dict[str, tuple[bool, bool]] = {
    "grasp": (False, True),
    "displace": (True, False),
    "push": (True, False),
    "retract": (False, False),
}
_PARTS = ("startprob", "transmat", "means", "covars", "duration", "occupancy")


class LibraryFileError(ValueError):
    """A primitive-library file that cannot be read or is invalid."""


# ------------------------------------------------------------------ features
def resample(
    trajectory: Trajectory, rate: float = RATE
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The trajectory at (about) ``rate`` Hz, first and last samples kept.

    Positions are interpolated linearly; the gripper holds its last state, so
    a gripper change lands on the first frame at or after it.

    Returns:
        ``(t, hand, gripper)`` of shapes ``n``, ``n x 3`` and ``n``.
    """
    t = trajectory.t
    n = max(round((t[-1] - t[0]) * rate) + 1, 2)
    tt = np.linspace(t[0], t[-1], n)
    if len(t) == 1:
        return tt, np.repeat(trajectory.hand, n, 0), np.repeat(trajectory.gripper, n)
    hand = np.stack([np.interp(tt, t, trajectory.hand[:, k]) for k in range(3)], axis=1)
    idx = np.clip(np.searchsorted(t, tt, side="right") - 1, 0, len(t) - 1)
    gripper = trajectory.gripper[idx].copy()
    gripper[-1] = trajectory.gripper[-1]
    return tt, hand, gripper


def debounce(gripper: np.ndarray, min_run: int) -> np.ndarray:
    """The gripper signal with glitches removed: inner runs shorter than ``min_run`` flipped.

    A gripper that opens for one frame while carrying is a sensor glitch, not
    two primitives; a real switch holds. The first and last runs are kept
    whatever their length (a primitive switches at its very last frame).

    Args:
        gripper: Shape ``n``, ``True`` where closed.
        min_run: The shortest run (frames) that counts.
    """
    g = np.asarray(gripper, dtype=bool).copy()
    if min_run <= 1 or len(g) < 3:
        return g
    changes = np.flatnonzero(g[1:] != g[:-1]) + 1
    bounds = np.concatenate([[0], changes, [len(g)]])
    for a, b in itertools.pairwise(bounds[1:-1]):
        if b - a < min_run:
            g[a:b] = g[a - 1]
    return g


def _floor(references: Mapping[str, np.ndarray], hand: np.ndarray) -> float:
    """The lowest reference point's height: the table-level grasp height."""
    if references:
        return float(min(p[2] for p in references.values()))
    return float(hand[:, 2].min())


def segment_features(
    hand: np.ndarray,
    gripper: np.ndarray,
    floor: float,
    velocity: np.ndarray | None = None,
    rate: float = RATE,
) -> np.ndarray:
    """The per-frame features of one segment (see the module docs).

    Args:
        hand: Hand positions of the segment at ``rate`` Hz, shape ``n x 3``.
        gripper: Gripper states, shape ``n``.
        floor: Height of the lowest reference point.
        velocity: Hand velocity per frame, shape ``n x 3``; estimated from
            ``hand`` when not given (pass it to share one estimate along a
            whole trajectory).
        rate: The frame rate.

    Returns:
        Features, shape ``n x len(FEATURES)``.
    """
    p0, p1 = hand[0], hand[-1]
    d = p1 - p0
    horizontal = float(np.hypot(d[0], d[1]))
    if horizontal > 0.02:
        progress = (hand[:, :2] - p0[:2]) @ d[:2] / horizontal**2
    elif float(np.linalg.norm(d)) > 1e-3:
        progress = (hand - p0) @ d / float(d @ d)
    else:
        progress = np.zeros(len(hand))
    progress = np.clip(progress, -0.5, 1.5)
    chord = p0[2] + np.clip(progress, 0.0, 1.0) * d[2]
    if velocity is None:
        velocity = np.gradient(hand, axis=0) * rate if len(hand) > 1 else np.zeros_like(hand)
    speed = np.linalg.norm(velocity, axis=1)
    mean_speed = max(float(speed.mean()), 1e-3)
    return np.column_stack(
        [
            progress,
            10.0 * (hand[:, 2] - chord),
            10.0 * (hand[:, 2] - floor),
            np.minimum(speed / mean_speed, _SPEED_CAP),
            np.clip(velocity[:, 2] / mean_speed, -_SPEED_CAP, _SPEED_CAP),
            gripper.astype(np.float64),
        ]
    )


def _smoothed_velocity(hand: np.ndarray, rate: float) -> np.ndarray:
    if len(hand) < 2:
        return np.zeros_like(hand)
    smooth = gaussian_filter1d(hand, 1.0, axis=0, mode="nearest")
    return np.gradient(smooth, axis=0) * rate


def cut_examples(
    trajectory: Trajectory,
    sequence: ActionSequence,
    ends: Sequence[int],
    rate: float = RATE,
) -> list[tuple[str, np.ndarray, float, float]]:
    """Cut a performed trajectory at its true step ends into training examples.

    The cut follows the convention :meth:`PrimitiveLibrary.segment` sees: the
    whole trajectory is resampled once, each segment runs from the previous
    boundary frame to its own (both included), and a boundary at a gripper
    change is the first frame showing the new gripper state.

    Args:
        trajectory: The whole trajectory.
        sequence: The steps performed, one per end.
        ends: Index (into ``trajectory``) of the last sample of every step.
        rate: The feature frame rate.

    Returns:
        One ``(primitive, features, duration_s, path_length_m)`` per step.
    """
    if len(ends) != len(sequence):
        raise ValueError(f"{len(sequence)} steps but {len(ends)} step ends")
    tt, hand, gripper = resample(trajectory, rate)
    floor = _floor(trajectory.references, hand)
    velocity = _smoothed_velocity(hand, rate)
    frames = [0]
    for e in ends:
        frames.append(int(np.clip(np.searchsorted(tt, trajectory.t[e] - 1e-9), 0, len(tt) - 1)))
    out = []
    smooth = gaussian_filter1d(hand, 1.0, axis=0, mode="nearest")
    for k, step in enumerate(sequence):
        a, b = frames[k], min(max(frames[k + 1], frames[k] + 1), len(tt) - 1)
        sl = slice(a, b + 1)
        feats = segment_features(hand[sl], gripper[sl], floor, velocity[sl], rate)
        length = float(np.sum(np.linalg.norm(np.diff(smooth[sl], axis=0), axis=1)))
        out.append((step.primitive, feats, float(tt[b] - tt[a]), length))
    return out


# -------------------------------------------------------------------- models
@dataclass(frozen=True)
class PrimitiveModel:
    """The trained model of one primitive.

    Args:
        primitive: Its name.
        startprob: Initial state distribution, shape ``N``.
        transmat: Transition matrix (left-to-right), shape ``N x N``.
        means: State means, shape ``N x F``.
        covars: Diagonal state covariances, shape ``N x F``.
        duration: ``(a, b, std)``: a motion of this primitive along a path of
            ``d`` m takes ``a + b * d`` s, with residual std ``std``.
        occupancy: Mean number of frames the training examples spent in each
            state (Viterbi paths), shape ``N``: the state durations of
            generation.
    """

    primitive: str
    startprob: np.ndarray
    transmat: np.ndarray
    means: np.ndarray
    covars: np.ndarray
    duration: np.ndarray
    occupancy: np.ndarray

    def __post_init__(self) -> None:
        N = np.asarray(self.startprob).shape[0]
        F = len(FEATURES)
        for name, shape in (
            ("startprob", (N,)),
            ("transmat", (N, N)),
            ("means", (N, F)),
            ("covars", (N, F)),
            ("duration", (3,)),
            ("occupancy", (N,)),
        ):
            value = np.array(getattr(self, name), dtype=np.float64)
            if value.shape != shape or not np.isfinite(value).all():
                raise ValueError(
                    f"model {self.primitive!r}: {name} must be finite of shape {shape}, got "
                    f"{value.shape}"
                )
            value.flags.writeable = False
            object.__setattr__(self, name, value)
        if (self.covars <= 0).any() or (self.occupancy < 0).any():
            raise ValueError(f"model {self.primitive!r}: covariances must be positive")
        if not np.allclose(self.transmat.sum(1), 1.0) or not np.isclose(self.startprob.sum(), 1.0):
            raise ValueError(f"model {self.primitive!r}: probabilities must sum to 1")

    @property
    def n_states(self) -> int:
        """Number of hidden states ``N``."""
        return int(self.startprob.shape[0])

    def hmm(self) -> GaussianHMM:
        """An ``hmmlearn`` model holding these parameters."""
        model = GaussianHMM(self.n_states, covariance_type="diag", init_params="", params="")
        model.n_features = len(FEATURES)
        model.startprob_ = self.startprob.copy()
        model.transmat_ = self.transmat.copy()
        model.means_ = self.means.copy()
        model.covars_ = self.covars.copy()
        return model

    def expected_durations(self) -> np.ndarray:
        """Expected frames spent in every state, ``1 / (1 - a_ii)``, shape ``N``.

        The last state is absorbing (infinite); see :attr:`occupancy` for
        what examples really spent there.
        """
        stay = np.clip(np.diag(self.transmat), 0.0, 1.0 - 1e-3)
        return 1.0 / (1.0 - stay)


def _left_to_right_init(
    sequences: list[np.ndarray], n_states: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Start values: each sequence cut into ``n_states`` equal parts, one per state."""
    chunks: list[list[np.ndarray]] = [[] for _ in range(n_states)]
    for x in sequences:
        bounds = np.linspace(0, len(x), n_states + 1).round().astype(int)
        for s in range(n_states):
            part = x[bounds[s] : max(bounds[s + 1], bounds[s] + 1)]
            chunks[s].append(part)
    means = np.stack([np.concatenate(c).mean(0) for c in chunks])
    covars = np.stack([np.concatenate(c).var(0) for c in chunks]) + _COVAR_FLOOR
    mean_len = float(np.mean([len(x) for x in sequences]))
    stay = float(np.clip(1.0 - n_states / mean_len, 0.3, 0.97))
    transmat = np.zeros((n_states, n_states))
    for s in range(n_states - 1):
        transmat[s, s], transmat[s, s + 1] = stay, 1.0 - stay
    transmat[-1, -1] = 1.0
    startprob = np.zeros(n_states)
    startprob[0] = 1.0
    return startprob, transmat, means, covars


def _fit_model(
    primitive: str,
    examples: list[tuple[np.ndarray, float, float]],
    n_states: int,
    n_iter: int,
) -> PrimitiveModel:
    sequences = [x for x, _, _ in examples if len(x) >= n_states]
    if len(sequences) < 2:
        raise ValueError(
            f"primitive {primitive!r} needs at least 2 examples of >= {n_states} frames to "
            f"train, got {len(sequences)}"
        )
    startprob, transmat, means, covars = _left_to_right_init(sequences, n_states)
    model = GaussianHMM(
        n_states,
        covariance_type="diag",
        init_params="",
        params="tmc",  # the start state is fixed: a primitive starts at its beginning
        n_iter=n_iter,
        tol=1e-3,
        min_covar=1e-4,
        implementation="log",
    )
    model.startprob_, model.transmat_, model.means_, model.covars_ = (
        startprob,
        transmat,
        means,
        covars,
    )
    X = np.concatenate(sequences)
    # A state that only ever emits a segment's last frame (the gripper switch)
    # has no observed outgoing transition; hmmlearn logs that on every
    # iteration. It is expected here, and handled below.
    logger = logging.getLogger("hmmlearn.base")
    level = logger.level
    logger.setLevel(logging.ERROR)
    try:
        model.fit(X, lengths=[len(x) for x in sequences])
    finally:
        logger.setLevel(level)
    # Transitions that started at zero stay exactly zero (left to right); a
    # row EM could not estimate keeps its starting value.
    trans = np.where(transmat > 0, np.nan_to_num(model.transmat_), 0.0)
    empty = trans.sum(1) <= 0
    trans[empty] = transmat[empty]
    trans = trans / trans.sum(1, keepdims=True)
    # hmmlearn hands diagonal covariances back as full matrices.
    cov = np.asarray(model.covars_)
    cov = np.maximum(np.diagonal(cov, axis1=1, axis2=2) if cov.ndim == 3 else cov, _COVAR_FLOOR)
    durations = np.array([d for _, d, _ in examples])
    distances = np.array([s for _, _, s in examples])
    A = np.column_stack([np.ones_like(distances), distances])
    coef, *_ = np.linalg.lstsq(A, durations, rcond=None)
    resid = float(np.std(durations - A @ coef))
    fitted = PrimitiveModel(
        primitive, startprob, trans, model.means_, cov, np.array([*coef, resid]), np.ones(n_states)
    )
    hmm = fitted.hmm()
    counts = np.zeros(n_states)
    for x in sequences:
        _, states = hmm.decode(x, algorithm="viterbi")
        counts += np.bincount(states, minlength=n_states)
    return PrimitiveModel(
        primitive,
        startprob,
        trans,
        model.means_,
        cov,
        np.array([*coef, resid]),
        counts / len(sequences),
    )


# ------------------------------------------------------------- segmentation
@dataclass(frozen=True)
class Segment:
    """One segment of a segmented trajectory.

    Args:
        start: Index of its first frame in the resampled trajectory.
        end: Index of its last frame (shared with the next segment's first).
        t_start: Time of the first frame, s.
        t_end: Time of the last frame, s.
        step: The recognised step.
        log_likelihoods: Primitive to log-likelihood of the segment.
        end_point: Where the segment ends, shape ``3``.
        reference_distance: Distance from the end point to its reference point, m.
    """

    start: int
    end: int
    t_start: float
    t_end: float
    step: Step
    log_likelihoods: Mapping[str, float]
    end_point: np.ndarray
    reference_distance: float


@dataclass(frozen=True)
class Segmentation:
    """The result of :meth:`PrimitiveLibrary.segment_detailed`.

    Args:
        segments: The segments in order.
        candidates: The candidate boundary frames that were considered.
        score: The objective of the chosen segmentation.
    """

    segments: tuple[Segment, ...]
    candidates: tuple[int, ...]
    score: float

    @property
    def sequence(self) -> ActionSequence:
        """The recognised action sequence."""
        return ActionSequence(s.step for s in self.segments)


class PrimitiveLibrary:
    """One left-to-right HMM per primitive: train, generate, segment (see the module docs).

    Args:
        models: Primitive name to its model.
        penalty: Log-likelihood cost of every extra segment in segmentation.
        rate: Feature frame rate in Hz.
        output_rate: Sample rate of generated trajectories in Hz.
        smoothing: Width of the generation's smoothing kernel, as a fraction
            of the median state duration (larger: smoother, less detail).
        tempo: Speed-up of generated motions over the examples' timing
            (people pause; a robot need not): durations are divided by it.
        reference_sigma: How far (m, one std) a segment's end may typically
            lie from its reference point in segmentation.
    """

    def __init__(
        self,
        models: Mapping[str, PrimitiveModel],
        penalty: float = 100.0,
        rate: float = RATE,
        output_rate: float = 50.0,
        smoothing: float = 0.8,
        tempo: float = 1.0,
        reference_sigma: float = 0.01,
    ) -> None:
        if not models:
            raise ValueError("a PrimitiveLibrary needs at least one primitive model")
        self.models: dict[str, PrimitiveModel] = dict(models)
        self.penalty = float(penalty)
        self.rate = float(rate)
        self.output_rate = float(output_rate)
        self._hmms = {name: m.hmm() for name, m in self.models.items()}
        self.smoothing = float(smoothing)
        if not tempo > 0:
            raise ValueError(f"tempo must be positive, got {tempo!r}")
        self.tempo = float(tempo)
        if not reference_sigma > 0:
            raise ValueError(f"reference_sigma must be positive, got {reference_sigma!r}")
        self.reference_sigma = float(reference_sigma)

    @property
    def primitives(self) -> tuple[str, ...]:
        """The primitives this library knows."""
        return tuple(self.models)

    def replace(self, **changes: float) -> PrimitiveLibrary:
        """A copy with other settings, e.g. ``PrimitiveLibrary.default().replace(tempo=2)``.

        :meth:`default` returns one shared instance; change settings on a copy.

        Args:
            changes: Any of ``penalty``, ``rate``, ``output_rate``,
                ``smoothing``, ``tempo``, ``reference_sigma``.
        """
        settings = {
            name: getattr(self, name)
            for name in ("penalty", "rate", "output_rate", "smoothing", "tempo", "reference_sigma")
        }
        unknown = sorted(set(changes) - set(settings))
        if unknown:
            raise TypeError(f"unknown settings {unknown}; choose from {sorted(settings)}")
        return PrimitiveLibrary(self.models, **{**settings, **changes})

    # ---------------------------------------------------------------- train
    @classmethod
    def train(
        cls,
        examples: Iterable[tuple[str, np.ndarray, float, float]],
        n_states: int = 8,
        n_iter: int = 30,
        penalty: float = 100.0,
    ) -> PrimitiveLibrary:
        """Fit one HMM per primitive to example segments.

        Args:
            examples: ``(primitive, features, duration_s, path_length_m)`` per
                example, as :func:`cut_examples` makes them; ``features`` has
                shape ``n x len(FEATURES)`` at :data:`RATE` Hz.
            n_states: Hidden states per model.
            n_iter: EM iterations at most.
            penalty: The segmentation's per-segment cost.

        Returns:
            The trained library. Training is deterministic: the same
            examples give the same parameters.
        """
        grouped: dict[str, list[tuple[np.ndarray, float, float]]] = {}
        for primitive, feats, duration, distance in examples:
            feats = np.asarray(feats, dtype=np.float64)
            if feats.ndim != 2 or feats.shape[1] != len(FEATURES):
                raise ValueError(
                    f"example features must have shape n x {len(FEATURES)}, got {feats.shape}"
                )
            grouped.setdefault(primitive, []).append((feats, float(duration), float(distance)))
        order = [p for p in PRIMITIVES if p in grouped] + sorted(set(grouped) - set(PRIMITIVES))
        models = {p: _fit_model(p, grouped[p], n_states, n_iter) for p in order}
        return cls(models, penalty=penalty)

    @classmethod
    def build_default(cls, seed: int = 0, n_tasks: int = 160) -> PrimitiveLibrary:
        """Train the default library from scratch on synthetic human demonstrations.

        The examples are the scripted teacher's plans for ``n_tasks`` random
        tasks of :class:`~ilrl.tasks.tabletop.synthetic.TabletopGeometry` at
        random table heights (some lifting where pushing would do, both
        storage places); three in four are performed by a random
        :class:`~ilrl.tasks.tabletop.synthetic.HumanStyle`, one in four by a
        :class:`~ilrl.tasks.tabletop.synthetic.ViaPointMotion` robot (so that
        stop-and-go executions segment too). Deterministic in ``seed``.
        """
        from ilrl.tasks.tabletop.planning import plan_sequence
        from ilrl.tasks.tabletop.synthetic import (
            HumanMotion,
            HumanStyle,
            SymbolicTabletop,
            TabletopGeometry,
            ViaPointMotion,
            perform,
        )

        rng = np.random.default_rng(seed)
        examples = []
        for i in range(n_tasks):
            geometry = TabletopGeometry(table_height=float(rng.uniform(-0.1, 0.8)))
            env = SymbolicTabletop(geometry, seed=int(rng.integers(2**31)))
            env.reset(n_boxes=1 + i % 3, box_index=0 if i % 2 == 0 else None)
            plan = plan_sequence(
                env.task,
                env.reference_positions(),
                geometry.obstacle,
                box_size=geometry.box_size,
                prefer_lift=bool(rng.uniform() < 0.3),
                store=None if rng.uniform() < 0.5 else str(rng.choice(["store_a", "store_b"])),
            )
            if i % 4 == 3:
                # Every fourth example a scripted robot's via-point motion, so
                # that stop-and-go executions segment too.
                motion: object = ViaPointMotion(
                    rate=float(rng.choice([50.0, 100.0, 240.0])),
                    speed=float(rng.uniform(0.08, 0.5)),
                    approach=float(rng.uniform(0.04, 0.12)),
                    lift=float(rng.uniform(0.01, 0.06)),
                    dwell=float(rng.uniform(0.05, 0.4)),
                    travel_high=bool(rng.uniform() < 0.7),
                )
            else:
                motion = HumanMotion(HumanStyle.sample(rng))
            trajectory, ends = perform(plan, geometry.scene(env.task), motion, rng)
            examples += cut_examples(trajectory, plan, ends)
        return cls.train(examples)

    @classmethod
    def default(cls) -> PrimitiveLibrary:
        """The library ilrl uses out of the box (shipped in ``ilrl/data``, cached).

        It is :meth:`build_default` with seed 0, saved once; loading takes
        milliseconds. If the data file is missing it is rebuilt (a few
        seconds) and kept in memory. Every call returns the same instance:
        use :meth:`replace` for other settings.
        """
        return _default_library()

    # ---------------------------------------------------------- persistence
    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the library to ``path`` (``.npz``, no pickle; see the module docs), atomically."""
        config = {
            "primitives": list(self.models),
            "features": list(FEATURES),
            "rate": self.rate,
            "output_rate": self.output_rate,
            "penalty": self.penalty,
            "smoothing": self.smoothing,
            "tempo": self.tempo,
            "reference_sigma": self.reference_sigma,
        }
        arrays: dict[str, np.ndarray] = {
            "format": np.array(_FORMAT),
            "version": np.array(_VERSION, dtype=np.int64),
            "config": np.array(json.dumps(config, sort_keys=True)),
        }
        for name, m in self.models.items():
            for part in _PARTS:
                arrays[f"{name}/{part}"] = np.asarray(getattr(m, part), dtype=np.float64)
        return atomic_write(path, lambda handle: np.savez_compressed(handle, **arrays))

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> PrimitiveLibrary:
        """Read a library written by :meth:`save`.

        Raises:
            LibraryFileError: For a missing, truncated, corrupted or invalid file.
        """
        path = Path(path)
        if not path.is_file():
            raise LibraryFileError(f"{path}: no such file")
        try:
            with np.load(path, allow_pickle=False) as archive:
                arrays = {name: archive[name] for name in archive.files}
        except ValueError as error:
            raise LibraryFileError(f"{path}: not a primitive-library file ({error})") from None
        except (zipfile.BadZipFile, OSError, EOFError, KeyError) as error:
            raise LibraryFileError(
                f"{path}: the file is truncated or corrupted ({type(error).__name__}: {error})"
            ) from None
        for key in ("format", "version", "config"):
            if key not in arrays:
                raise LibraryFileError(f"{path}: missing member {key!r}")
        if arrays["format"].shape != () or str(arrays["format"]) != _FORMAT:
            raise LibraryFileError(f"{path}: not a primitive-library file")
        if arrays["version"].shape != () or int(arrays["version"]) != _VERSION:
            raise LibraryFileError(
                f"{path}: library format version {arrays['version']!r} is not supported (this "
                f"ilrl reads version {_VERSION})"
            )
        try:
            config = json.loads(str(arrays["config"]))
            if list(config["features"]) != list(FEATURES):
                raise LibraryFileError(
                    f"{path}: the library was trained on features {config['features']}, this "
                    f"ilrl computes {list(FEATURES)}"
                )
            models = {}
            for name in config["primitives"]:
                parts = {}
                for part in _PARTS:
                    key = f"{name}/{part}"
                    if key not in arrays:
                        raise LibraryFileError(f"{path}: missing member {key!r}")
                    parts[part] = arrays[key]
                models[name] = PrimitiveModel(name, **parts)
            return cls(
                models,
                penalty=float(config["penalty"]),
                rate=float(config["rate"]),
                output_rate=float(config["output_rate"]),
                smoothing=float(config["smoothing"]),
                tempo=float(config["tempo"]),
                reference_sigma=float(config["reference_sigma"]),
            )
        except LibraryFileError:
            raise
        except (ValueError, KeyError, TypeError, json.JSONDecodeError) as error:
            raise LibraryFileError(f"{path}: invalid library: {error}") from None

    # -------------------------------------------------------------- scoring
    def log_likelihoods(self, features: np.ndarray) -> dict[str, float]:
        """Log-likelihood of a complete segment under every primitive's model.

        "Complete" means the chain ends in its last state: a segment that
        only covers part of a primitive scores ``-inf`` or low.

        Args:
            features: Shape ``n x len(FEATURES)``.
        """
        out = {}
        for name, hmm in self._hmms.items():
            if len(features) < self.models[name].n_states:
                out[name] = -np.inf
                continue
            log_prob, posteriors = hmm.score_samples(features)
            last = posteriors[-1, -1]
            out[name] = float(log_prob + np.log(last)) if last > 0 else -np.inf
        return out

    def classify(self, trajectory: Trajectory) -> str:
        """The most likely primitive of a trajectory that holds one primitive."""
        _tt, hand, gripper = resample(trajectory, self.rate)
        feats = segment_features(
            hand, gripper, _floor(trajectory.references, hand), _smoothed_velocity(hand, self.rate)
        )
        scores = self.log_likelihoods(feats)
        return max(scores, key=scores.__getitem__)

    # --------------------------------------------------------- segmentation
    def _candidates(
        self, hand: np.ndarray, gripper: np.ndarray, speed: np.ndarray
    ) -> tuple[list[int], set[int]]:
        n = len(hand)
        changes = {int(k) for k in np.flatnonzero(gripper[1:] != gripper[:-1]) + 1}
        peak = float(np.percentile(speed, 95)) if n else 0.0
        slow = speed < max(0.02, 0.12 * peak)
        candidates = set(changes) | {0, n - 1}
        k = 0
        while k < n:
            if slow[k]:
                j = k
                while j + 1 < n and slow[j + 1]:
                    j += 1
                if k > 0 and j < n - 1 and not any(k <= c <= j for c in changes):
                    candidates.add(int(k + np.argmin(speed[k : j + 1])))
                k = j + 1
            else:
                k += 1
        return sorted(candidates), changes

    def _allowed(self, first: bool, last: bool) -> list[str]:
        """The primitives whose gripper pattern fits a segment's first and last frame."""
        out = []
        for name in self.models:
            pattern = GRIPPER_PATTERN.get(name)
            if pattern is None or pattern == (bool(first), bool(last)):
                out.append(name)
        return out

    def segment_detailed(self, trajectory: Trajectory) -> Segmentation:
        """Segment a trajectory and return everything that went into the decision.

        Gripper glitches (inner runs under 0.15 s) are removed first (see
        :func:`debounce`). Boundaries are chosen among candidate frames (every gripper change,
        the slowest frame of every pause, the two ends) by a dynamic
        programme maximising the summed complete-segment log-likelihood of
        the best primitive per segment, minus :attr:`penalty` per segment,
        plus a Gaussian log-likelihood (std :attr:`reference_sigma`) of the
        distance from each segment's end to its nearest reference point. A
        segment never contains a gripper change except at its last frame
        (every primitive switches the gripper at most once, at its end), and
        it is only labelled with a primitive whose gripper pattern it shows
        (:data:`GRIPPER_PATTERN`: ``grasp`` closes at its end, ``displace`` and
        ``push`` open at theirs, ``retract`` keeps it open).

        Args:
            trajectory: The demonstration; its ``references`` are the reference
                points segment ends are assigned to.

        Raises:
            ValueError: If the trajectory is too short to hold a primitive, or
                carries no reference points.
        """
        if not trajectory.references:
            raise ValueError(
                "the trajectory carries no reference points, so segment ends cannot be "
                "assigned to any; record it with the scene's reference_positions()"
            )
        tt, hand, gripper = resample(trajectory, self.rate)
        gripper = debounce(gripper, max(round(0.15 * self.rate), 1))
        floor = _floor(trajectory.references, hand)
        velocity = _smoothed_velocity(hand, self.rate)
        speed = np.linalg.norm(velocity, axis=1)
        cands, changes = self._candidates(hand, gripper, speed)
        change_frames = np.array(sorted(changes), dtype=int)
        m = len(cands)
        names = sorted(trajectory.references)
        points = np.stack([trajectory.references[n] for n in names])
        # A primitive ends at a reference point: a boundary far from every one
        # is unlikely (Gaussian, reference_sigma), whatever the HMMs say.
        ends = [hand[max(c - 2, 0) : c + 1].mean(0) for c in cands]
        reach = np.array([np.linalg.norm(points - e, axis=1).min() for e in ends])
        end_score = -0.5 * (reach / self.reference_sigma) ** 2
        best = np.full(m, -np.inf)
        best[0] = 0.0
        back = np.zeros(m, dtype=int)
        labels: dict[tuple[int, int], tuple[str, dict[str, float]]] = {}
        for k in range(1, m):
            for i in range(k - 1, -1, -1):
                a, b = cands[i], cands[k]
                # A gripper change strictly inside: this and every earlier start are invalid.
                if change_frames.size and ((change_frames > a) & (change_frames < b)).any():
                    break
                if not np.isfinite(best[i]):
                    continue
                allowed = self._allowed(gripper[a], gripper[b])
                if not allowed:
                    continue
                feats = segment_features(
                    hand[a : b + 1], gripper[a : b + 1], floor, velocity[a : b + 1], self.rate
                )
                scores = self.log_likelihoods(feats)
                label = max(allowed, key=scores.__getitem__)
                total = best[i] + scores[label] - self.penalty + end_score[k]
                labels[(i, k)] = (label, scores)
                if total > best[k]:
                    best[k], back[k] = total, i
        if not np.isfinite(best[-1]):
            raise ValueError(
                f"the trajectory ({trajectory.duration:.2f} s) cannot be segmented into complete "
                f"primitives; is it too short or not a demonstration of this task?"
            )
        path = [m - 1]
        while path[-1] != 0:
            path.append(int(back[path[-1]]))
        path.reverse()
        segments = []
        for i, k in itertools.pairwise(path):
            a, b = cands[i], cands[k]
            label, scores = labels[(i, k)]
            # The end point: the hand around the boundary frame, averaged over
            # the boundary's pause to take the tremor out.
            lo = max(a, b - 2)
            end_point = hand[lo : b + 1].mean(0)
            dist = np.linalg.norm(points - end_point, axis=1)
            j = int(np.argmin(dist))
            segments.append(
                Segment(
                    a,
                    b,
                    float(tt[a]),
                    float(tt[b]),
                    Step(label, names[j]),
                    scores,
                    end_point,
                    float(dist[j]),
                )
            )
        return Segmentation(tuple(segments), tuple(cands), float(best[-1]))

    def segment(self, trajectory: Trajectory) -> ActionSequence:
        """The action sequence a demonstration shows (see :meth:`segment_detailed`)."""
        return self.segment_detailed(trajectory).sequence

    # ----------------------------------------------------------- generation
    def generate(self, step: Step, scene: Scene, rng: np.random.Generator) -> Trajectory:
        """A smooth trajectory of ``step`` from ``scene.hand`` to its reference point.

        Implements :class:`ilrl.motion.MotionModel`. The primitive's state
        means of ``progress`` and ``rise`` are laid out over the mean state
        durations of its training examples, smoothed with a Gaussian kernel,
        and mapped onto the straight chord from the hand to the goal (with
        half the person's arc above it); the whole is timed to the duration
        the model predicts for the resulting path length (with a little
        variation drawn from ``rng``), divided by :attr:`tempo`. The scene
        does not say where the obstacle is, so every move but ``push`` travels
        above it: if the hand starts below the travel height (a carried box's
        bottom, or for ``grasp`` and ``retract`` the empty hand, 1 cm above
        ``scene.clearance_height``), it first rises straight up, and if the
        goal is below, it finishes by descending straight down, both as
        minimum-jerk moves. ``push`` slides at the start height on the
        straight line. Ends are exact and at rest (a hand already at the goal stays
        there for 0.3 s); the gripper switches at the
        last sample (``grasp`` closes, ``displace`` and ``push`` open).

        Args:
            step: The primitive and its reference point.
            scene: Where the hand is and where the reference points are.
            rng: Source of the (small) variation between executions.

        Returns:
            The trajectory at :attr:`output_rate` Hz, with ``scene.references``.
        """
        if step.primitive not in self.models:
            raise ValueError(
                f"the library has no model of primitive {step.primitive!r}; it knows "
                f"{list(self.models)}"
            )
        model = self.models[step.primitive]
        p0 = np.array(scene.hand, dtype=float)
        goal = np.array(scene.position(step.reference), dtype=float)
        if step.primitive == "push":
            up, above = p0, goal  # a push slides on the table: no lifting
        else:
            # The scene does not say where the obstacle is: every lifting move
            # travels above it (a carried box's bottom, or the empty hand, above
            # the clearance height), rising first and descending last where
            # its ends are lower.
            travel = scene.clearance_height + 0.01
            if step.primitive == "displace":
                travel += _box_half(scene)
            up = p0 if p0[2] >= travel else np.array([p0[0], p0[1], travel])
            above = goal if goal[2] >= travel else np.array([goal[0], goal[1], travel])
        pieces = []
        if up is not p0:
            pieces.append(self._vertical(p0, up))
        if np.linalg.norm(above[:2] - up[:2]) > 0.02:
            pieces.append(self._travel(model, step.primitive, up, above, rng))
        elif np.linalg.norm(above - up) > 1e-6:
            pieces.append(self._vertical(up, above))  # (almost) no way to go: no arc either
        if above is not goal:
            pieces.append(self._vertical(above, goal))
        if not pieces:  # the hand is already at the goal: it stays there a moment
            pieces.append(self._hold(p0))
        dt = 1.0 / self.output_rate
        hand = np.concatenate([pieces[0], *(piece[1:] for piece in pieces[1:])])
        hand[0], hand[-1] = p0, goal
        t = np.arange(len(hand)) * dt
        holding_before = step.primitive in ("displace", "push")
        gripper = np.full(len(t), holding_before)
        if step.primitive in ("grasp", "displace", "push"):
            gripper[-1] = not holding_before
        return Trajectory(t, hand, gripper, scene.references)

    def _travel(
        self,
        model: PrimitiveModel,
        primitive: str,
        p0: np.ndarray,
        goal: np.ndarray,
        rng: np.random.Generator,
    ) -> np.ndarray:
        """The HMM part of a primitive: from ``p0`` to ``goal``, timed by the duration model.

        Returns:
            Positions at :attr:`output_rate`, shape ``n x 3``.
        """
        a, b, std = model.duration
        # The duration model is in path length: shape the path once to measure
        # it (the shape does not depend on the duration), then time it.
        path = self._path(model, primitive, p0, goal, 2.0)
        length = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
        duration = a + b * length + 0.3 * std * float(rng.standard_normal())
        return self._path(model, primitive, p0, goal, max(duration / self.tempo, 0.6))

    def _path(
        self,
        model: PrimitiveModel,
        primitive: str,
        p0: np.ndarray,
        goal: np.ndarray,
        duration: float,
    ) -> np.ndarray:
        """The primitive's mean path from ``p0`` to ``goal`` over ``duration`` s (``n x 3``)."""
        frames = np.maximum(model.occupancy, 0.5)
        frames = frames / frames.sum() * duration  # seconds per state
        dt = 1.0 / self.output_rate
        # Lay the state means out at the output rate, with a still phase at each end.
        sigma = max(self.smoothing * float(np.median(frames)), 0.2)
        pad = 2.5 * sigma
        edges = np.concatenate([[0.0], np.cumsum(frames)]) + pad
        total = edges[-1] + pad
        t = np.arange(int(np.ceil(total / dt)) + 1) * dt
        state = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, model.n_states - 1)
        progress = gaussian_filter1d(model.means[state, 0], sigma / dt, mode="nearest")
        rise = gaussian_filter1d(model.means[state, 1] / 10.0, sigma / dt, mode="nearest")
        progress = (progress - progress[0]) / max(progress[-1] - progress[0], 1e-9)
        progress = np.maximum.accumulate(np.clip(progress, 0.0, 1.0))
        rise = rise - (rise[0] + progress * (rise[-1] - rise[0]))  # zero at both ends
        hand = p0 + progress[:, None] * (goal - p0)
        if primitive != "push":  # a push slides on the chord: no rise at all
            # Half the person's arc (less on short moves), and never below the
            # chord (a smooth maximum with 0: at most 1.5 mm below where it dips).
            e = 0.003
            half = 0.5 * min(1.0, float(np.linalg.norm(goal[:2] - p0[:2])) / 0.2) * rise
            hand[:, 2] += (half + np.sqrt(half**2 + e**2)) / 2 - e / 2
        hand[0], hand[-1] = p0, goal
        return hand

    def _hold(self, at: np.ndarray) -> np.ndarray:
        """The hand at rest at ``at`` for 0.3 s (divided by :attr:`tempo`)."""
        n = max(int(np.ceil(0.3 / self.tempo * self.output_rate)), 2)
        return np.repeat(np.asarray(at, dtype=float)[None, :], n + 1, axis=0)

    def _vertical(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """A straight minimum-jerk move from ``a`` to ``b`` (peak acceleration 1.5 m/s^2)."""
        distance = float(np.linalg.norm(b - a))
        duration = max(np.sqrt(10.0 / np.sqrt(3.0) * distance / 1.5), 0.3) / self.tempo
        n = max(int(np.ceil(duration * self.output_rate)), 2)
        u = np.linspace(0.0, 1.0, n + 1)
        return a + _min_jerk(u)[:, None] * (b - a)


def _min_jerk(u: np.ndarray) -> np.ndarray:
    return u**3 * (10.0 + u * (-15.0 + 6.0 * u))


def _box_half(scene: Scene) -> float:
    refs = scene.references
    if "start_0" in refs and "start_1" in refs:
        return 0.5 * float(abs(refs["start_1"][2] - refs["start_0"][2]))
    return 0.025


@lru_cache(maxsize=1)
def _default_library() -> PrimitiveLibrary:
    data = resources.files("ilrl") / "data" / _DEFAULT_FILE
    try:
        with resources.as_file(data) as path:
            if Path(path).is_file():
                return PrimitiveLibrary.load(path)
    except (FileNotFoundError, ModuleNotFoundError):
        pass
    return PrimitiveLibrary.build_default()
