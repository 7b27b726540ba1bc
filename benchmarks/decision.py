"""Per-episode cost of the learner's brain: decide, search the neighbourhood, update.

Workload: the stacked-boxes action space (4 primitives, 13 references,
``max_length=12``), a 6-d state, and ``n`` stored experiences whose sequences
come from a pool of task-like sequences (3 to 12 steps) with random edits, as a
learner's experience does. One episode = ``decide`` (eq. 4 over the positives)
+ expected deviation over the one-edit neighbourhood of a long sequence
(about 900 candidates) + adding the executed experience to the model.

Prints, for n = 150, 1000, 5000: the median episode time and its breakdown.
episode: decide + the learner's search with its safe set (``safe``) + update.
+reach: the same episode with broad reach, the learner's default, which adds a
second model's bounds for 3 candidates (those whose sequence reaches) and its
update, fitted to the successes alone; the vetting's own bookkeeping (a few
sequences per task class in Python sets) is left out. +local: the +reach episode
with broad reach's local model too (the tabletop's: its layout declares the push
local), fitted to every experience with the positions scaled 1.0 / 0.5, which
judges the candidates that hold a push and that the safe set admitted (as the
learner does) and is updated every episode. search: ``optimize_neighborhood`` with
ExpectedDeviation alone, broken down into kernel (time in both components'
cross-covariance calls, memoised string-kernel values included), solve (the
rest of the components' predictions, mostly triangular solves) and acq+rest
(the rest of the search, from building the candidates to expected deviation).
update: adding one experience to the model.

    python benchmarks/decision.py [--sizes 150 1000 5000] [--repeats 7]
"""

from __future__ import annotations

import argparse
import random
import statistics
import time

import torch

from ilrl.acquisition import (
    ExpectedDeviation,
    expected_deviation_and_posterior,
    neighborhood_inputs,
    optimize_neighborhood,
)
from ilrl.actions import ActionSequence, ActionSpace, Step
from ilrl.decision import decide
from ilrl.models import MixtureQModel
from ilrl.tasks.tabletop.vocabulary import action_space

STATE_DIM = 6


def sequence_pool(space: ActionSpace, rng: random.Random, size: int = 40) -> list[ActionSequence]:
    pool = []
    for _ in range(size):
        n_moves = rng.randint(1, 3)
        steps = []
        for _ in range(n_moves):
            steps.append(Step("grasp", rng.choice(space.references[:9])))
            steps.append(Step(rng.choice(["displace", "push"]), rng.choice(space.references[:12])))
        steps.append(Step("retract", "rest"))
        pool.append(ActionSequence(steps))
    return pool


