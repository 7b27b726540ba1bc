r"""Compiled dynamic programme of the string subsequence kernel (private).

For two sequences ``s`` and ``t`` the kernel of the paper's eqs. (1)-(2) summed over
the orders ``m = 1 .. M`` is a sum over *chains*: increasing index tuples
``i`` of ``s`` and ``j`` of ``t`` with ``s[i] == t[j]``, each weighted by
``λ^(l(i) + l(j))``. Let ``E_m(p, q)`` be the weight of all chains of order
``m`` whose last match is ``(p, q)``. Then ``E_1(p, q) = λ²`` at every match
and

    E_m(p, q) = [s_p = t_q] Σ_{p' < p, q' < q} E_{m-1}(p', q') λ^{(p - p') + (q - q')},

because extending a chain from ``(p', q')`` to ``(p, q)`` lengthens both spans
by ``p - p'`` and ``q - q'``. ``k = Σ_m Σ_{p,q} E_m(p, q)``.

Two evaluations of the same recursion, chosen per pair by their cost:

* *sparse*: over the list of matches only, ``O(M · #matches²)``; the usual
  case for alphabets of ten or more symbols, where matches are rare;
* *dense*: Lodhi's ``O(M · |s| · |t|)`` tables, with the 2-D decayed prefix sum
  split into a pass along ``t`` and a pass along ``s`` (the role of Lodhi's
  ``K''``), so that no subtraction, hence no cancellation, occurs.

Both carry the derivative with respect to ``λ`` alongside each table entry
(forward mode), so a backward pass costs one extra multiply-add per term
instead of a second traversal. Every entry point takes a flag so the
derivative is only computed when asked for.

All entry points take one table of (unique) sequences, built by
:func:`make_table`, and index into it.
"""

from __future__ import annotations

import numba as nb
import numpy as np

__all__ = [
    "PARALLEL_MIN_PAIRS",
    "make_table",
    "n_chunks",
    "ssk_cross",
    "ssk_diag",
    "ssk_pairs",
    "ssk_symmetric",
]

# Below this many pair evaluations the serial loops run: on a busy machine
# waking (and then spinning) a thread pool costs more than it saves.
PARALLEL_MIN_PAIRS = 20_000


def n_chunks() -> int:
    """Parallel tasks per flattened loop: about 16 per numba thread, enough for
    load balance when the pairs' costs differ, few enough that each task's
    scratch allocation is free."""
    return 16 * nb.get_num_threads()


@nb.njit(cache=True, fastmath=False, nogil=True)
def _powers(lam, n):
    pw = np.empty(n + 1)
    dpw = np.empty(n + 1)
    pw[0] = 1.0
    dpw[0] = 0.0
    for d in range(1, n + 1):
        pw[d] = pw[d - 1] * lam
        dpw[d] = d * pw[d - 1]
    return pw, dpw


@nb.njit(cache=True, nogil=True)
def build_index(seqs, lens, n_symbols):
    """Where each symbol occurs in each row: a CSR table.

    Args:
        seqs: `U x L` ids in ``0 .. n_symbols-1``, padded with ``-1``.
        lens: `U` row lengths.
        n_symbols: The alphabet size ``A``.

    Returns:
        ``(off, pos)``: the positions of symbol ``a`` in row ``r`` are
        ``pos[off[r, a]:off[r, a + 1]]``, ascending.
    """
    n, width = seqs.shape
    off = np.zeros((n, n_symbols + 1), np.int32)
    pos = np.empty(max(n * width, 1), np.int32)
    fill = np.empty(n_symbols, np.int32)
    base = 0
    for r in range(n):
        for p in range(lens[r]):
            off[r, seqs[r, p] + 1] += 1
        off[r, 0] = base
        for a in range(n_symbols):
            off[r, a + 1] += off[r, a]
        for a in range(n_symbols):
            fill[a] = off[r, a]
        for p in range(lens[r]):
            a = seqs[r, p]
            pos[fill[a]] = p
            fill[a] += 1
        base += lens[r]
    return off, pos


