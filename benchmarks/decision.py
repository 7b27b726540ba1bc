"""Per-episode cost of the learner's brain: decide, search the neighbourhood, update.

Workload: the stacked-boxes action space (4 primitives, 13 references,
``max_length=12``), a 6-d state, and ``n`` stored experiences whose sequences
come from a pool of task-like sequences (3 to 12 steps) with random edits, as a
learner's experience does. One episode = ``decide`` (eq. 4 over the positives)
+ expected deviation over the one-edit neighbourhood of a long sequence
(about 900 candidates) + adding the executed experience to the model.

Prints, for n = 150, 1000, 5000: the median episode time and its breakdown.
episode: decide + the search with a value bound on every candidate (``safe``) + update.
+evidence: the learner's default episode, with its evidence part
(:class:`~ilrl.extensions.Evidence`, the tabletop's layout: four positions, two
context features, ``push`` local): eq. (4) with its per-positive weights, the
search through ``optimize_neighborhood`` with its candidates and filter, the
value model's update and the outcome model's (one refit of the sequence's GP
and of the shared prior median). search: ``optimize_neighborhood`` with
ExpectedDeviation alone, broken down into kernel (time in both components'
cross-covariance calls, memoised string-kernel values included), solve (the
rest of the components' predictions, mostly triangular solves) and acq+rest
(the rest of the search, from building the candidates to expected deviation).
update: adding one experience to the model.

The columns above are of the default model, which keeps each component's
inverse covariance past ``INVERSE_FROM`` experiences and brackets the
variances of the queries at one state (``BOUND_RANK``), predicting exactly
only those that can win. *unbounded* is the same episode (decide + safe
search + update) of the same model without the brackets (``bound_rank=None``:
every query predicted), *x* the ratio of the two, and *same* the fraction of
episodes in which the two decided and chose alike. *exact* is the episode of
the model that keeps the Cholesky factor at every size (``inverse_from=None``),
all run on the same data and states in the same process. A second table compares
the two models episode by episode: how often eq. (4) made the same decision
(kind, example, proposal) and the search chose the same sequence, and the
absolute differences of the posterior mean and standard deviation over the
search's candidates and over 256 positives per episode (eq. 4's inputs).
*MB*: the memory of both components' factor or inverse (or, for a local
component, its memoised local factors); *peak MB*: the process's peak resident
memory so far (all models of the run).

``--local-from N`` makes the default model predict with local GPs past ``N``
experiences per component (``--neighbours`` each; off by default, see
``ilrl.models.mixture.LOCAL_FROM``); ``--plot FILE.png`` draws the episode time
against n on log axes.

    python benchmarks/decision.py [--sizes 150 1000 5000] [--repeats 7] [--exact-max 10000]
"""

from __future__ import annotations

import argparse
import json
import random
import resource
import statistics
import time

import numpy as np
import torch
from torch import Tensor

from ilrl.acquisition import (
    ExpectedDeviation,
    expected_deviation_and_posterior,
    neighborhood_inputs,
    optimize_neighborhood,
)
from ilrl.actions import ActionSequence, ActionSpace, Step
from ilrl.decision import Decision, decide
from ilrl.extensions import Evidence, PartView
from ilrl.models import MixtureQModel
from ilrl.models.mixture import INVERSE_FROM, LOCAL_FROM, NEIGHBOURS
from ilrl.records import Episode
from ilrl.tasks.layout import StateLayout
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


def long_sequence() -> ActionSequence:
    """The sequence whose neighbourhood the learner's search scores (1186 candidates)."""
    return ActionSequence(
        [Step("grasp", "start_1"), Step("displace", "store_a_0")] * 2
        + [Step("grasp", "start_0"), Step("push", "target_0")] * 2
        + [Step("grasp", "store_a_0"), Step("displace", "target_1"), Step("retract", "rest")]
    )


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
    # The last two features name a task class (the box count and the highlighted box).
    S[:, 4:] = torch.randint(0, 3, (n, 2), generator=g).to(S) / 2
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
            gp.predict_bounds = self._wrap(gp.predict_bounds, "predict")
        return self

    def __exit__(self, *exc) -> None:
        for gp, (cross, factored) in zip(self.gps, self.saved, strict=True):
            gp.cross_covariance, gp.factored_cross = cross, factored
            del gp.predict, gp.predict_bounds  # back to the class's methods


def timed(fn, *args, **kwargs) -> float:
    t0 = time.perf_counter()
    fn(*args, **kwargs)
    return time.perf_counter() - t0


