"""The direct Fourier sum of the line path at many points: u(x) = sum_j w_j exp(i k_j x).

The line path's kx quadrature ends in a sum over its N nodes k_j (tens of thousands where the
x window is wide: 29,104 nodes for a 1 Hz load on a 60 m window) at M points x (801 samples,
the maxima's zoom points, the convergence check's dense points). Done as exp(i k x) for every
pair, the M N complex exponentials cost more than the G evaluations behind the weights
(80 % of a 1 Hz point's time).

On a uniform run of points x_m = x_0 + m h, m = q R + r (0 <= r < R), the phase factorises,

    exp(i k x_m) = exp(i k (x_0 + q R h)) exp(i k r h),

so sum_j w_j exp(i k_j x_m) = [(A * w) @ B^T]_{q r} with the phase tables A (Q x N,
A_qj = exp(i k_j (x_0 + q R h))) and B (R x N, B_rj = exp(i k_j r h)): (Q + R) N
exponentials instead of M N (Q ~ R ~ sqrt(M)) and the M N multiply-adds in one BLAS matrix
product. Each phase is a product of two correctly rounded exponentials, so the sum agrees
with the pairwise one to round-off, provided the points are x_0 + m h: a run is used only
where every point lies within UNIFORM_RTOL (|x_0| + M |h|) of that grid (a phase error
below k_max x 1e-12 x the window, ~1e-8 rad at most). Other points, and runs shorter than
MIN_RUN, are summed pairwise.

Where the nodes, too, come in uniform runs k_q = k_0 + q dk (the line path's smooth kx range:
node j of each of a coarse panel's m equal sub-panels; :class:`NodeRun`), the sum over a run
at uniform points is a chirp z-transform, sum_q c_q W^(q p) with W = exp(i dk h), done by
Bluestein's convolution (q p = (q^2 + p^2 - (p - q)^2) / 2) with FFTs of length ~ Q + M:
O((Q + M) log(Q + M)) instead of O(Q M) (the phases exp(i theta n^2 / 2) from the exact
integers n^2, so their error stays ~ eps x theta n^2). At a few scattered points the run is
summed by the running powers of exp(i dk x) instead.

References
----------
L. I. Bluestein (1970), A linear filtering approach to the computation of discrete Fourier
transform, IEEE Transactions on Audio and Electroacoustics 18(4), 451-455.
L. R. Rabiner, R. W. Schafer, C. M. Rader (1969), The chirp z-transform algorithm, IEEE
Transactions on Audio and Electroacoustics 17(2), 86-92.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: shortest uniform run of points summed by the factorised phases (shorter: pairwise)
MIN_RUN = 16
#: a run is uniform when its steps differ by at most this fraction of the step
UNIFORM_RTOL = 1e-12
#: nodes per block (bounds the phase tables' memory: (Q + R) x block complex values)
NODE_BLOCK = 1 << 16
#: shortest uniform run of nodes summed by the chirp z-transform (shorter: with the others)
MIN_NODE_RUN = 64


@dataclass(frozen=True)
class NodeRun:
    """Uniform runs of nodes k0[j] + q dk (q < Q), at indices idx[j, q] of the node array."""
    idx: np.ndarray   # (J, Q) int
    k0: np.ndarray    # (J,) [rad/m]
    dk: float         # [rad/m]


def direct_sum(nodes, weights, x, runs=()) -> np.ndarray:
    """sum_j weights[:, j] exp(i nodes_j x) at every x, shape (n_out, len(x)).

    Parameters
    ----------
    nodes : (N,) array
        Wavenumbers k_j [rad/m].
    weights : (n_out, N) complex array
        Quadrature weights times integrands.
    x : array_like
        Points [m] (any order; uniform runs are found and summed by factorised phases).
    runs : sequence of NodeRun
        Uniform runs among the nodes: summed at uniform runs of x by the chirp z-transform.
    """
    k = np.asarray(nodes, float)
    w = np.atleast_2d(np.asarray(weights, complex))
    xs = np.atleast_1d(np.asarray(x, float))
    out = np.zeros((w.shape[0], xs.size), complex)
    runs = [r for r in runs if r.idx.shape[1] >= MIN_NODE_RUN]
    rest = np.ones(k.size, bool)
    for r in runs:
        rest[r.idx] = False
    k_rest, w_rest = (k[rest], w[:, rest]) if runs else (k, w)
    loose = []
    for start, stop in _uniform_runs(xs):
        m = stop - start
        h = (xs[stop - 1] - xs[start]) / max(m - 1, 1)
        grid = xs[start] + h * np.arange(m)
        span = abs(xs[start]) + m * abs(h)
        if m >= MIN_RUN and np.max(np.abs(xs[start:stop] - grid)) <= UNIFORM_RTOL * span:
            out[:, start:stop] = _run_sum(k_rest, w_rest, xs[start], h, m)
            for r in runs:
                out[:, start:stop] += _chirp_sum(w[:, r.idx], r.k0, r.dk, xs[start], h, m)
        else:
            loose.extend(range(start, stop))
    if loose:
        idx = np.array(loose)
        out[:, idx] = _pairwise(k_rest, w_rest, xs[idx])
        for r in runs:
            out[:, idx] += _powers_sum(w[:, r.idx], r.k0, r.dk, xs[idx])
    return out


def _uniform_runs(xs) -> list[tuple[int, int]]:
    """[start, stop) index ranges of maximal runs with a constant step (to UNIFORM_RTOL)."""
    n = xs.size
    if n < 3:
        return [(0, n)] if n else []
    d = np.diff(xs)
    same = np.abs(d[1:] - d[:-1]) <= UNIFORM_RTOL * np.maximum(np.abs(d[1:]), np.abs(d[:-1]))
    same &= d[1:] != 0
    runs, start = [], 0
    for i in np.flatnonzero(~same) + 1:      # a step change at point i: a run ends at i
        runs.append((start, int(i) + 1))
        start = int(i) + 1
        if start >= n:
            break
    if start < n:
        runs.append((start, n))
    return runs


def _run_sum(k, w, x0: float, h: float, m: int) -> np.ndarray:
    """The sum at x0 + j h, j < m, by the phase tables A (Q x N) and B (R x N), Q R >= m."""
    R = max(1, int(math.ceil(math.sqrt(m))))
    Q = -(-m // R)
    xq = x0 + h * R * np.arange(Q)
    xr = h * np.arange(R)
    out = np.zeros((w.shape[0], Q * R), complex)
    for s in range(0, k.size, NODE_BLOCK):
        kb = k[s:s + NODE_BLOCK]
        A = _cis(np.outer(xq, kb))                   # (Q, n)
        B = _cis(np.outer(kb, xr))                   # (n, R)
        for o in range(w.shape[0]):
            out[o] += ((A * w[o, s:s + NODE_BLOCK]) @ B).ravel()
    return out[:, :m]


def _chirp_sum(c, k0, dk: float, x0: float, h: float, m: int) -> np.ndarray:
    """sum_j sum_q c[:, j, q] exp(i (k0_j + q dk)(x0 + p h)) for p < m (Bluestein).

    = sum_j exp(i k0_j x_p) W^(p^2/2) sum_q [c_q exp(i q dk x0) W^(q^2/2)] W^(-(p-q)^2/2),
    W = exp(i dk h): a linear convolution in q, by FFTs of length >= Q + m - 1."""
    Q = c.shape[-1]
    q = np.arange(Q, dtype=float)
    p = np.arange(m, dtype=float)
    half_theta = 0.5 * dk * h
    a = c * _cis(dk * x0 * q + half_theta * (q * q))                  # (n_out, J, Q)
    n = np.arange(-(Q - 1), m, dtype=float)
    sfft = fft_module()
    L = sfft.next_fast_len(Q + m - 1)
    v = np.zeros(L, complex)
    v[np.arange(-(Q - 1), m) % L] = _cis(-half_theta * (n * n))
    conv = sfft.ifft(sfft.fft(a, L, axis=-1) * sfft.fft(v), axis=-1)[..., :m]   # (n_out, J, m)
    xp = x0 + h * p
    phase = _cis(np.outer(k0, xp) + half_theta * (p * p)[None, :])    # (J, m)
    return np.einsum("ojm,jm->om", conv, phase)


def fft_module():
    """scipy.fft, imported at the first chirp sum: its import takes ~0.2 s (scipy's array-API
    layer), which a receptance table or A6 (no kx sum) need not pay. A sweep imports it before
    it forks its workers (they inherit it)."""
    import scipy.fft

    return scipy.fft


def _powers_sum(c, k0, dk: float, xs) -> np.ndarray:
    """sum_j exp(i k0_j x) sum_q c[:, j, q] z^q, z = exp(i dk x), at any few points x: the
    powers by a running product (Q complex products a point instead of Q exponentials; the
    product of unit numbers drifts by ~ Q eps, 1e-11 at Q = 1e5)."""
    Q = c.shape[-1]
    out = np.zeros((c.shape[0], xs.size), complex)
    step = max(1, int(2e6 // max(Q, 1)))
    for s in range(0, xs.size, step):
        x = xs[s:s + step]
        zq = np.empty((Q, x.size), complex)
        zq[0] = 1.0
        if Q > 1:
            zq[1:] = _cis(dk * x)[None, :]
            np.cumprod(zq, axis=0, out=zq)
        out[:, s:s + step] = np.einsum("ojq,qm,jm->om", c, zq, _cis(np.outer(k0, x)), optimize=True)
    return out


def _pairwise(k, w, xs) -> np.ndarray:
    """The sum point by point (blocks of <= 2e6 phases, 32 MB)."""
    out = np.zeros((w.shape[0], xs.size), complex)
    step = max(1, min(256, int(2e6 // max(k.size, 1))))
    for s in range(0, xs.size, step):
        out[:, s:s + step] = (_cis(np.outer(xs[s:s + step], k)) @ w.T).T
    return out


def _cis(theta) -> np.ndarray:
    """exp(i theta) for real theta as cos + i sin (the same values as np.exp(1j theta), ~2x faster)."""
    out = np.empty(theta.shape, complex)
    np.cos(theta, out=out.real)
    np.sin(theta, out=out.imag)
    return out
