"""One large default model alone in its process: episode time and peak memory.

``benchmarks/decision.py`` runs several models side by side, so its peak
memory is theirs together. This builds only the default
:class:`~ilrl.models.MixtureQModel` on the decision benchmark's workload and
runs its episodes (decide + the safe search + update, ``brain_episode``).
Prints the medians, the build time, the peak resident memory after the build
and at the end, the memory of the inverses (or factors) held, and a hash of
every episode's decision and pick (equal hashes: equal answers), e.g. to
compare two commits.

    python benchmarks/large_model.py --n 20000 --repeats 5
"""

from __future__ import annotations

import argparse
import hashlib
import resource
import statistics
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
import decision as D
from ilrl.models import MixtureQModel


def peak_mb() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss // 1024  # KiB on Linux


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=20000, help="experiences in the model")
    parser.add_argument("--repeats", type=int, default=5, help="episodes")
    args = parser.parse_args()
    torch.set_num_threads(2)
    n, reps = args.n, args.repeats
    space = D.action_space(max_length=12)
    X, Y = D.experiences(space, n + reps + 1)
    t0 = time.perf_counter()
    model = MixtureQModel(X[:n], Y[:n], state_dim=D.STATE_DIM, max_length=12, weighting="precision")
    build, build_peak = time.perf_counter() - t0, peak_mb()
    long_seq = D.long_sequence()
    times, outcomes = [], []
    for r in range(reps):
        state = torch.rand(
            D.STATE_DIM, dtype=torch.float64, generator=torch.Generator().manual_seed(r)
        )
        t, outcome, _ = D.brain_episode(
            model, space, state, long_seq, X[n + r : n + r + 1], Y[n + r : n + r + 1]
        )
        times.append(t)
        outcomes.append(outcome)
    part = [statistics.median(t[i] for t in times) * 1e3 for i in range(3)]
    episode = statistics.median(sum(t) for t in times) * 1e3
    digest = hashlib.sha1(str(outcomes).encode()).hexdigest()[:12]
    print(
        f"n={n}: episode {episode:.1f} ms (decide {part[0]:.1f}, search {part[1]:.1f}, "
        f"update {part[2]:.1f}); build {build:.1f} s, peak {build_peak} MB after it and "
        f"{peak_mb()} MB at the end; inverses {D.model_megabytes(model):.0f} MB; "
        f"outcomes {digest}"
    )


if __name__ == "__main__":
    main()
