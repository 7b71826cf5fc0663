"""Surface flexibility of a layered ground by reflection matrices (the fast modal path).

The same exact plane-wave (modal) solution as ``stiffness._layer_modal`` / ``_assemble``,
organised for the one number the transforms need, G = u_z(0) / q, instead of the full layer
stiffness matrices:

* In a layer the state is d = Dd a + Du E b, s = Sd a + Su E b at the top and
  d = Dd E a + Du b, s = Sd E a + Su b at the bottom (a: down-going amplitudes referred to
  the top, b: up-going ones referred to the bottom, E: the decaying factors exp(-nu h) with
  the confluent (P, S*) divided difference; ``stiffness._modal_columns``). The up-going
  family is the z-reflection of the down-going one, Du = F Dd, Su = -F Sd, F = diag(1, -1, -1).
* The medium below the layer acts on its bottom face by f = Z d (Z its impedance; the
  half-space's Z = -Sd Dd^-1), so on an active interface dof s_bot + Z d_bot = 0, and on an
  inactive one (w_z of a Biot layer against an elastic medium or a rigid base) d_bot = 0.
  With P = diag(mask), Q = P Z P + I - P:  (Q Du + P Su) b = -(Q Dd + P Sd) E a, so
  b = R a and X = E R = -E (Q F Dd - P F Sd)^-1 (Q Dd + P Sd) E.
* Then d_top = (Dd + F Dd X) a =: Dt a, s_top = (Sd - F Sd X) a =: St a; the layer with
  everything below has the impedance Z_top = -St Dt^-1 (f_top = -s_top), the recursion's next
  Z. At the surface, f_top = (0, 1, 0) (w_z free with p = 0 over a Biot layer), so
  G = (Z_top^-1)[1, 1] = -(Dt St^-1)[1, 1]: from the second row of Dt and one column of
  adj(St); but in a Biot layer's drained regime, kr >> |k_slow|, Dt and St inherit the
  near-parallel fast- and slow-P columns and that form loses accuracy as eps (kr/|k_slow|)^2,
  so there G comes from the basis-free stiffness Z_top (``_surface``).

Only decaying exponentials appear (the stability of seed eq. (18)); the matrices inverted are
Q F Dd - P F Sd (singular only where the up-going waves alone satisfy the bottom condition,
an interface wave that damping moves off the real kr axis), Dt (singular where the layer and
everything below resonate with a clamped top: a pole of Z_top, where G stays finite) and
Z_top at the surface (the surface-wave poles of G itself). About half the small-matrix
operations of the stiffness assembly, which forms every layer's full 2n x 2n stiffness.

Every quantity that depends on Omega only (moduli, body wavenumbers, mode ratios, slownesses)
is formed once per row when Omega is constant along the last axis of the input (the
FlexibilityStore's samples: 17 kr points of one panel share Omega), and broadcast along kr.

Valid where the modal basis is (Omega != 0, no Biot medium in its drained regime, no grazing
wave in a layer) and the slow wave decays across each Biot layer (|k_slow| h >= 0.3,
``stiffness.SLOW_LAYER``); ``stiffness.surface_flexibility`` routes the other points to
``_assemble``. Checked against it in tests/test_reflection.py.
"""

from __future__ import annotations

import numpy as np

from .layers import Ground, Rigid
from .materials import BiotMedium
from .stiffness import vertical_wavenumber

__all__ = ["omega_data", "omega_data_block", "omega_rows", "reflection_flexibility"]

_FD = (1.0, -1.0, -1.0)   # F: the z-reflection of (u_r, u_z, w_z)
_ROW_MAX = 2048           # longer rows of one Omega are split into points (cache-sized blocks)


# ---- small dense matrices as nested lists of arrays (None = a zero entry) ---------------
def _mm(a, b):
    """Product of nested-list matrices, skipping None (zero) entries."""
    out = []
    for row in a:
        orow = []
        for j in range(len(b[0])):
            acc = None
            for x, brow in zip(row, b):
                y = brow[j]
                if x is None or y is None:
                    continue
                acc = x * y if acc is None else acc + x * y
            orow.append(acc)
        out.append(orow)
    return out


def _inv(a):
    """Inverse of a dense 2x2 or 3x3 nested-list matrix by cofactors."""
    if len(a) == 2:
        r = 1.0 / (a[0][0] * a[1][1] - a[0][1] * a[1][0])
        return [[a[1][1] * r, -a[0][1] * r], [-a[1][0] * r, a[0][0] * r]]
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = a
    c00 = a11 * a22 - a12 * a21
    c01 = a12 * a20 - a10 * a22
    c02 = a10 * a21 - a11 * a20
    r = 1.0 / (a00 * c00 + a01 * c01 + a02 * c02)
    return [[c00 * r, (a02 * a21 - a01 * a22) * r, (a01 * a12 - a02 * a11) * r],
            [c01 * r, (a00 * a22 - a02 * a20) * r, (a02 * a10 - a00 * a12) * r],
            [c02 * r, (a01 * a20 - a00 * a21) * r, (a00 * a11 - a01 * a10) * r]]