def experiences(space: ActionSpace, n: int, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    rng = random.Random(seed)
    pool = sequence_pool(space, rng)
    seqs = []
    for _ in range(n):
        seq = rng.choice(pool)
        if rng.random() < 0.3:
            seq = rng.choice(space.neighbors(seq)[:200])
        seqs.append(seq)
    g = torch.Generator().manual_seed(seed)
    S = torch.rand(n, STATE_DIM, generator=g, dtype=torch.float64)
    X = torch.cat([S, space.encode(seqs)], -1)
    Y = torch.where(
        torch.rand(n, 1, generator=g, dtype=torch.float64) < 0.8,
        0.6 + 0.3 * torch.rand(n, 1, generator=g, dtype=torch.float64),
        -torch.ones(n, 1, dtype=torch.float64),
    )
    return X, Y


class Stopwatch:
    """Time spent in both components' covariance calls and whole predictions."""

    def __init__(self, model: MixtureQModel) -> None:
        self.gps = (model.success_gp, model.failure_gp)
        self.kernel = self.predict = 0.0

    def _wrap(self, fn, attr):
        def timed_fn(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                setattr(self, attr, getattr(self, attr) + time.perf_counter() - t0)

        return timed_fn

    def __enter__(self) -> Stopwatch:
        self.saved = [(gp.cross_covariance, gp.factored_cross) for gp in self.gps]
        for gp in self.gps:
            gp.cross_covariance = self._wrap(gp.cross_covariance, "kernel")
            gp.factored_cross = self._wrap(gp.factored_cross, "kernel")
            gp.predict = self._wrap(gp.predict, "predict")
        return self

    def __exit__(self, *exc) -> None:
        for gp, (cross, factored) in zip(self.gps, self.saved, strict=True):
            gp.cross_covariance, gp.factored_cross = cross, factored
            del gp.predict  # back to the class's method


def timed(fn, *args, **kwargs) -> float:
    t0 = time.perf_counter()
    fn(*args, **kwargs)
    return time.perf_counter() - t0


def bench(n: int, repeats: int, weighting: str = "precision") -> dict[str, float]:
    space = action_space(max_length=12)
    X, Y = experiences(space, n + repeats + 1)
    t0 = time.perf_counter()
    model = MixtureQModel(X[:n], Y[:n], state_dim=STATE_DIM, max_length=12, weighting=weighting)
    build = time.perf_counter() - t0
    # Broad reach's second model: the successes alone, positions scaled 0.1 / 0.5.
    factor = torch.tensor([0.2] * 4 + [1.0] * (X.shape[-1] - 4), dtype=X.dtype)
    XR = X * factor
    won = Y[:n, 0] > 0
    reach = MixtureQModel(
        XR[:n][won], Y[:n][won], state_dim=STATE_DIM, max_length=12, weighting=weighting
    )
    # The local model: every experience, positions scaled 1.0 / 0.5.
    narrow = torch.tensor([2.0] * 4 + [1.0] * (X.shape[-1] - 4), dtype=X.dtype)
    XL = X * narrow
    local = MixtureQModel(XL[:n], Y[:n], state_dim=STATE_DIM, max_length=12, weighting=weighting)
    push = float(space.primitives.index("push"))
    long_seq = ActionSequence(
        [Step("grasp", "start_1"), Step("displace", "store_a_0")] * 2
        + [Step("grasp", "start_0"), Step("push", "target_0")] * 2
        + [Step("grasp", "store_a_0"), Step("displace", "target_1"), Step("retract", "rest")]
    )
    rows: dict[str, list[float]] = {
        k: []
        for k in (
            "episode",
            "reach",
            "local",
            "decide",
            "search",
            "safe",
            "update",
            "kernel",
            "solve",
        )
    }
    for r in range(repeats):
        state = torch.rand(
            STATE_DIM, dtype=torch.float64, generator=torch.Generator().manual_seed(r)
        )
        positives = model.success_gp.train_X

        t_decide = timed(decide, model, space, state, positives)
        best_f = float(
            model.posterior(torch.cat([state, space.encode(long_seq)[0]])[None, None]).mean
        )
        acq = ExpectedDeviation(model, best_f=best_f)
        with Stopwatch(model) as watch:
            t_search = timed(optimize_neighborhood, acq, space, state, long_seq)
        t_kernel, t_solve = watch.kernel, watch.predict - watch.kernel
        # The learner's own search: the same posterior also gives the safe set.
        t0 = time.perf_counter()
        candidates = neighborhood_inputs(space, state, long_seq)
        _, mean, variance = expected_deviation_and_posterior(model, candidates, best_f)
        safe = mean - 2.0 * variance.clamp_min(0).sqrt() > 0
        t_safe = time.perf_counter() - t0
        # Broad reach: ED and the bounds from one posterior, then the reach model on
        # the few candidates whose sequence reaches (here 3), and a second update.
        t0 = time.perf_counter()
        expected_deviation_and_posterior(model, candidates, best_f)
        expected_deviation_and_posterior(reach, candidates[:3] * factor, best_f)
        t_reach = time.perf_counter() - t0
        # The local model on the candidates with a push, and its update.
        t0 = time.perf_counter()
        pushing = safe & (candidates[:, 0, STATE_DIM : STATE_DIM + 12] == push).any(-1)
        expected_deviation_and_posterior(local, candidates[pushing] * narrow, 0.0)
        t_local = time.perf_counter() - t0
        new = n + r
        t_update = timed(model.add_observations, X[new : new + 1], Y[new : new + 1])
        if Y[new, 0] > 0:
            t_reach += timed(reach.add_observations, XR[new : new + 1], Y[new : new + 1])
        t_local += timed(local.add_observations, XL[new : new + 1], Y[new : new + 1])
        rows["episode"].append(t_decide + t_safe + t_update)
        rows["reach"].append(t_decide + t_reach + t_update)
        rows["local"].append(t_decide + t_reach + t_local + t_update)
        rows["safe"].append(t_safe)
        rows["decide"].append(t_decide)
        rows["search"].append(t_search)
        rows["update"].append(t_update)
        rows["kernel"].append(t_kernel)
        rows["solve"].append(t_solve)
    out = {k: statistics.median(v) * 1e3 for k, v in rows.items()}
    out["build"] = build * 1e3
    out["candidates"] = neighborhood_inputs(space, state, long_seq).shape[0]
    out["pushing"] = int(pushing.sum())
    return out


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    parser.add_argument("--sizes", type=int, nargs="+", default=[150, 1000, 5000])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument(
        "--weighting",
        default="precision",
        choices=["precision", "reduction"],
        help="the mixture's weighting rule (the learner's default: precision)",
    )
    args = parser.parse_args()
    torch.set_num_threads(2)
    print(f"threads={torch.get_num_threads()}, medians of {args.repeats} episodes, milliseconds")
    # Columns: heading, and the figure of bench()'s result (acq+rest is the search's remainder).
    columns = {
        "episode": "episode",
        "+reach": "reach",
        "+local": "local",
        "decide": "decide",
        "search": "search",
        "safe": "safe",
        "update": "update",
        "kernel": "kernel",
        "solve": "solve",
        "acq+rest": "rest",
        "build": "build",
    }
    print(" ".join(f"{h:>9}" for h in ("n", *columns)))
    for n in args.sizes:
        r = bench(n, args.repeats, args.weighting)
        r["rest"] = r["search"] - r["kernel"] - r["solve"]
        print(f"{n:>9} " + " ".join(f"{r[key]:>9.1f}" for key in columns.values()))
    print(
        f"candidates per search: {int(r['candidates'])}, of which the local model "
        f"judges {int(r['pushing'])}"
    )


if __name__ == "__main__":
    main()