# Modes of the core loop: which pair task t stands for, and where it goes.
_PAIRS = 0  # (first[t], second[t]) -> K[t]
_CROSS = 1  # (first[t // C], second[t % C]) -> K[t], row-major R x C
_UPPER = 2  # t-th entry of the upper triangle (diagonal included) of R x R
_SELF = 3  # (t, t), unnormalised: the self-kernels of the table


@nb.njit(cache=True, nogil=True)
def _run(
    seqs, lens, off, pos, mode, first, second, lo, hi, max_order, pw, dpw, want_grad,
    normalize, isd, rd, K, dK,
):  # fmt: skip
    """Evaluate pair tasks ``lo .. hi-1`` of ``mode`` into the flat ``K`` and ``dK``.

    The whole per-pair computation is written out in this one loop: as
    separate (even inlined) numba functions, the reference counting of the
    scratch arrays cost as much as the work for sequences this short.
    """
    width = seqs.shape[1]
    nn = width * width
    mp = np.empty(nn, np.int64)
    mq = np.empty(nn, np.int64)
    rs = np.empty(nn, np.int64)
    e0 = np.empty(nn)
    e1 = np.empty(nn)
    g0 = np.empty(nn)
    g1 = np.empty(nn)
    srow = np.empty(width + 1)
    sgrow = np.empty(width + 1)
    lam = pw[1]
    nr = first.shape[0]
    nc = second.shape[0]
    # Row and column of task lo in the upper triangle (row i holds nr - i tasks).
    ui = 0
    uj = 0
    if mode == _UPPER:
        rem = lo
        while rem >= nr - ui:
            rem -= nr - ui
            ui += 1
        uj = ui + rem
    for t in range(lo, hi):
        if mode == _PAIRS:
            a = first[t]
            b = second[t]
            out = t
        elif mode == _CROSS:
            i = t // nc
            a = first[i]
            b = second[t - i * nc]
            out = t
        elif mode == _UPPER:
            a = first[ui]
            b = first[uj]
            out = ui * nr + uj
            uj += 1
            if uj == nr:
                ui += 1
                uj = ui
        else:
            a = t
            b = t
            out = t
        if normalize and a == b:
            K[out] = 1.0
            if want_grad:
                dK[out] = 0.0
            continue
        ls = lens[a]
        lt = lens[b]
        m_top = min(max_order, ls, lt)
        # The match list in row-major order; rs[k] = index of the first match of
        # the row of match k, so that every predecessor of k lies in [0, rs[k]).
        # The symbol index finds them in O(|s| + #matches) instead of O(|s| |t|).
        nm = 0
        if m_top > 0:
            for p in range(ls):
                sym = seqs[a, p]
                row_first = nm
                for kk in range(off[b, sym], off[b, sym + 1]):
                    mp[nm] = p
                    mq[nm] = pos[kk]
                    rs[nm] = row_first
                    nm += 1
        k = nm * pw[2]
        dk = nm * dpw[2]
        if m_top >= 2 and nm > 1:
            # Predecessor scans cost about nm²/2 per order, the dense tables
            # about 4·|s|·|t| flops per order (twice that with the derivative).
            if nm * nm <= 8 * ls * lt:
                # E_m(i) = Σ_{j before i, in both} E_{m-1}(j) λ^(Δp + Δq).
                for i in range(nm):
                    e0[i] = pw[2]
                    g0[i] = dpw[2]
                for _m in range(2, m_top + 1):
                    tot = 0.0
                    dtot = 0.0
                    for i in range(nm):
                        pi = mp[i]
                        qi = mq[i]
                        e = 0.0
                        g = 0.0
                        for j in range(rs[i]):
                            if mq[j] < qi:
                                d = pi - mp[j] + qi - mq[j]
                                e += e0[j] * pw[d]
                                if want_grad:
                                    g += g0[j] * pw[d] + e0[j] * dpw[d]
                        e1[i] = e
                        g1[i] = g
                        tot += e
                        dtot += g
                    k += tot
                    dk += dtot
                    if tot == 0.0:
                        break
                    for i in range(nm):
                        e0[i] = e1[i]
                        g0[i] = g1[i]
            else:
                # Lodhi's tables, flat ls x lt, row-major.
                for p in range(ls):
                    sp = seqs[a, p]
                    for q in range(lt):
                        if seqs[b, q] == sp:
                            e0[p * lt + q] = pw[2]
                            g0[p * lt + q] = dpw[2]
                        else:
                            e0[p * lt + q] = 0.0
                            g0[p * lt + q] = 0.0
                for _m in range(2, m_top + 1):
                    tot = 0.0
                    dtot = 0.0
                    for q in range(lt):
                        srow[q] = 0.0
                        sgrow[q] = 0.0
                    for p in range(ls):
                        if p > 0:
                            # srow[q] <- S(p, q) = λ (S(p-1, q) + R(p-1, q)),
                            # r = R(p-1, q) = Σ_{q' < q} E(p-1, q') λ^(q - q').
                            r = 0.0
                            dr = 0.0
                            base = (p - 1) * lt
                            for q in range(lt):
                                x = srow[q] + r
                                if want_grad:
                                    sgrow[q] = x + lam * (sgrow[q] + dr)
                                    dr = (r + e0[base + q]) + lam * (dr + g0[base + q])
                                srow[q] = lam * x
                                r = lam * (r + e0[base + q])
                        sp = seqs[a, p]
                        for q in range(lt):
                            if p > 0 and seqs[b, q] == sp:
                                e1[p * lt + q] = srow[q]
                                g1[p * lt + q] = sgrow[q]
                                tot += srow[q]
                                dtot += sgrow[q]
                            else:
                                e1[p * lt + q] = 0.0
                                g1[p * lt + q] = 0.0
                    k += tot
                    dk += dtot
                    if tot == 0.0:
                        break
                    for i in range(ls * lt):
                        e0[i] = e1[i]
                        g0[i] = g1[i]
        if normalize:
            # Quotient rule, with isd = 1/sqrt(k(s, s)) and rd = k'(s, s)/k(s, s)
            # per row; isd = 0 for an empty sequence, which matches only itself.
            scale = isd[a] * isd[b]
            kn = k * scale
            dk = dk * scale - 0.5 * kn * (rd[a] + rd[b])
            k = kn
        K[out] = k
        if want_grad:
            dK[out] = dk


