"""Receptance tables and the moving Green's functions built from them (numpy only).

This module imports numpy and the standard library only: the FMU ships a copy of it and
evaluates its kernels at run time without the solver (model spec section 6).

A table holds the stationary (c = 0) track-ground transfer functions per unit rail point
force, T(kx, Omega), on a uniform grid kx = j dk >= 0, Omega = m dW >= 0 (T is even in kx and
T(kx, -Omega) = conj T(kx, Omega)). For the rail, sleeper and ballast it stores the
difference dT = T - T_rigid from the same track on rigid ground, which has a closed form
(the Sheng algebra with A6 = 0) and carries the high-frequency behaviour (rail on pads on
sleeper masses): the table can end at its band while T_rigid goes on to any frequency. For
the soil surface at offsets y it stores T_soil = (F/q) A6(kx, Omega; y).

From a table, for a load speed c (model spec section 6):

* the moving-frame transfer between points d = x_j - x_i apart,
  H(d, w) = (1/2 pi) int T(kx, w - kx c) exp(i kx d) dkx            (moving_receptance)
* the zero-order-hold discrete responses: r[l] = displacement at the end of step n + l per
  unit force held during step n,
  r[l] = (1/2 pi) int H(d, w) Z(w) exp(i w (l + 1) dt) dw,  Z(w) = (1 - exp(-i w dt)) / (i w)
  (zoh_kernels), and the fixed observer's kernel along the wheel path (observer_kernels).

Table axes: nodes uniform in the mapped coordinates u(kx) = kx/dk + a_k asinh(kx/k_s) and
v(Omega) = Omega/dW + a_w asinh(Omega/W_s): uniform far out, logarithmically dense near 0,
where T has structure on ever smaller scales (the soil's ridges Omega = c kx meet at the
origin, and a Biot soil passes from drained to undrained across Omega ~ c_v kx^2).
Interpolation: Catmull-Rom cubic in (u, v), with mirrored ghost nodes (the maps are odd; T
even in kx, conjugate in Omega); dT and T_soil are tapered to zero over the last 15 % of each
axis (outside the validity envelope the table was sized for).
"""

from __future__ import annotations

import json
import math

import numpy as np

FORMAT = "poro-model receptance table"
FORMAT_VERSION = 1
TRACK_QUANTITIES = ("rail", "sleeper", "ballast")
TAPER = 0.15

__all__ = ["FORMAT", "FORMAT_VERSION", "TableFormatError", "sheng_transfer", "track_springs",
           "ReceptanceTable", "load_table", "moving_receptance", "zoh_kernels", "observer_kernels"]


class TableFormatError(ValueError):
    """The file is not a receptance table of a supported format version."""


# ----------------------------------------------------------------------------------------
# track algebra (shared with poro_model.track)
# ----------------------------------------------------------------------------------------
def track_springs(track: dict, omega):
    """Complex pad and ballast stiffness [N/m2] at Omega under the track's damping law.

    'hysteretic': k (1 + i eta sgn Omega) (the seed's, not causal);
    'viscous': k (1 + i eta Omega / Omega_ref), Omega_ref = 2 pi damping_frequency (causal,
    the same loss at the reference frequency).
    """
    omega = np.asarray(omega, float)
    if track.get("damping", "hysteretic") == "viscous":
        f = omega / (2 * math.pi * track["damping_frequency"])
    else:
        f = np.sign(omega)
    kp = track["pad_stiffness"] * (1 + 1j * track["pad_loss"] * f)
    kb = track["ballast_stiffness"] * (1 + 1j * track["ballast_loss"] * f)
    return kp, kb


