"""Moving-frame receptances and the discrete (zero-order-hold) kernels of the FMU, from a
:class:`~poro_model.receptance.table.ReceptanceTable`.

For a load speed c:

* the moving-frame transfer between points d = x_j - x_i apart,
  H(d, w) = (1/2 pi) int T(kx, w - kx c) exp(i kx d) dkx            (moving_receptance)
* the zero-order-hold discrete responses: r[l] = displacement at the end of step n + l per
  unit force held during step n,
  r[l] = (1/2 pi) int H(d, w) Z(w) exp(i w (l + 1) dt) dw,  Z(w) = (1 - exp(-i w dt)) / (i w)
  (zoh_kernels), and the fixed observer's kernel along the wheel path (observer_kernels).
"""

from __future__ import annotations

import math

import numpy as np

from .greens import MIN_PERIOD
from .table import ReceptanceTable

__all__ = ["moving_receptance", "zoh_kernels", "observer_kernels"]


# ----------------------------------------------------------------------------------------
# moving-frame transfer functions
# ----------------------------------------------------------------------------------------
def _rigid_kmax(table, wmax):
    """kx range for T_rigid: 4x the free-rail wavenumber at wmax, and >= the table's."""
    t = table.track
    k_beam = (max(t.rail_mass, 1e-9) * wmax ** 2 / t.EI) ** 0.25
    k_pad = (t.pad_stiffness / t.EI) ** 0.25
    return max(4 * k_beam, 8 * k_pad, table.kx_max)


def _kx_rules(table, speed, wmax, dmax):
    """Trapezoid nodes and weights for the dT part (|kx| <= table range) and T_rigid part."""
    # dk / 8 on a lightly damped ground: T has sqrt-type cusps at its mode edges (see
    # ReceptanceTable, "The ridges"), where the trapezoid rule converges like h^1.5 (the seed's
    # 4.2 case: 0.9 % at dk / 4, 0.43 % at dk / 8); a damped ground's are resolved at dk / 4
    h = min(table.dk / (8 if table.lightly_damped else 4), 2 * math.pi / max(8 * dmax, 1e-9))
    n = int(math.ceil(table.kx_max / h))
    kd = h * np.arange(-n, n + 1)          # symmetric nodes: H(d, 0) real, H(d) = H(-d) at c = 0
    kr_max = _rigid_kmax(table, wmax + table.kx_max * speed)
    t = table.track
    # resolve the damped free-track poles: width ~ eta k / 4 at the beam wavenumber
    hr = min(h, 0.05 * (t.pad_stiffness / t.EI) ** 0.25 * max(t.pad_loss, 0.05))
    hr = max(hr, kr_max / 40000)
    nr = int(math.ceil(kr_max / hr))
    kr = hr * np.arange(-nr, nr + 1)
    return (kd, np.full(kd.size, h)), (kr, np.full(kr.size, hr))