@nb.njit(cache=True, nogil=True, parallel=True)
def _run_parallel(
    seqs, lens, off, pos, mode, first, second, total, nchunks, max_order, pw, dpw,
    want_grad, normalize, isd, rd, K, dK,
):  # fmt: skip
    nchunks = min(total, max(1, nchunks))
    for c in nb.prange(nchunks):
        # The parfor index is unsigned; mixed with signed ints it would give floats.
        ci = np.int64(c)
        _run(
            seqs, lens, off, pos, mode, first, second, ci * total // nchunks,
            (ci + 1) * total // nchunks, max_order, pw, dpw, want_grad, normalize, isd, rd,
            K, dK,
        )  # fmt: skip


@nb.njit(cache=True, nogil=True)
def _mirror(K):
    # Copy the upper triangle to the lower one in cache-sized tiles.
    n = K.shape[0]
    tile = 64
    for ib in range(0, n, tile):
        for jb in range(ib, n, tile):
            for i in range(ib, min(ib + tile, n)):
                for j in range(max(jb, i + 1), min(jb + tile, n)):
                    K[j, i] = K[i, j]


def _parallel(n_pairs: int) -> bool:
    return n_pairs >= PARALLEL_MIN_PAIRS and nb.get_num_threads() > 1


def _dispatch(
    tab, mode, first, second, total, out_size, max_order, lam, want_grad, normalize, diag, ddiag
):
    # total: the number of pair tasks; out_size: the length of the flat output.
    seqs, lens, off, pos = tab
    pw, dpw = _powers(lam, 2 * seqs.shape[1] + 2)
    K = np.empty(out_size)
    dK = np.zeros(out_size if want_grad else 1)
    args = (seqs, lens, off, pos, mode, first, second)
    if normalize:
        # Per-row factors of the normalisation, so pairs need no sqrt or division.
        nonempty = diag > 0.0
        safe = np.where(nonempty, diag, 1.0)
        isd = np.where(nonempty, 1.0 / np.sqrt(safe), 0.0)
        rd = np.where(nonempty, ddiag / safe, 0.0) if want_grad else isd
    else:
        isd = rd = diag
    tail = (max_order, pw, dpw, want_grad, normalize, isd, rd, K, dK)
    if total > 0:
        if _parallel(total):
            _run_parallel(*args, total, n_chunks(), *tail)
        else:
            _run(*args, 0, total, *tail)
    return K, dK