def sheng_transfer(track: dict, kx, omega, a6):
    """Track per unit rail load at (kx, Omega) given the ground's line flexibility A6.

    Our signs (down positive), seed eqs. (19)-(27) with the leading minus of eq. (27) removed:
    F = -kP A4 / [A1 A4^2 A6 + (1 - A5 A6)(A1 A3 + kP^2)], w_B = A6 F,
    w_S = (1 - A5 A6) F / A4, w_R = -(A3 w_S + A4 w_B) / kP. Returns a dict of arrays
    'force', 'rail', 'sleeper', 'ballast'.
    """
    kx = np.asarray(kx, float)
    omega = np.asarray(omega, float)
    kp, kb = track_springs(track, omega)
    w2 = omega ** 2
    EI = track["E"] * track["I"]
    A1 = EI * kx ** 4 - track["rail_mass"] * w2 + kp                      # seed A1
    A3 = track["sleeper_mass"] * w2 + track["ballast_mass"] * w2 / 3.0 - kp - kb
    A4 = track["ballast_mass"] * w2 / 6.0 + kb
    A5 = track["ballast_mass"] * w2 / 3.0 - kb
    a6 = np.asarray(a6, complex)
    one = 1.0 - A5 * a6
    F = -kp * A4 / (A1 * A4 ** 2 * a6 + one * (A1 * A3 + kp ** 2))       # corrected eq. (27)
    w_b = a6 * F
    w_s = one * F / A4
    w_r = -(A3 * w_s + A4 * w_b) / kp
    return {"force": F, "rail": w_r, "sleeper": w_s, "ballast": w_b}


# ----------------------------------------------------------------------------------------
# table
# ----------------------------------------------------------------------------------------
def _catmull_rom(s):
    s2, s3 = s * s, s * s * s
    return ((-s3 + 2 * s2 - s) / 2, (3 * s3 - 5 * s2 + 2) / 2, (-3 * s3 + 4 * s2 + s) / 2, (s3 - s2) / 2)


def axis_map(x, d, a, s):
    """Mapped coordinate u = x/d + a asinh(x/s) (odd, increasing)."""
    return np.asarray(x, float) / d + a * np.arcsinh(np.asarray(x, float) / s)


def axis_nodes(x_max, d, a, s):
    """Nodes x_j with axis_map(x_j) = j, j = 0..N-1, N - 1 = ceil(axis_map(x_max))."""
    n = int(math.ceil(float(axis_map(x_max, d, a, s)))) + 1
    u = np.arange(n, dtype=float)
    lo, hi = np.zeros(n), np.full(n, max(x_max, d) * 2 + 1.0)
    for _ in range(200):  # bisection: robust for any (d, a, s)
        mid = 0.5 * (lo + hi)
        big = axis_map(mid, d, a, s) > u
        hi = np.where(big, mid, hi)
        lo = np.where(big, lo, mid)
    return 0.5 * (lo + hi)


def _taper(n):
    """1 on the first 85 % of n nodes, raised cosine to 0 at the last node."""
    x = np.arange(n) / max(n - 1, 1)
    w = np.ones(n)
    edge = x > 1 - TAPER
    w[edge] = 0.5 * (1 + np.cos(np.pi * (x[edge] - (1 - TAPER)) / TAPER))
    return w