def _e_left(e, m):
    """E m for E = diag(e_P, e_S[, e_sl]) + e_PS at (0, 1)."""
    eP, eS, ePS = e[0], e[1], e[2]
    out = [[eP * x + ePS * y for x, y in zip(m[0], m[1])], [eS * y for y in m[1]]]
    if len(m) == 3:
        out.append([e[3] * y for y in m[2]])
    return out


def _e_right(m, e):
    """m E for E of ``_e_left``."""
    out = []
    for row in m:
        r = [row[0] * e[0], row[0] * e[2] + row[1] * e[1]]
        if len(row) == 3:
            r.append(row[2] * e[3])
        out.append(r)
    return out


# ---- the plane-wave columns ---------------------------------------------------------------
def _omega_data(medium, om):
    """Quantities of a medium that depend on Omega only (om: (1, R), Omega != 0)."""
    w2 = om * om
    lam, mu = medium.moduli(om)
    if isinstance(medium, BiotMedium):
        kf2, ksl2, ks2 = medium.wavenumbers_squared(om)
        rP = medium.mode_ratios(om, kf2)
        rsl = medium.mode_ratios(om, ksl2)
        m, beta = medium.m, medium.beta
        cP = lam + 2 * mu + beta * m * (beta + rP)
        csl = lam + 2 * mu + beta * m * (beta + rsl)
        sP, sS = kf2 / w2, ks2 / w2
        return dict(biot=True, w2=w2, mu=mu, kf2=kf2, ks2=ks2, ksl2=ksl2, sP=sP, sS=sS,
                    ids=1.0 / (sP - sS), w2ds=w2 * (sP - sS), cPkf2=cP * kf2, cPsP=cP * sP, rP=rP,
                    rS=medium.shear_ratio(om),
                    rsl=rsl, cslksl2=csl * ksl2, s20=-m * kf2 * (beta + rP),
                    s21=m * sP * (beta + rP), s22=-m * ksl2 * (beta + rsl))
    sP = medium.rho / (lam + 2 * mu)
    sS = medium.rho / mu
    cP = lam + 2 * mu
    return dict(biot=False, w2=w2, mu=mu, kf2=w2 * sP, ks2=w2 * sS, sP=sP, sS=sS, ids=1.0 / (sP - sS),
                w2ds=w2 * (sP - sS), cPkf2=cP * w2 * sP, cPsP=cP * sP)


def _columns(od, om, k, k2):
    """Down-going displacement and traction columns Dd, Sd (nested lists of (m, R) arrays)
    and the vertical wavenumbers (nu_P, nu_S[, nu_slow]) and nu_S - nu_P.

    The entries of ``stiffness._modal_columns`` (fast P, confluent S*, slow P), with the
    Omega-only factors from ``_omega_data``.
    """
    ik = 1j * k
    mu, sP, sS = od["mu"], od["sP"], od["sS"]
    nuP = vertical_wavenumber(k2, od["kf2"], om)
    nuS = vertical_wavenumber(k2, od["ks2"], om)
    sum_nu = nuS + nuP
    dnu = od["w2ds"] / sum_nu                         # nu_S - nu_P = Omega^2 (sP - sS) / (nu_S + nu_P)
    t = sum_nu * od["ids"]                            # (nu_S + nu_P) / (sP - sS)
    iP, iS = 1.0 / (nuP + k), 1.0 / (nuS + k)
    two_mu_k = 2 * mu * k
    Dd = [[ik, -1j * sS * t * iS], [-nuP, -sP * t * iP]]
    Sd = [[-1j * two_mu_k * nuP, -1j * mu * t * (2 * k * sP * iP - sS)],
          [two_mu_k * k - od["cPkf2"], (od["cPsP"] - two_mu_k * sS * iS) * t]]
    nus = [nuP, nuS]
    if od["biot"]:
        rP, rS, rsl = od["rP"], od["rS"], od["rsl"]
        nusl = vertical_wavenumber(k2, od["ksl2"], om)
        Dd[0].append(ik)
        Dd[1].append(-nusl)
        Dd.append([-nuP * rP, (nuP * (rP - rS) - od["w2"] * sP * rS * iP) / dnu, -nusl * rsl])
        Sd[0].append(-1j * two_mu_k * nusl)
        Sd[1].append(two_mu_k * k - od["cslksl2"])
        Sd.append([od["s20"], od["s21"] * t, od["s22"]])
        nus.append(nusl)
    return Dd, Sd, nus, dnu