def _crossing_rule(nodes, h, w, speed):
    """Trapezoid nodes shifted per w so that the path's crossing of Omega = 0 is a node.

    With hysteretic (sgn Omega) losses T jumps there (T(kx, 0-) = conj T(kx, 0+)); the
    trapezoid rule then errs by O(h x jump) wherever the jump falls between nodes (the
    wandering of the 10 Hz results with the grid). With a node on the jump carrying the mean
    of the two sides, Re T(kx_c, 0+), the rule is second order again. Returns the shifted
    nodes (n_w, n_k), the shift (n_w,) and the index of the crossing node (n_w,; -1: none).
    """
    if speed <= 0:
        return np.broadcast_to(nodes, (w.size, nodes.size)), np.zeros(w.size), np.full(w.size, -1)
    kc = w / speed
    j = np.rint(kc / h)
    shift = kc - j * h
    idx = (j + (nodes.size - 1) // 2).astype(int)
    idx = np.where((idx >= 0) & (idx < nodes.size), idx, -1)
    return nodes[None, :] + shift[:, None], shift, idx


def _at_crossing(vals, idx, mean_vals):
    """Put the mean of the two one-sided limits on the crossing nodes."""
    rows = np.flatnonzero(idx >= 0)
    vals[rows, idx[rows]] = mean_vals[rows]
    return vals


def _transfer_matrix(table, q, speed, omegas, distances, parts=("delta", "rigid"), window=None,
                     chunk=64):
    """H(d, w) = (1/2 pi) int T(kx, w - kx c) e^{i kx d} dkx for w >= 0: (n_w, n_d) complex.

    dT = (dT - S) + S: the bounded remainder by the trapezoid rule, the logarithmic part S of
    the static singularity in closed form (ReceptanceTable.singular_transfer); both rules put
    a node on the crossing of Omega = 0 (``_crossing_rule``).
    """
    omegas = np.asarray(omegas, float)
    d = np.asarray(distances, float)
    wmax = float(np.max(np.abs(omegas))) if omegas.size else 0.0
    (kd, wd), (kr, wr) = _kx_rules(table, speed, wmax, float(np.max(np.abs(d))) if d.size else 1.0)
    out = np.zeros((omegas.size, d.size), complex)
    Ed = np.exp(1j * np.outer(kd, d)) * wd[:, None]
    Er = np.exp(1j * np.outer(kr, d)) * wr[:, None]
    soil = isinstance(q, (int, np.integer))
    # above w_table every node's |Omega| = |w - kx c| exceeds the table's band (the shifted nodes
    # stay within |kx| <= max|kd| + h), where the interpolated part is zero: only S is left
    w_table = table.omega_max + (float(np.max(np.abs(kd))) + wd[0]) * abs(speed)
    for s in range(0, omegas.size, chunk):
        w = omegas[s:s + chunk]
        acc = 0
        if "delta" in parts and w.min() <= w_table:
            k, sh, idx = _crossing_rule(kd, wd[0], w, speed)
            Om = w[:, None] - k * speed
            vals = table.interp_regular(q, k, Om)
            if np.any(idx >= 0):
                kc = k[np.arange(w.size), np.maximum(idx, 0)]
                vals = _at_crossing(vals, idx, table.interp_regular(q, kc, np.zeros(w.size)).real)
            acc = acc + (vals @ Ed) * np.exp(1j * sh[:, None] * d[None, :])
        f = table.singular_factor(q) if "delta" in parts else 0.0   # the heave quantities carry f S
        if f:
            acc = acc + 2 * math.pi * f * table.singular_transfer(speed, w, d)
        if "rigid" in parts and not soil:
            k, sh, idx = _crossing_rule(kr, wr[0], w, speed)
            Om = w[:, None] - k * speed
            vals = table.rigid(q, k, Om)
            if np.any(idx >= 0):
                kc = k[np.arange(w.size), np.maximum(idx, 0)]
                vals = _at_crossing(vals, idx, table.rigid(q, kc, np.full(w.size, 1e-300)).real)
            acc = acc + (vals @ Er) * np.exp(1j * sh[:, None] * d[None, :])
        if window is not None:
            acc = acc * window(omegas[s:s + chunk])[:, None]
        out[s:s + chunk] = acc / (2 * math.pi)
    return out


def moving_receptance(table: ReceptanceTable, speed: float, omegas, distance=0.0, quantity="rail") -> np.ndarray:
    """Moving-frame receptance H(d, w) [m/N]: displacement at d = x_j - x_i ahead (d > 0) of
    a unit harmonic rail force moving at ``speed`` [m/s], at frequencies ``omegas`` [rad/s]
    (any sign). ``quantity``: 'rail', 'sleeper', 'ballast' or a soil offset index."""
    om = np.atleast_1d(np.asarray(omegas, float))
    d = np.atleast_1d(np.asarray(distance, float))
    H = _transfer_matrix(table, quantity, speed, np.abs(om), d)
    H = np.where((om < 0)[:, None], np.conj(H), H)
    return H if np.ndim(distance) else H[:, 0]


# ----------------------------------------------------------------------------------------
# discrete (zero-order-hold) responses
# ----------------------------------------------------------------------------------------
def _Z(w, dt):
    """(1 - exp(-i w dt)) / (i w), the spectrum of a unit pulse of length dt (Z(0) = dt)."""
    w = np.asarray(w, float)
    x = w * dt
    small = np.abs(x) < 1e-4
    ws = np.where(small, 1.0, w)
    return np.where(small, dt * (1 - 0.5j * x - x * x / 6), (1 - np.exp(-1j * ws * dt)) / (1j * ws))


def _series(H_pos, omegas, dt, dw, n_fold):
    """r[m] = (dw / 2 pi) sum_n H_n Z_n e^{i w_n m dt} over +-omegas (H(-w) = conj H(w)),
    folded onto an n_fold-point DFT (exact at t = m dt): returns (n_fold, n_d) real."""
    Zw = _Z(omegas, dt)[:, None]
    c_pos = H_pos * Zw
    n = np.rint(omegas / dw).astype(int)
    N = n_fold
    acc = np.zeros((N, H_pos.shape[1]), complex)
    np.add.at(acc, n % N, c_pos)
    neg = n > 0
    np.add.at(acc, (-n[neg]) % N, np.conj(c_pos[neg]))
    r = np.fft.ifft(acc, axis=0) * N * dw / (2 * math.pi)
    return r.real


def _on_period(r, n_fold):
    """The rows of a folded series r (period r.shape[0] steps; row m is t = m dt, the upper
    half negative t) on a longer period of n_fold steps: zeros at the times it does not hold."""
    n = r.shape[0]
    out = np.zeros((n_fold,) + r.shape[1:])
    out[:n // 2 + 1] = r[:n // 2 + 1]
    out[n_fold - (n - n // 2 - 1):] = r[n // 2 + 1:]
    return out


def zoh_kernels(table: ReceptanceTable, speed: float, dt: float, distances, n_mem: int,
                quantity="rail", oversample: int = 8, period_factor: float = 2.0,
                keep_static: bool = True, min_period: float = MIN_PERIOD) -> tuple[np.ndarray, dict]:
    """Zero-order-hold responses r[l, d] for l = 0..n_mem-1 (see the module docstring).

    Frequency grids: a long one (period P = period_factor * n_mem * dt) for |w| up to
    W_lo = min(oversample pi/dt, 2 pi 800 Hz) with T_rigid, the same band with the ground's
    part dT = T - T_rigid on a grid of period max(P, ``min_period``) [s] (see below; a rigid
    ground has dT = 0 and no such grid), and, above W_lo/2, a short one (0.25 s) for T_rigid
    only, joined by a raised-cosine crossover; so steps down to 1e-4 s see the rail on its
    pads at high frequency.

    The period of dT: a hysteretic ground loss (sgn Omega) gives dT a precursor with slow 1/t
    tails, which alias over the period P (the response at t and t + P are summed): on the
    default case (Biot layer, loss 0.03, 25 m/s, 4 wheels, 1 ms) the ballast kernel at P = 0.6 s
    differs by 2.7 % of its largest value from the one at P = 40 s, at 4 s by 0.10 %, at the
    floor MIN_PERIOD = 10 s by 0.058 % (rail 0.21 %, 0.008 %, 0.004 %). T_rigid (the closed form
    with the track's own loss law) keeps the period P: its kx rule is the costly one. dT is
    evaluated only where the path w - kx c meets the table's band (elsewhere it is the closed-
    form S alone), so the longer grid costs little (make_kernels of that case, one process:
    2 s memory 17.4 s against 17.6 s with dT on 2x the memory, 0.3 s memory 6.9 s against 5.2 s).

    Causality: hysteretic (sgn Omega) losses make the response start before the force. Its
    energy share is small, but its integral is not (about 20 % of the static deflection for
    the seed track at 20 m/s): the 1/t-like tails of a loss that jumps at Omega = 0. The part
    before t = 0 is folded into the first tap (the response cannot precede the step in a
    time-stepping host), and reported. The causal 'viscous' track law has none of it.
    With keep_static, the memory truncation is corrected so that sum_l r[l] = H(d, 0), the
    static moving-load deflection (the residual is spread over the last tenth of the taps).

    Returns (r, info): r (n_mem, n_d) [m/N]; info with 'precursor' (energy of the response
    before t = 0 relative to the total, per d), 'precursor_static_share' (its integral
    relative to H(d, 0)), 'static', 'residual' (memory truncation), 'hf_tail'.
    """
    d = np.atleast_1d(np.asarray(distances, float))
    w_nyq = oversample * math.pi / dt
    w_lo = min(w_nyq, 2 * math.pi * 800.0)
    T_lo = period_factor * n_mem * dt
    n_fold = int(round(T_lo / dt))
    dw = 2 * math.pi / (n_fold * dt)
    om = np.arange(0, w_lo + dw / 2, dw)
    hf = w_nyq > w_lo * (1 + 1e-9)

    def win_lo(w):
        if not hf:
            return np.ones_like(w)
        x = np.clip((w - 0.5 * w_lo) / (0.5 * w_lo), 0, 1)
        return 0.5 * (1 + np.cos(np.pi * x))

    T_g = max(T_lo, float(min_period))
    if table.rigid_ground or round(T_g / dt) <= n_fold:
        r_full = _series(_transfer_matrix(table, quantity, speed, om, d, window=win_lo), om, dt, dw, n_fold)
    else:                    # T_rigid on the period T_lo, dT on T_g (see above): one time axis
        r_full = _on_period(_series(_transfer_matrix(table, quantity, speed, om, d, parts=("rigid",),
                                                     window=win_lo), om, dt, dw, n_fold), int(round(T_g / dt)))
        n_fold = int(round(T_g / dt))
        dw = 2 * math.pi / (n_fold * dt)
        om = np.arange(0, w_lo + dw / 2, dw)
        r_full += _series(_transfer_matrix(table, quantity, speed, om, d, parts=("delta",), window=win_lo),
                          om, dt, dw, n_fold)
    info = {"dt": dt, "n_mem": n_mem, "w_lo": w_lo, "w_nyquist_internal": w_nyq, "period": n_fold * dt}
    if hf and not isinstance(quantity, (int, np.integer)):
        n_hf = int(round(0.25 / dt))
        dwh = 2 * math.pi / (n_hf * dt)
        omh = np.arange(np.floor(0.5 * w_lo / dwh) * dwh, w_nyq + dwh / 2, dwh)
        omh = omh[omh > 0]
        H_hf = _transfer_matrix(table, quantity, speed, omh, d, parts=("rigid",),
                                window=lambda w: 1 - win_lo(w))
        r_hf = _series(H_hf, omh, dt, dwh, n_hf)
        half = n_hf // 2
        info["hf_tail"] = float(np.max(np.abs(r_hf[half - 10:half])) / max(np.max(np.abs(r_hf)), 1e-300))
        r_full[:min(half, n_fold)] += r_hf[:min(half, n_fold)]
        r_full[-(half - 1):] += r_hf[-(half - 1):] if half > 1 else 0
    # r at the end of step l is the value at t = (l + 1) dt -> index l + 1
    r = r_full[1:n_mem + 1].copy()
    pre = np.concatenate([r_full[n_fold // 2 + 1:], r_full[:1]])   # t <= 0 (before the pulse acts)
    info["precursor"] = (np.sum(pre ** 2, axis=0) / np.maximum(np.sum(r_full ** 2, axis=0), 1e-300)).tolist()
    static = _transfer_matrix(table, quantity, speed, np.array([0.0]), d)[0].real
    info["static"] = static.tolist()
    scale = np.where(static != 0, np.abs(static), 1.0)
    info["precursor_static_share"] = (pre.sum(axis=0) / scale).tolist()
    r[0] += pre.sum(axis=0)
    resid = static - r.sum(axis=0)
    info["residual"] = (resid / scale).tolist()
    if keep_static:
        m = max(1, n_mem // 10)
        w = np.zeros(n_mem)
        w[-m:] = np.hanning(2 * m + 2)[1:m + 1][::-1] if m > 1 else 1.0
        r += resid[None, :] * (w / w.sum())[:, None]
    return r, info


def observer_kernels(table: ReceptanceTable, speed: float, dt: float, offset_index: int,
                     xi, n_mem: int, period_factor: float = 8.0) -> np.ndarray:
    """Fixed-observer kernel soil[k, l]: soil displacement at the observer (offset y of
    the table's ``offset_index``) at the end of step n + l per unit force held during step n
    by a wheel whose mid-step position is x_obs - xi[k] (the wheel moves at ``speed`` during
    the step; included exactly):

        soil[k, l] = (1/4 pi^2) int dW e^{i W (l+1) dt} int dk T_soil(k, W) e^{i k (xi_k + c dt/2)} Z(W + k c).

    The frequency grid's period is period_factor x the memory: the soil's slow consolidation
    (drained/undrained transition at Omega ~ c_v kx^2) gives long tails, whose wrap-around
    put ~7 % errors on the passage peak with a period of 2x the memory and ~1 % with 8x.

    Returns (n_xi, n_mem) [m/N].
    """
    xi = np.asarray(xi, float)
    T = period_factor * n_mem * dt
    n_fold = int(round(T / dt))
    dw = 2 * math.pi / (n_fold * dt)
    wmax = min(table.omega_max, math.pi / dt * 8)
    om = np.arange(0, wmax + dw / 2, dw)
    # kx step dk/8: the soil rows rebuilt across the ground's edges (u_g rho) vary within a
    # table cell; at dk/4 this rule missed the Green's function's soil by ~0.8-1 % (dk/8: 0.3 %,
    # dk/16: 0.23 %, at a constant speed on the default ground)
    h = min(table.dk / 8, 0.1)
    k = np.arange(-table.kx_max, table.kx_max + h / 2, h)
    E = np.exp(1j * np.outer(k, xi + speed * dt / 2)) * h
    q = int(offset_index)
    acc = np.zeros((n_fold, xi.size), complex)
    n = np.rint(om / dw).astype(int)
    for s in range(0, om.size, 64):
        w = om[s:s + 64, None]
        vals = table.interp(q, k[None, :], w) * _Z(w + k[None, :] * speed, dt)
        A = vals @ E / (4 * math.pi ** 2)           # (nw, n_xi)
        np.add.at(acc, n[s:s + 64] % n_fold, A)
        # negative W: T(k, -W) = conj T(k, W) -> the k-integral at -W, evaluated directly
        wneg = -om[s:s + 64, None]
        pos = (om[s:s + 64] > 0)
        if np.any(pos):
            valsn = np.conj(table.interp(q, k[None, :], -wneg[pos])) * _Z(wneg[pos] + k[None, :] * speed, dt)
            An = valsn @ E / (4 * math.pi ** 2)
            np.add.at(acc, (-n[s:s + 64][pos]) % n_fold, An)
    g = np.fft.ifft(acc, axis=0) * n_fold * dw
    return g.real[1:n_mem + 1].T.copy()