_NO_DIAG = np.zeros(1)
_NO_ROWS = np.zeros(0, np.int64)


def ssk_diag(tab, max_order, lam, want_grad):
    """Unnormalised self-kernels ``k(s, s)`` of every row, and their λ-derivatives.

    Returns:
        ``(d, dd)``, each `U` (``dd`` is zeros unless ``want_grad``).
    """
    n = tab[0].shape[0]
    d, dd = _dispatch(
        tab, _SELF, _NO_ROWS, _NO_ROWS, n, n, max_order, lam, want_grad, False, _NO_DIAG, _NO_DIAG
    )
    return d, (dd if want_grad else np.zeros(n))


def make_table(seqs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The table every entry point takes: ``(ids, lens, off, pos)``.

    Args:
        seqs: `U x L` int64 ids ``>= 0``, right-padded with ``-1``.

    Returns:
        The ids renumbered densely (``0 .. A-1``; equality is all the kernel
        looks at), the row lengths, and the symbol index of :func:`build_index`.
    """
    seqs = np.ascontiguousarray(seqs, dtype=np.int64)
    lens = (seqs >= 0).sum(axis=1).astype(np.int64)
    valid = seqs >= 0
    symbols, dense = np.unique(seqs[valid], return_inverse=True)
    ids = np.full_like(seqs, -1)
    ids[valid] = dense.reshape(-1)
    off, pos = build_index(ids, lens, max(len(symbols), 1))
    return ids, lens, off, pos


def ssk_symmetric(tab, rows, max_order, lam, want_grad, normalize, diag, ddiag):
    """``K[i, j] = k(rows[i], rows[j])``, each unordered pair computed once.

    Args:
        tab: The table of :func:`make_table`.
        rows: `R` int64 indices into the table.
        max_order: The highest order; lam: the decay.
        want_grad: Also compute ``∂K/∂λ``.
        normalize: Normalise with the self-kernels ``diag`` (``ddiag`` their
            derivatives), both from :func:`ssk_diag`.

    Returns:
        ``(K, dK)``, each `R x R` (``dK`` is `1 x 1` zeros unless ``want_grad``).
    """
    n = rows.shape[0]
    # The upper triangle, then mirrored in tiles: writing K[j, i] next to
    # K[i, j] would walk down columns, a cache miss per pair.
    K, dK = _dispatch(
        tab,
        _UPPER,
        rows,
        rows,
        n * (n + 1) // 2,
        n * n,
        max_order,
        lam,
        want_grad,
        normalize,
        diag,
        ddiag,
    )
    K = K.reshape(n, n)  # n = 0: the empty 0 x 0
    _mirror(K)
    if want_grad:
        dK = dK.reshape(n, n)
        _mirror(dK)
    else:
        dK = dK.reshape(1, 1)
    return K, dK


def ssk_cross(tab, rows, cols, max_order, lam, want_grad, normalize, diag, ddiag):
    """``K[i, j] = k(rows[i], cols[j])``.

    Returns:
        ``(K, dK)``, each `R x C` (``dK`` is `1 x 1` zeros unless ``want_grad``).
    """
    nr, nc = rows.shape[0], cols.shape[0]
    K, dK = _dispatch(
        tab, _CROSS, rows, cols, nr * nc, nr * nc, max_order, lam, want_grad, normalize, diag, ddiag
    )
    return K.reshape(nr, nc), (dK.reshape(nr, nc) if want_grad else dK.reshape(1, 1))


def ssk_pairs(tab, first, second, max_order, lam, want_grad, normalize, diag, ddiag):
    """``K[p] = k(first[p], second[p])`` for a list of pairs.

    Returns:
        ``(K, dK)``, each `P` (``dK`` is zeros unless ``want_grad``).
    """
    total = first.shape[0]
    K, dK = _dispatch(
        tab, _PAIRS, first, second, total, total, max_order, lam, want_grad, normalize, diag, ddiag
    )
    return K, (dK if want_grad else np.zeros(total))