def model_megabytes(model: MixtureQModel) -> float:
    """The memory of both components' Cholesky factor or inverse buffer."""
    total = 0
    for gp in (model.success_gp, model.failure_gp):
        if gp.is_local:
            factors = [entry[2] for entry in gp._local_memo.values()]  # the memoised factors
            total += sum(f.numel() * f.element_size() for f in factors)
        elif gp.keeps_inverse:
            total += gp._store.nbytes
        else:
            total += gp._L.numel() * gp._L.element_size()
    return total / 2**20


def brain_episode(model, space, state, long_seq, new_X, new_Y):
    """decide + the safe search + update; returns the times and what was decided and found."""
    positives = model.success_gp.train_X
    t0 = time.perf_counter()
    decision = decide(model, space, state, positives)
    t_decide = time.perf_counter() - t0
    best_f = float(model.posterior(torch.cat([state, space.encode(long_seq)[0]])[None, None]).mean)
    # The learner's own search: the candidates whose value bound is positive may be chosen.
    t0 = time.perf_counter()
    acq = ExpectedDeviation(model, best_f=best_f)
    found = optimize_neighborhood(acq, space, state, long_seq, admit=safe)
    t_safe = time.perf_counter() - t0
    # The posterior of every candidate, for the comparison of the models (not timed).
    candidates = neighborhood_inputs(space, state, long_seq)
    _, mean, variance = expected_deviation_and_posterior(model, candidates, best_f)
    t_update = timed(model.add_observations, new_X, new_Y)
    chosen = None if found is None else found[0]
    outcome = (decision.kind, decision.example_index, decision.proposal, chosen)
    return (t_decide, t_safe, t_update), outcome, (mean.reshape(-1), variance.reshape(-1))


def safe(X: Tensor, mean: Tensor, variance: Tensor) -> Tensor:
    """The safe set: a positive value two standard deviations down."""
    return mean - 2.0 * variance.clamp_min(0).sqrt() > 0