class ReceptanceTable:
    """A loaded table: meta (dict), kx [rad/m], omega [rad/s] axes, dT and soil arrays."""

    def __init__(self, meta: dict, kx, omega, delta: dict, soil, offsets):
        self.meta = meta
        self.kx = np.asarray(kx, float)
        self.omega = np.asarray(omega, float)
        self.offsets = np.asarray(offsets, float)
        self.track = meta["track"]
        g = meta["grid"]
        self.map_k = (g["dk"], g.get("map_k", [0.0, 1.0])[0], g.get("map_k", [0.0, 1.0])[1])
        self.map_w = (g["domega"], g.get("map_omega", [0.0, 1.0])[0], g.get("map_omega", [0.0, 1.0])[1])
        self.dk = float(g["dk"])
        self.dw = float(g["domega"])
        taper = _taper(self.kx.size)[:, None] * _taper(self.omega.size)[None, :]
        self._pad = {q: self._padded(np.asarray(delta[q]) * taper) for q in TRACK_QUANTITIES}
        self._pad_soil = [self._padded(np.asarray(s) * taper) for s in soil]
        self.delta = {q: np.asarray(delta[q]) for q in TRACK_QUANTITIES}
        self.soil = np.asarray(soil)

    @staticmethod
    def _padded(a):
        """Two ghost nodes on each side: mirrored (even in kx, conj in Omega) low, zeros high."""
        nk, nw = a.shape
        p = np.zeros((nk + 4, nw + 4), complex)
        p[2:-2, 2:-2] = a
        p[1, 2:-2], p[0, 2:-2] = a[1], a[2]
        p[:, 1] = np.conj(p[:, 3])
        p[:, 0] = np.conj(p[:, 4])
        return p

    def _interp(self, pad, kx, omega):
        kx = np.abs(np.asarray(kx, float))
        om = np.asarray(omega, float)
        neg = om < 0
        u = axis_map(kx, *self.map_k)
        v = axis_map(np.abs(om), *self.map_w)
        nk, nw = pad.shape[0] - 4, pad.shape[1] - 4
        inside = (u <= nk - 1) & (v <= nw - 1)
        u = np.where(inside, u, 0.0)
        v = np.where(inside, v, 0.0)
        i = np.minimum(np.floor(u).astype(int), nk - 2)
        j = np.minimum(np.floor(v).astype(int), nw - 2)
        wu = _catmull_rom(u - i)
        wv = _catmull_rom(v - j)
        out = 0
        for p in range(4):
            for q in range(4):
                out = out + (wu[p] * wv[q]) * pad[i + 1 + p, j + 1 + q]
        out = np.where(inside, out, 0.0)
        return np.where(neg, np.conj(out), out)

    def rigid(self, q, kx, omega):
        """T_rigid: the track on rigid ground (closed form) for q in rail, sleeper, ballast."""
        return sheng_transfer(self.track, kx, omega, 0.0)[q]

    def __call__(self, q, kx, omega):
        """T(kx, Omega) of quantity q: 'rail', 'sleeper', 'ballast' or an offset index (int)."""
        if isinstance(q, (int, np.integer)):
            return self._interp(self._pad_soil[int(q)], kx, omega)
        return self.rigid(q, kx, omega) + self._interp(self._pad[q], kx, omega)

    @property
    def kx_max(self):
        return float(self.kx[-1])

    @property
    def omega_max(self):
        return float(self.omega[-1])


def load_table(path) -> ReceptanceTable:
    """Read a table written by poro_model.store.save_table; checks format and version."""
    try:
        z = np.load(path, allow_pickle=False)
    except Exception as exc:  # noqa: BLE001
        raise TableFormatError(f"{path}: not a readable table file ({exc})") from None
    with z:
        if "meta" not in z.files:
            raise TableFormatError(f"{path}: no 'meta' entry: not a {FORMAT}")
        meta = json.loads(str(z["meta"]))
        if meta.get("format") != FORMAT:
            raise TableFormatError(f"{path}: format {meta.get('format')!r} is not {FORMAT!r}")
        if meta.get("format_version") != FORMAT_VERSION:
            raise TableFormatError(f"{path}: format_version {meta.get('format_version')!r} is not "
                                   f"supported (this reader: {FORMAT_VERSION})")
        delta = {q: z["d_" + q] for q in TRACK_QUANTITIES}
        return ReceptanceTable(meta, z["kx"], z["omega"], delta, z["soil"], z["offsets"])


# ----------------------------------------------------------------------------------------
# moving-frame transfer functions
# ----------------------------------------------------------------------------------------
def _rigid_kmax(table, wmax):
    """kx range for T_rigid: 4x the free-rail wavenumber at wmax, and >= the table's."""
    t = table.track
    EI = t["E"] * t["I"]
    k_beam = (max(t["rail_mass"], 1e-9) * wmax ** 2 / EI) ** 0.25
    k_pad = (t["pad_stiffness"] / EI) ** 0.25
    return max(4 * k_beam, 8 * k_pad, table.kx_max)


def _kx_rules(table, speed, wmax, dmax):
    """Trapezoid nodes and weights for the dT part (|kx| <= table range) and T_rigid part."""
    h = min(table.dk / 4, 2 * math.pi / max(8 * dmax, 1e-9))
    n = int(math.ceil(table.kx_max / h))
    kd = h * np.arange(-n, n + 1)          # symmetric nodes: H(d, 0) real, H(d) = H(-d) at c = 0
    kr_max = _rigid_kmax(table, wmax + table.kx_max * speed)
    t = table.track
    EI = t["E"] * t["I"]
    # resolve the damped free-track poles: width ~ eta k / 4 at the beam wavenumber
    hr = min(h, 0.05 * (t["pad_stiffness"] / EI) ** 0.25 * max(t["pad_loss"], 0.05))
    hr = max(hr, kr_max / 40000)
    nr = int(math.ceil(kr_max / hr))
    kr = hr * np.arange(-nr, nr + 1)
    return (kd, np.full(kd.size, h)), (kr, np.full(kr.size, hr))