def _decay(nus, dnu, h):
    """(e_P, e_S, e_PS[, e_sl]): exp(-nu h) and the divided difference (e_S - e_P)/(nu_S - nu_P)
    (as ``stiffness._phi_dd``, by expm1 where dnu h is small: |Re| + |Im| < 0.5 here)."""
    eP, eS = np.exp(-nus[0] * h), np.exp(-nus[1] * h)
    ePS = (eS - eP) / dnu
    x = -dnu * h
    small = np.abs(x.real) + np.abs(x.imag) < 0.5    # |x| < 0.5 up to sqrt 2, without the modulus
    if small.any():                  # only there the expm1 form (no cancellation)
        xs = x[small]
        phi = np.where(xs == 0, 1.0, np.expm1(xs) / np.where(xs == 0, 1.0, xs))
        ePS[small] = -h * np.broadcast_to(eP, small.shape)[small] * phi
    out = [eP, eS, ePS]
    if len(nus) == 3:
        out.append(np.exp(-nus[2] * h))
    return out


# ---- the recursion ------------------------------------------------------------------------
def _through_layer(Dd, Sd, e, Z, mask, top=False):
    """(Dt, St, Y) of a layer given the impedance Z below (None: rigid) and the interface's
    active dofs ``mask`` (tuple of bool, length n).

    The signs of F = diag(1, -1, -1) are applied as additions and subtractions, and the
    minus of X as Y = -X: Dt = Dd - F Dd Y, St = Sd + F Sd Y. ``top``: only the row of Dt
    that G needs (u_z, row 1) is formed, the others are None (``_dt_rows`` forms them)."""
    n = len(Dd)
    A1, A2 = [], []                           # Q F Dd - P F Sd and Q Dd + P Sd, row by row
    for i in range(n):
        if not mask[i]:                       # d_bot[i] = 0
            A1.append(Dd[i] if i == 0 else [-x for x in Dd[i]])
            A2.append(Dd[i])
            continue
        r1 = [-x for x in Sd[i]] if i == 0 else list(Sd[i])
        r2 = list(Sd[i])
        for j in range(n):
            if mask[j] and Z[i][j] is not None:
                p = [Z[i][j] * y for y in Dd[j]]
                r1 = [x + q for x, q in zip(r1, p)] if j == 0 else [x - q for x, q in zip(r1, p)]
                r2 = [x + q for x, q in zip(r2, p)]
        A1.append(r1)
        A2.append(r2)
    Y = _e_left(e, _mm(_inv(A1), _e_right(A2, e)))
    SY = _mm(Sd, Y)
    rows = _dt_rows(Dd, Y, (1,) if top else range(n))
    Dt = [rows.get(i) for i in range(n)]
    St = [[x + y for x, y in zip(Sd[0], SY[0])]] + [[x - y for x, y in zip(Sd[i], SY[i])] for i in range(1, n)]
    return Dt, St, Y


def _dt_rows(Dd, Y, rows):
    """The rows ``rows`` of Dt = Dd - F Dd Y, as {row: entries}."""
    DY = _mm([Dd[i] for i in rows], Y)
    return {i: [x - y if i == 0 else x + y for x, y in zip(Dd[i], DY[r])] for r, i in enumerate(rows)}


def _inv11(a):
    """The (1, 1) entry of the inverse of a dense 2x2 or 3x3 nested-list matrix."""
    if len(a) == 2:
        return a[0][0] / (a[0][0] * a[1][1] - a[0][1] * a[1][0])
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = a
    c11 = a00 * a22 - a02 * a20
    det = a10 * (a02 * a21 - a01 * a22) + a11 * c11 + a12 * (a01 * a20 - a00 * a21)
    return c11 / det


#: G from Dt and St directly where kr^2 <= _DIRECT_TOP |k_slow|^2 in a Biot top layer
_DIRECT_TOP = 1e3


def _surface(Dt, St, kr, od, Dd, Y):
    """G = (Z_top^-1)[1, 1] = -(Dt St^-1)[1, 1] at the surface (f_top = -s_top = e_1).

    From the second row of Dt and the second column of adj(St) (a few products), except in a
    Biot top layer's drained regime, where the fast- and slow-P columns of Dt and St are
    nearly parallel and that form loses accuracy as eps (kr / |k_slow|)^2 (measured
    1.3e-16 (kr / |k_slow|)^2): rows (points of one Omega) with kr^2 > _DIRECT_TOP |k_slow|^2
    (error > ~1e-13) take the inverse of the basis-free stiffness Z_top = -St Dt^-1 instead.
    Dt may hold row 1 only (``_through_layer(top=True)``); the other rows are formed there
    from Dd and Y.
    """
    g = _g_direct(Dt, St)
    if od["biot"]:
        rows = np.flatnonzero(np.any(np.abs(kr * kr) > _DIRECT_TOP * np.abs(od["ksl2"]), axis=0))
        if rows.size:
            def sub(M):
                return [[x[..., rows] for x in row] for row in M]
            full = _dt_rows(sub(Dd), sub(Y), range(len(Dd)))
            g[..., rows] = -_inv11(_mm(sub(St), _inv([full[i] for i in range(len(Dd))])))
    return g


