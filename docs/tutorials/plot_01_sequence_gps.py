"""
Gaussian processes over action sequences
========================================

ilrl's value model is a Gaussian process whose inputs are *(state, action
sequence)* pairs. This tutorial shows the pieces: how sequences are encoded,
what the string subsequence kernel computes (checked against a brute-force
count), and a BoTorch ``SingleTaskGP`` fitted to a toy function of sequences.
"""

# %%
# Encoding sequences
# ------------------
# An :class:`~ilrl.actions.ActionSpace` fixes the primitives, the reference
# points and the longest sequence. ``encode`` turns sequences into the float
# tensor the kernels read: primitive ids, then reference ids, padded with -1.
import itertools
import os
from collections import Counter

import matplotlib.pyplot as plt
import torch

from ilrl.actions import ActionSequence
from ilrl.kernels import StateActionKernel, SubsequenceStringKernel
from ilrl.tasks.tabletop.vocabulary import action_space

SMOKE = os.environ.get("ILRL_SMOKE") == "1"
torch.manual_seed(0)

space = action_space(max_length=6)
lift = ActionSequence.parse("grasp:start_0 displace:target_0 retract:rest")
push = ActionSequence.parse("grasp:start_0 push:target_0 retract:rest")
print(space.encode([lift, push]))

# %%
# The string subsequence kernel
# -----------------------------
# ``k(x, x') = sum_u phi_u(x) phi_u(x')`` where ``phi_u(x)`` sums
# ``decay ** span`` over every (possibly gapped) occurrence of ``u`` in ``x``.
# For short sequences we can enumerate every occurrence and compare.


def brute_force(x, y, decay):
    def features(s):
        phi = Counter()
        for m in range(1, len(s) + 1):
            for idx in itertools.combinations(range(len(s)), m):
                phi[tuple(s[i] for i in idx)] += decay ** (idx[-1] - idx[0] + 1)
        return phi

    fx, fy = features(x), features(y)
    return sum(v * fy[u] for u, v in fx.items())


kernel = SubsequenceStringKernel(decay=0.5, normalize=False).double()
a, b = [0, 1, 3], [0, 2, 3]  # the primitive ids of `lift` and `push`
ids = torch.tensor([a + [-1] * 3, b + [-1] * 3], dtype=torch.float64)
K = kernel(ids).to_dense().detach()
print(f"kernel: {K[0, 1].item():.6f}   brute force: {brute_force(a, b, 0.5):.6f}")

# %%
# Normalised (the default), a sequence has similarity 1 with itself and the
# similarity falls with every edit:
kernel = SubsequenceStringKernel(decay=0.5).double()
variants = [
    lift,
    push,
    ActionSequence.parse("grasp:start_0 retract:rest"),
    ActionSequence.parse("retract:rest"),
]
K = kernel(space.encode(variants)[:, : space.max_length]).to_dense().detach()
for seq, row in zip(variants, K, strict=True):
    print(f"{seq!s:50s}", " ".join(f"{v:.2f}" for v in row.tolist()))

# %%
# A GP over (state, sequence)
# ---------------------------
# The joint kernel multiplies an RBF over the state with the split kernel (one
# string kernel over the primitives, one over the reference points). A toy
# value: pushing is worth more than lifting when the state's first feature is
# small, and every extra step costs.
from botorch.fit import fit_gpytorch_mll  # noqa: E402
from botorch.models import SingleTaskGP  # noqa: E402
from gpytorch.mlls import ExactMarginalLogLikelihood  # noqa: E402

pool = [lift, push, *space.neighbors(lift)[:40], *space.neighbors(push)[:40]]


def value(state, seq):
    pushes = seq.primitives.count("push")
    return 0.9 - 0.1 * len(seq) + 0.3 * pushes * (0.5 - state[0]) + 0.1 * state[1]


n_train = 40 if SMOKE else 150
idx = torch.randint(len(pool), (n_train + 60,))
states = torch.rand(n_train + 60, 2, dtype=torch.float64)
seqs = [pool[i] for i in idx]
X = torch.cat([states, space.encode(seqs)], -1)
Y = torch.tensor(
    [[value(s.tolist(), q)] for s, q in zip(states, seqs, strict=True)], dtype=torch.float64
)

covar = StateActionKernel(
    state_dim=2, max_length=space.max_length, lengthscale=0.5, fit_lengthscale=True
)
gp = SingleTaskGP(X[:n_train], Y[:n_train], covar_module=covar)
fit_gpytorch_mll(ExactMarginalLogLikelihood(gp.likelihood, gp))
with torch.no_grad():
    pred = gp.posterior(X[n_train:]).mean
rmse = (pred - Y[n_train:]).square().mean().sqrt().item()
baseline = (Y[:n_train].mean() - Y[n_train:]).square().mean().sqrt().item()
print(f"held-out RMSE: GP {rmse:.3f}, constant predictor {baseline:.3f}")

fig, ax = plt.subplots(figsize=(4, 4))
ax.scatter(Y[n_train:].squeeze(), pred.squeeze(), s=12)
lims = [Y.min().item(), Y.max().item()]
ax.plot(lims, lims, "k--", lw=1)
ax.set(xlabel="true value", ylabel="GP mean", title="held-out (state, sequence) pairs")
fig.tight_layout()
plt.show()