def _transfer_matrix(table, q, speed, omegas, distances, parts=("delta", "rigid"), window=None,
                     chunk=64):
    """H(d, w) = (1/2 pi) int T(kx, w - kx c) e^{i kx d} dkx for w >= 0: (n_w, n_d) complex."""
    omegas = np.asarray(omegas, float)
    d = np.asarray(distances, float)
    wmax = float(np.max(np.abs(omegas))) if omegas.size else 0.0
    (kd, wd), (kr, wr) = _kx_rules(table, speed, wmax, float(np.max(np.abs(d))) if d.size else 1.0)
    out = np.zeros((omegas.size, d.size), complex)
    Ed = np.exp(1j * np.outer(kd, d)) * wd[:, None]
    Er = np.exp(1j * np.outer(kr, d)) * wr[:, None]
    for s in range(0, omegas.size, chunk):
        w = omegas[s:s + chunk, None]
        acc = 0
        if "delta" in parts:
            Om = w - kd[None, :] * speed
            if isinstance(q, (int, np.integer)):
                vals = table._interp(table._pad_soil[int(q)], kd[None, :], Om)
            else:
                vals = table._interp(table._pad[q], kd[None, :], Om)
            acc = acc + vals @ Ed
        if "rigid" in parts and not isinstance(q, (int, np.integer)):
            Om = w - kr[None, :] * speed
            acc = acc + table.rigid(q, kr[None, :], Om) @ Er
        if window is not None:
            acc = acc * window(omegas[s:s + chunk])[:, None]
        out[s:s + chunk] = acc / (2 * math.pi)
    return out


def moving_receptance(table: ReceptanceTable, speed: float, omegas, distance=0.0, quantity="rail"):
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


def zoh_kernels(table: ReceptanceTable, speed: float, dt: float, distances, n_mem: int,
                quantity="rail", oversample: int = 8, period_factor: float = 2.0,
                keep_static: bool = True):
    """Zero-order-hold responses r[l, d] for l = 0..n_mem-1 (see the module docstring).

    Two frequency grids: a long one (period period_factor * n_mem * dt) for |w| up to
    W_lo = min(oversample pi/dt, 2 pi 800 Hz) with the full T, and, above W_lo/2, a short one
    (0.25 s) for T_rigid only, joined by a raised-cosine crossover; so steps down to 1e-4 s
    see the rail on its pads at high frequency.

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

    H_lo = _transfer_matrix(table, quantity, speed, om, d, window=win_lo)
    r_full = _series(H_lo, om, dt, dw, n_fold)
    info = {"dt": dt, "n_mem": n_mem, "w_lo": w_lo, "w_nyquist_internal": w_nyq}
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
                     xi, n_mem: int, period_factor: float = 8.0):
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
    h = min(table.dk / 4, 0.1)
    k = np.arange(-table.kx_max, table.kx_max + h / 2, h)
    E = np.exp(1j * np.outer(k, xi + speed * dt / 2)) * h
    pad = table._pad_soil[int(offset_index)]
    acc = np.zeros((n_fold, xi.size), complex)
    n = np.rint(om / dw).astype(int)
    for s in range(0, om.size, 64):
        w = om[s:s + 64, None]
        vals = table._interp(pad, k[None, :], w) * _Z(w + k[None, :] * speed, dt)
        A = vals @ E / (4 * math.pi ** 2)           # (nw, n_xi)
        np.add.at(acc, n[s:s + 64] % n_fold, A)
        # negative W: T(k, -W) = conj T(k, W) -> the k-integral at -W, evaluated directly
        wneg = -om[s:s + 64, None]
        pos = (om[s:s + 64] > 0)
        if np.any(pos):
            valsn = np.conj(table._interp(pad, k[None, :], -wneg[pos])) * _Z(wneg[pos] + k[None, :] * speed, dt)
            An = valsn @ E / (4 * math.pi ** 2)
            np.add.at(acc, (-n[s:s + 64][pos]) % n_fold, An)
    g = np.fft.ifft(acc, axis=0) * n_fold * dw
    return g.real[1:n_mem + 1].T.copy()