def bench(
    n: int,
    repeats: int,
    weighting: str = "precision",
    compare: bool = True,
    inverse_from: int | None = INVERSE_FROM,
    local_from: int | None = LOCAL_FROM,
    neighbours: int = NEIGHBOURS,
) -> tuple[dict[str, float], dict[str, float] | None]:
    space = action_space(max_length=12)
    X, Y = experiences(space, n + repeats + 1)
    t0 = time.perf_counter()
    kw = dict(state_dim=STATE_DIM, max_length=12, weighting=weighting)
    scalable = dict(inverse_from=inverse_from, local_from=local_from, neighbours=neighbours)
    model = MixtureQModel(X[:n], Y[:n], **scalable, **kw)
    build = time.perf_counter() - t0
    exact = None
    if compare:
        exact = MixtureQModel(X[:n], Y[:n], inverse_from=None, local_from=None, **kw)
    unbounded = MixtureQModel(X[:n], Y[:n], bound_rank=None, **scalable, **kw)
    evidence = Evidence()
    layout = StateLayout(continuous=(0, 1, 2, 3), context=(4, 5), local=("push",))
    learner_model = MixtureQModel(X[:n], Y[:n], **scalable, **kw)

    def value(inputs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        with torch.no_grad():
            posterior = learner_model.posterior(inputs.unsqueeze(-2))
        return posterior.mean.reshape(-1), posterior.variance.reshape(-1)

    evidence.attach(PartView(space, layout, STATE_DIM, 1.0, value))
    t0 = time.perf_counter()
    evidence.model.add(X[:n], torch.where(Y[:n, 0] > 0, 1.0, -1.0).to(X))
    build_evidence = time.perf_counter() - t0
    long_seq = long_sequence()
    keys = (
        "episode",
        "unbounded",
        "exact",
        "evidence",
        "decide",
        "search",
        "safe",
        "update",
        "kernel",
        "solve",
    )
    rows: dict[str, list[float]] = {k: [] for k in keys}
    same_decision = same_choice = same_unbounded = 0
    errors: dict[str, list[Tensor]] = {k: [] for k in ("cand_mu", "cand_sd", "pos_mu", "pos_sd")}
    for r in range(repeats):
        state = torch.rand(
            STATE_DIM, dtype=torch.float64, generator=torch.Generator().manual_seed(r)
        )
        if exact is not None:
            # 256 positives (eq. 4's inputs, each at its own state): the dense path.
            pick = torch.randperm(
                model.success_gp.num_train, generator=torch.Generator().manual_seed(r)
            )[:256]
            with torch.no_grad():
                posts = [
                    m.posterior(m.success_gp.train_X[pick].unsqueeze(-2)) for m in (model, exact)
                ]
            errors["pos_mu"].append((posts[0].mean - posts[1].mean).abs().reshape(-1))
            errors["pos_sd"].append(
                (posts[0].variance.sqrt() - posts[1].variance.sqrt()).abs().reshape(-1)
            )
        new = n + r
        runs = {}
        # Alternate which model goes first, so that neither profits from the other's
        # warm caches or suffers the other's load more often.
        models = {"scalable": model, "unbounded": unbounded, "exact": exact}
        order = ("scalable", "unbounded", "exact")
        for which in order[r % 3 :] + order[: r % 3]:
            if models[which] is None:
                continue
            runs[which] = brain_episode(
                models[which],
                space,
                state,
                long_seq,
                X[new : new + 1],
                Y[new : new + 1],
            )
        times, outcome, moments = runs["scalable"]
        rows["unbounded"].append(sum(runs["unbounded"][0]))
        same_unbounded += outcome == runs["unbounded"][1]
        if exact is not None:
            times_exact, outcome_exact, moments_exact = runs["exact"]
            rows["exact"].append(sum(times_exact))
            same_decision += outcome[:3] == outcome_exact[:3]
            same_choice += outcome[3] == outcome_exact[3]
            errors["cand_mu"].append((moments[0] - moments_exact[0]).abs())
            errors["cand_sd"].append(
                (moments[1].clamp_min(0).sqrt() - moments_exact[1].clamp_min(0).sqrt()).abs()
            )
        t_decide, t_safe, t_update = times
        # The breakdown after the episode, so that the episode pays for what the
        # model memoises per state (the update has made the memo stale since).
        best_f = float(
            model.posterior(torch.cat([state, space.encode(long_seq)[0]])[None, None]).mean
        )
        acq = ExpectedDeviation(model, best_f=best_f)
        with Stopwatch(model) as watch:
            t_search = timed(optimize_neighborhood, acq, space, state, long_seq)
        t_kernel, t_solve = watch.kernel, watch.predict - watch.kernel
        t_evidence = timed(
            evidence_episode, learner_model, evidence, space, state, X[new], Y[new, 0]
        )
        rows["episode"].append(t_decide + t_safe + t_update)
        rows["evidence"].append(t_evidence)
        rows["safe"].append(t_safe)
        rows["decide"].append(t_decide)
        rows["search"].append(t_search)
        rows["update"].append(t_update)
        rows["kernel"].append(t_kernel)
        rows["solve"].append(t_solve)
    out = {k: statistics.median(v) * 1e3 if v else float("nan") for k, v in rows.items()}
    out["speedup"] = out["unbounded"] / out["episode"]
    out["same_unbounded"] = same_unbounded / repeats
    out["build"] = build * 1e3
    out["build_evidence"] = build_evidence * 1e3
    out["candidates"] = neighborhood_inputs(space, state, long_seq).shape[0]
    out["groups"] = len(evidence.model.groups())
    out["MB"] = model_megabytes(model)
    out["peak"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB on Linux
    if exact is None:
        return out, None
    stats = {
        "episodes": repeats,
        "decisions": same_decision / repeats,
        "choices": same_choice / repeats,
    }
    for key, parts in errors.items():
        values = torch.cat(parts).numpy()
        stats[key + "_mean"] = float(values.mean())
        stats[key + "_p99"] = float(np.percentile(values, 99))
        stats[key + "_max"] = float(values.max())
    return out, stats


def evidence_episode(
    model: MixtureQModel,
    evidence: Evidence,
    space: ActionSpace,
    state: torch.Tensor,
    new: torch.Tensor,
    reward: torch.Tensor,
) -> None:
    """One episode of the learner with its evidence part, as InteractiveLearner runs it."""
    positives = model.success_gp.train_X
    decision = decide(
        model,
        space,
        state,
        positives,
        theta=0.25,
        alpha=0.25,
        state_weights=evidence.decision_weights(positives),
    )
    start = decision.example_sequence
    best_f = float(model.posterior(torch.cat([state, space.encode(start)[0]])[None, None]).mean)
    acq = ExpectedDeviation(model, best_f=best_f)

    def admit(X, mean, variance):
        everything = torch.ones(X.shape[0], dtype=torch.bool)
        return evidence.admit(state, X, mean, variance, everything)

    optimize_neighborhood(acq, space, state, start, extra=evidence.candidates(state), admit=admit)
    model.add_observations(new.unsqueeze(0), reward.reshape(1, 1))
    executed = space.decode(new[STATE_DIM:].unsqueeze(0))[0]
    episode = Episode(
        episode=1,
        state=tuple(new[:STATE_DIM].tolist()),
        decision=Decision.ACT,
        approved=None,
        proposal=None,
        executed=executed,
        reward=float(reward),
        success=bool(reward > 0),
        decision_score=None,
        time_s=0.0,
    )
    evidence.record(episode, new[:STATE_DIM])


def plot(rows: list[tuple[int, dict[str, float]]], path: str) -> None:
    """Per-episode time against n for the default and the exact model, log-log."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    fig, ax = plt.subplots(figsize=(5.5, 3.8), dpi=120)
    sizes = [n for n, _ in rows]
    ax.plot(sizes, [r["episode"] for _, r in rows], "o-", label="default model (brackets)")
    ax.plot(
        sizes, [r["unbounded"] for _, r in rows], "^-.", label="the same, every query predicted"
    )
    exact = [(n, r["exact"]) for n, r in rows if r["exact"] == r["exact"]]  # NaN: not run
    if exact:
        ax.plot(*zip(*exact, strict=True), "s--", label="Cholesky factor at every size")
    ax.axhline(100, color="0.6", lw=0.8, ls=":")  # the targets at 5000 and 20 000
    ax.axhline(300, color="0.6", lw=0.8, ls=":")
    ax.set(xscale="log", yscale="log", xlabel="experiences n", ylabel="ms per episode")
    ax.set_xticks(sizes, [f"{n:,}" for n in sizes])
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    for ms in (100, 300):
        ax.annotate(f"{ms} ms", (sizes[0], ms), fontsize=7, color="0.4", va="bottom")
    ax.set_title("decide + safe search + update, median", fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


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
    parser.add_argument(
        "--inverse-from",
        type=int,
        default=INVERSE_FROM,
        help="the default model's inverse_from (experiences per component)",
    )
    parser.add_argument(
        "--local-from",
        type=int,
        default=LOCAL_FROM,
        help="the default model's local_from (experiences per component; 0: never local)",
    )
    parser.add_argument(
        "--neighbours", type=int, default=NEIGHBOURS, help="the experiences of each local GP"
    )
    parser.add_argument(
        "--exact-max",
        type=int,
        default=10000,
        help="compare with the Cholesky-factor model up to this n (its cost grows ~n^2.4)",
    )
    parser.add_argument(
        "--plot", metavar="FILE.png", help="draw the episode time against n, log axes, here"
    )
    parser.add_argument("--json", metavar="FILE.json", help="write the table's figures here")
    args = parser.parse_args()
    torch.set_num_threads(2)
    print(
        f"threads={torch.get_num_threads()}, medians of {args.repeats} episodes, milliseconds; "
        f"the default model keeps the inverse from {args.inverse_from} experiences per component"
    )
    # Columns: heading, and the figure of bench()'s result (acq+rest is the search's remainder).
    columns = {
        "episode": "episode",
        "unbounded": "unbounded",
        "x": "speedup",
        "same": "same_unbounded",
        "exact": "exact",
        "+evidence": "evidence",
        "decide": "decide",
        "search": "search",
        "safe": "safe",
        "update": "update",
        "kernel": "kernel",
        "solve": "solve",
        "acq+rest": "rest",
        "build": "build",
        "MB": "MB",
        "peak MB": "peak",
    }
    print(" ".join(f"{h:>9}" for h in ("n", *columns)))
    comparisons = []
    rows = []
    for n in args.sizes:
        r, stats = bench(
            n,
            args.repeats,
            args.weighting,
            n <= args.exact_max,
            args.inverse_from,
            args.local_from or None,
            args.neighbours,
        )
        r["rest"] = r["search"] - r["kernel"] - r["solve"]
        print(f"{n:>9} " + " ".join(f"{r[key]:>9.1f}" for key in columns.values()), flush=True)
        rows.append((n, r))
        if stats is not None:
            comparisons.append((n, stats))
    if args.plot:
        plot(rows, args.plot)
        print(f"plot: {args.plot}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({str(n): r for n, r in rows}, f, indent=1)
        print(f"results: {args.json}")
    print(
        f"candidates per search: {int(r['candidates'])}; outcome GPs (class x sequence): "
        f"{int(r['groups'])}; building them took {r['build_evidence']:.0f} ms"
    )
    if comparisons:
        print(
            "\nagainst the Cholesky-factor model, episode by episode "
            "(|difference|: mean / p99 / max)"
        )
        print(
            f"{'n':>6} {'episodes':>8} {'same eq.4':>9} {'same pick':>9} "
            f"{'mean, candidates':>28} {'sd, candidates':>28} "
            f"{'mean, positives':>28} {'sd, positives':>28}"
        )
        for n, st in comparisons:
            cells = [
                " / ".join(f"{st[f'{key}_{s}']:.1e}" for s in ("mean", "p99", "max"))
                for key in ("cand_mu", "cand_sd", "pos_mu", "pos_sd")
            ]
            print(
                f"{n:>6} {st['episodes']:>8} {st['decisions']:>9.0%} {st['choices']:>9.0%} "
                + " ".join(f"{c:>28}" for c in cells)
            )


if __name__ == "__main__":
    main()