def _g_direct(Dt, St):
    """-(Dt St^-1)[1, 1] from the second column of adj(St)."""
    a = St
    if len(a) == 2:
        return -(a[0][0] * Dt[1][1] - a[0][1] * Dt[1][0]) / (a[0][0] * a[1][1] - a[0][1] * a[1][0])
    c0 = a[0][2] * a[2][1] - a[0][1] * a[2][2]
    c1 = a[0][0] * a[2][2] - a[0][2] * a[2][0]
    c2 = a[0][1] * a[2][0] - a[0][0] * a[2][1]
    det = a[1][0] * c0 + a[1][1] * c1 + a[1][2] * c2
    return -(Dt[1][0] * c0 + Dt[1][1] * c1 + Dt[1][2] * c2) / det


def _biot(medium) -> bool:
    return isinstance(medium, BiotMedium)


def omega_data(ground: Ground, om) -> list:
    """The Omega-only quantities (``_omega_data``) of every layer, then of the base (none for
    a rigid one), at om (1, R) [rad/s]. Formed once per distinct Omega (the line path's rows
    are panels, several of one kx line and one Omega) and spread to the rows."""
    media = [lay.medium for lay in ground.layers]
    if not isinstance(ground.base, Rigid):
        media.append(ground.base)
    om = np.asarray(om, float)
    u, inv = np.unique(om, return_inverse=True)
    if u.size > 0.7 * om.size:
        return [_omega_data(med, om) for med in media]
    inv = inv.reshape(om.shape)
    return [{key: v.reshape(-1)[inv] if isinstance(v, np.ndarray) and v.ndim == 2 else v
             for key, v in _omega_data(med, u[None, :]).items()} for med in media]


def omega_data_block(ods, sl) -> list:
    """The entries of ``omega_data`` for the rows ``sl`` (a slice of the last axis)."""
    return [{key: v[..., sl] if isinstance(v, np.ndarray) and v.ndim == 2 else v for key, v in od.items()}
            for od in ods]


def reflection_flexibility(ground: Ground, kr, om, ods=None) -> np.ndarray:
    """G(kr, Omega) [m/Pa] on a block kr (m, R) [rad/m], om (1, R) [rad/s] (Omega != 0 and
    the modal basis valid at every point; see the module docstring). Returns (m, R) complex.
    ``ods``: ``omega_data(ground, om)`` if already at hand.

    Omega varies along the last axis, so that the operations between Omega-only (1, R) and
    per-point (m, R) arrays run along contiguous rows of length R."""
    k2 = kr * kr
    layers = ground.layers
    base = ground.base
    ods = omega_data(ground, om) if ods is None else ods
    Z = None
    if not isinstance(base, Rigid):
        Dd, Sd, _, _ = _columns(ods[-1], om, kr, k2)
        Z = [[-x for x in row] for row in _mm(Sd, _inv(Dd))]
        if not layers:
            return _inv11(Z)
    below = _biot(base)
    for i in range(len(layers) - 1, -1, -1):
        med = layers[i].medium
        Dd, Sd, nus, dnu = _columns(ods[i], om, kr, k2)
        n = len(Dd)
        # active bottom dofs: none on a rigid base; w_z only between two Biot media
        mask = (False,) * n if Z is None else (True, True, _biot(med) and below)[:n]
        Dt, St, Y = _through_layer(Dd, Sd, _decay(nus, dnu, layers[i].thickness), Z, mask, top=i == 0)
        if i == 0:
            return _surface(Dt, St, kr, ods[0], Dd, Y)
        Z = [[-x for x in row] for row in _mm(St, _inv(Dt))]
        below = _biot(med)
    raise AssertionError("unreachable")


def omega_rows(kr_b, om_b):
    """(kr (R, m), om (R, 1)) blocks of broadcast arrays: rows of constant Omega when Omega
    is broadcast along the last axis (stride 0), else one point per row."""
    if om_b.ndim >= 2 and 1 < om_b.shape[-1] <= _ROW_MAX and om_b.strides[-1] == 0:
        m = om_b.shape[-1]
        return kr_b.reshape(-1, m), np.ascontiguousarray(om_b[..., :1]).reshape(-1, 1)
    return kr_b.reshape(-1, 1), om_b.reshape(-1, 1)
