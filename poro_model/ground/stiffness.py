"""Exact dynamic stiffness matrices of Biot and elastic layers and half-spaces, and their assembly.

For a vertical surface load the response depends on kr = sqrt(kx^2 + ky^2) and Omega only:
the P-SV(-Biot) problem is solved in the plane (r, z) with horizontal dependence exp(+i kr r).

State at a depth z (matrix axes last, batched over points)::

    d = (u_r, u_z, w_z)            displacement-like (w: relative fluid displacement)
    s = (sigma_rz, sigma_zz, -p)   the generalised tractions work-conjugate to d on a face
                                   with outward normal +e_z

Elastic media use the first two components only. A layer's stiffness relates the forces
applied on its faces to the face displacements, [f_top; f_bot] = K [d_top; d_bot], with
f_top = -s(z_top) and f_bot = s(z_bot); a half-space gives f_top = K_hs d_top. A downward
pressure q on the surface is f_top = (0, q, 0); a drained surface (p = 0) leaves the w_z
degree of freedom free with zero generalised force.

Two evaluations of the same exact matrices are implemented:

* ``modal`` (the default, fast): plane-wave solutions (fast P, slow P, S; seed eqs. (14)-(17))
  with down-going waves referred to the top of a layer and up-going ones to its bottom, so
  that only the decaying factors exp(-nu h) appear (stable for any thickness and any kr;
  seed eq. (18), [26]).
* ``transfer``: the first-order system y' = A y integrated exactly over a thin slice by a
  Taylor series, turned into a stiffness and doubled up to the layer thickness (stable,
  since only stiffnesses are combined); half-spaces by the matrix sign function of A. It has
  no eigenvector basis, so it stays exact where the modal basis degenerates: as
  |k_S| / kr -> 0 the fast-P and S plane waves become parallel (the static limit, with its
  z exp(-kr z) solutions), and at Omega = 0 where Biot media are drained.

``auto`` uses ``modal`` everywhere except the static column kr = 0, Omega = 0 (where all
plane waves vanish) and the drained regime of Biot media, |k_slow| < 1e-3 kr (the slow
wave then joins the confluent pair and the modal round-off grows like eps (kr/|k_slow|)^2),
and, in layers, the grazing points kr = k_j of an undamped wave (|nu_j| < 1e-4 |k_j|, where
the down- and up-going waves coincide: a removable singularity of the exact matrix);
those points, rare outside Omega ~ 0, go to ``transfer``. The modal basis is made
non-degenerate by a confluent combination of the fast-P and S waves (see
``_modal_columns``); ``transfer`` is its independent check in the tests.

Vertical wavenumbers: nu = sqrt(kr^2 - k^2) with Re nu >= 0 (decay away from the source);
where Re nu = 0 (a propagating wave without damping) the sign of Im nu is that of Omega,
which makes exp(i Omega t - nu z) travel downward (radiation condition).

At Omega = 0 a Biot medium is its drained frame (lambda0, mu) with p = 0: the limit of the
Biot equations as Omega -> 0 at finite permeability and finite kr or depth.

References
----------
Biot (1956) J. Acoust. Soc. Am. 28, 168-191. Kausel & Roesset (1981) Bull. Seism. Soc. Am.
71, 1743-1761 (stiffness matrices of layered media). Seed paper eqs. (14)-(18).
"""

from __future__ import annotations

import numpy as np

from ._smallmat import invf, mmf, solvef
from .layers import Ground, Rigid
from .materials import BiotMedium, ElasticMedium

__all__ = [
    "surface_flexibility",
    "secular_determinant",
    "depth_response",
    "layer_stiffness",
    "halfspace_stiffness",
    "first_order_matrix",
    "complex_surface_flexibility",
]



# ----------------------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------------------
def vertical_wavenumber(kr2, k2, omega) -> np.ndarray:
    """nu = sqrt(kr^2 - k^2), Re nu >= 0; on the cut sign(Im nu) = sign(Omega) (radiation).

    The principal square root has Re nu >= 0 already; only where Re nu vanishes (to 1e-14
    |Im nu|: an undamped propagating wave) is the sign chosen by Omega. (|Im nu|, not |nu|:
    the same test to a factor 1 + 1e-28, without the modulus, a third of this function's
    cost in the reflection recursion.)"""
    nu = np.sqrt(np.asarray(kr2 - k2, complex))
    cut = nu.real <= 1e-14 * np.abs(nu.imag)
    if not cut.any():
        return nu
    flip = cut & (nu.imag * np.sign(omega) < 0)
    return np.where(flip, -nu, nu)


def _ndof(medium) -> int:
    return 3 if isinstance(medium, BiotMedium) else 2


# ----------------------------------------------------------------------------------------
# modal (plane-wave) evaluation
# ----------------------------------------------------------------------------------------
def _phi_dd(nu_a, nu_b, dnu, h):
    """(exp(-nu_b h) - exp(-nu_a h)) / (nu_b - nu_a) given dnu = nu_b - nu_a, without cancellation."""
    ea = np.exp(-nu_a * h)
    x = -dnu * h
    small = np.abs(x) < 0.5
    xs = np.where(small, x, 0.5)
    phi = np.where(xs == 0, 1.0, np.expm1(xs) / np.where(xs == 0, 1.0, xs))
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        direct = (np.exp(-nu_b * h) - ea) / np.where(small, 1.0, dnu)
    return np.where(small, -h * ea * phi, direct)


def _modal_columns(medium, k, omega):
    """Plane-wave displacement and traction columns of the down- and up-going families.

    Returns Dd, Du, Sd, Su (N, n, n) and the slowness data needed for the exponentials.
    Columns: elastic (P, S*); Biot (P_fast, S*, P_slow). Each is a solution for a unit
    potential at its reference face (down-going: the top; up-going: the bottom).

    S* is the confluent combination (i S - P_fast) / (nu_S - nu_P) of the shear and fast-P
    waves. As |k_S|/kr -> 0 (low frequency or large kr) these two plane waves become parallel
    (i S -> P), and a basis of them is numerically singular (round-off ~ eps (kr/k_S)^4 in a
    layer matrix); S* stays independent and tends to the z exp(-kr z) static solution. It is
    a column operation, so the stiffness K = F U^-1 is unchanged. Its entries are written
    with the squared slownesses s = k^2/Omega^2 so that Omega^2 cancels analytically; at
    Omega = 0 (elastic media) they are the static solution. The up-going family is the
    z-reflection of the down-going one: the signs of u_z, w_z and sigma_rz flip.
    """
    k = np.asarray(k, dtype=float)
    omega = np.asarray(omega, dtype=float)
    ik = 1j * k
    k2 = k * k
    w2 = omega ** 2
    N = k.shape[0]
    biot = isinstance(medium, BiotMedium)
    n = 3 if biot else 2
    if biot:
        lam, mu = medium.moduli(omega)
        m, beta = medium.m, medium.beta
        kf2, ksl2, ks2 = medium.wavenumbers_squared(omega)
        with np.errstate(divide="ignore", invalid="ignore"):
            sP = kf2 / w2
            sS = ks2 / w2
        rP = medium.mode_ratios(omega, kf2)
        rsl = medium.mode_ratios(omega, ksl2)
        rS = medium.shear_ratio(omega)
        nusl = vertical_wavenumber(k2, ksl2, omega)
        cP = lam + 2 * mu + beta * m * (beta + rP)      # sigma_P = 2 mu k^2 - cP kP^2
    else:
        lam, mu = medium.moduli(omega)
        rho = medium.rho
        sP = rho / (lam + 2 * mu)
        sS = rho / mu
        sP = sP * np.ones(N)
        sS = sS * np.ones(N)
        kf2, ks2 = w2 * sP, w2 * sS
        cP = lam + 2 * mu
    nuP = vertical_wavenumber(k2, kf2, omega)
    nuS = vertical_wavenumber(k2, ks2, omega)
    ds = sP - sS
    sum_nu = nuS + nuP
    dnu = w2 * ds / sum_nu                               # nu_S - nu_P
    Dd = np.zeros((n, n, N), complex)
    Sd = np.zeros((n, n, N), complex)
    # fast P (column 0)
    Dd[0, 0] = ik
    Dd[1, 0] = -nuP
    Sd[0, 0] = -2j * k * mu * nuP
    Sd[1, 0] = 2 * mu * k2 - cP * kf2
    # confluent S* (column 1)
    Dd[0, 1] = -1j * sS * sum_nu / ((nuS + k) * ds)
    Dd[1, 1] = -sP * sum_nu / ((nuP + k) * ds)
    Sd[0, 1] = -1j * mu * sum_nu * (2 * k * sP / (nuP + k) - sS) / ds
    Sd[1, 1] = (-2 * mu * k * sS / (nuS + k) + cP * sP) * sum_nu / ds
    if biot:
        Dd[2, 0] = -nuP * rP
        Sd[2, 0] = -m * kf2 * (beta + rP)
        with np.errstate(divide="ignore", invalid="ignore"):
            Dd[2, 1] = (nuP * (rP - rS) - w2 * sP * rS / (nuP + k)) / dnu
        Sd[2, 1] = m * sP * (beta + rP) * sum_nu / ds
        # slow P (column 2)
        sig = 2 * mu * k2 - (lam + 2 * mu + beta * m * (beta + rsl)) * ksl2
        Dd[0, 2] = ik
        Dd[1, 2] = -nusl
        Dd[2, 2] = -nusl * rsl
        Sd[0, 2] = -2j * k * mu * nusl
        Sd[1, 2] = sig
        Sd[2, 2] = -m * ksl2 * (beta + rsl)
    flip_d = np.array([1.0, -1.0, -1.0][:n])   # u_r, u_z, w_z
    flip_s = np.array([-1.0, 1.0, 1.0][:n])    # tau, sigma, -p
    Du = Dd * flip_d[:, None, None]
    Su = Sd * flip_s[:, None, None]
    nus = [nuP, nuS] + ([nusl] if biot else [])
    return Dd, Du, Sd, Su, (nus, dnu)


def _exponentials(nudata, h, n):
    """E^ with E^[j, j] = exp(-nu_j h) and E^[P, S*] = (e_S - e_P)/(nu_S - nu_P)."""
    nus, dnu = nudata
    N = nus[0].shape[0]
    E = np.zeros((n, n, N), complex)
    for j, nu in enumerate(nus):
        E[j, j] = np.exp(-nu * h)
    E[0, 1] = _phi_dd(nus[0], nus[1], dnu, h)
    return E


def _times_E(X, E):
    """X E for the sparse E of ``_exponentials`` (diagonal plus the (0, 1) entry)."""
    out = X * np.diagonal(E, axis1=0, axis2=1).T[None, :, :]
    out[:, 1] += X[:, 0] * E[0, 1]
    return out


def _halfspace_modal(medium, k, omega):
    """K_hs = -S_d D_d^{-1}  (seed: T^hs = S^T (Q^T)^{-1}, with our sign of f_top)."""
    Dd, _, Sd, _, _ = _modal_columns(medium, k, omega)
    return -mmf(Sd, invf(Dd))


def _layer_modal(medium, k, omega, h):
    """Layer stiffness (N, 2n, 2n) from U = [[Dd, Du E], [Dd E, Du]], F = [[-Sd, -Su E], [Sd E, Su]].

    K = F U^{-1} by the Schur complement of Dd. E holds the decaying factors exp(-nu h)
    (|.| <= 1) and the divided difference for the confluent column; never a growing one.
    """
    Dd, Du, Sd, Su, nud = _modal_columns(medium, k, omega)
    n = Dd.shape[0]
    E = _exponentials(nud, h, n)
    A, B, C, D = Dd, _times_E(Du, E), _times_E(Dd, E), Du
    P, Q, R, S = -Sd, -_times_E(Su, E), _times_E(Sd, E), Su
    Y = invf(A)
    CY = mmf(C, Y)
    W = D - mmf(CY, B)
    Wi = invf(W)
    YB = mmf(Y, B)
    G1 = mmf(mmf(P, YB) - Q, Wi)   # (P Y B - Q) W^-1
    G2 = mmf(mmf(R, YB) - S, Wi)   # (R Y B - S) W^-1
    K = np.empty((2 * n, 2 * n, Dd.shape[-1]), complex)
    K[:n, :n] = mmf(P, Y) + mmf(G1, CY)
    K[:n, n:] = -G1
    K[n:, :n] = mmf(R, Y) + mmf(G2, CY)
    K[n:, n:] = -G2
    return K


# ----------------------------------------------------------------------------------------
# transfer-matrix evaluation (first-order system)
# ----------------------------------------------------------------------------------------
def first_order_matrix(medium, k, omega) -> np.ndarray:
    """A(kr, Omega) of y' = A y, y = (u_r, u_z[, w_z], tau, sigma[, p]); shape (N, 2n, 2n).

    Biot (u-w form: solid displacement u, relative fluid displacement w), with
    B = Omega^2 m_w - i Omega / K::

        u_r'  = tau/mu - i k u_z
        u_z'  = (sigma + beta p - i k lambda0 u_r) / (lambda0 + 2 mu)
        w_r   = (i k p - Omega^2 rho_f u_r) / B               (Darcy-Biot, r)
        w_z'  = -p/m - beta div u - i k w_r
        tau'  = -Omega^2 (rho u_r + rho_f w_r) - i k sigma_rr
        sigma'= -Omega^2 (rho u_z + rho_f w_z) - i k tau
        p'    = Omega^2 rho_f u_z + B w_z                       (Darcy-Biot, z)

    with div u = i k u_r + u_z' and sigma_rr = (lambda0 + 2 mu) i k u_r + lambda0 u_z' - beta p.
    Requires Omega != 0 for a Biot medium (use its drained frame at Omega = 0).
    """
    k = np.asarray(k, dtype=float)
    omega = np.asarray(omega, dtype=float)
    N = k.shape[0]
    ik = 1j * k
    w2 = omega ** 2
    if isinstance(medium, ElasticMedium):
        lam, mu = medium.moduli(omega)
        rho = medium.rho
        A = np.zeros((N, 4, 4), complex)
        c = lam + 2 * mu
        # u_r'
        A[:, 0, 1] = -ik
        A[:, 0, 2] = 1 / mu
        # u_z'
        A[:, 1, 0] = -ik * lam / c
        A[:, 1, 3] = 1 / c
        # tau' = -w2 rho u_r - i k [c i k u_r + lam u_z']
        A[:, 2, 0] = -w2 * rho + k * k * c - ik * lam * A[:, 1, 0]
        A[:, 2, 3] = -ik * lam / c
        # sigma'
        A[:, 3, 1] = -w2 * rho
        A[:, 3, 2] = -ik
        return A
    lam0, mu = medium.moduli(omega)
    m, beta, rho, rf = medium.m, medium.beta, medium.rho, medium.rho_f
    B = medium.fluid_impedance(omega)
    c = lam0 + 2 * mu
    A = np.zeros((N, 6, 6), complex)
    # indices: 0 u_r, 1 u_z, 2 w_z, 3 tau, 4 sigma, 5 p
    uz = np.zeros((N, 6), complex)  # row of u_z'
    uz[:, 0] = -ik * lam0 / c
    uz[:, 4] = 1 / c
    uz[:, 5] = beta / c
    wr = np.zeros((N, 6), complex)  # w_r as a row
    wr[:, 0] = -w2 * rf / B
    wr[:, 5] = ik / B
    divu = uz.copy()
    divu[:, 0] += ik
    A[:, 0, 1] = -ik
    A[:, 0, 3] = 1 / mu
    A[:, 1, :] = uz
    A[:, 2, :] = -beta * divu - ik[:, None] * wr
    A[:, 2, 5] += -1 / m
    srr = lam0[..., None] * uz if np.ndim(lam0) else lam0 * uz
    srr = srr.copy()
    srr[:, 0] += c * ik
    srr[:, 5] += -beta
    A[:, 3, :] = -w2[:, None] * rf * wr - ik[:, None] * srr
    A[:, 3, 0] += -w2 * rho
    A[:, 4, 1] = -w2 * rho
    A[:, 4, 2] = -w2 * rf
    A[:, 4, 3] = -ik
    A[:, 5, 1] = w2 * rf
    A[:, 5, 2] = B
    return A


def _balance(A, n):
    """Diagonal similarity scaling s (y = diag(s) y~) that balances A's displacement rows
    against its traction rows (the w_z <-> p block of a Biot medium scales like |B|/k)."""
    # Osborne-type balancing: a few sweeps with powers of two.
    N, m, _ = A.shape
    s = np.ones((N, m))
    Ab = A.copy()
    for _ in range(6):
        for i in range(m):
            c = np.sqrt(np.sum(np.abs(Ab[:, :, i]) ** 2, axis=1) - np.abs(Ab[:, i, i]) ** 2)
            r = np.sqrt(np.sum(np.abs(Ab[:, i, :]) ** 2, axis=1) - np.abs(Ab[:, i, i]) ** 2)
            ok = (c > 0) & (r > 0)
            f = np.where(ok, np.sqrt(np.where(ok, r, 1.0) / np.where(ok, c, 1.0)), 1.0)
            f = 2.0 ** np.round(np.log2(f))
            Ab[:, :, i] *= f[:, None]
            Ab[:, i, :] /= f[:, None]
            s[:, i] *= f
    return Ab, s


def _taylor_expm(M, terms=16):
    """exp(M) for ||M|| <= 0.5 by a Taylor series (truncation < 0.5^17/17! ~ 1e-20)."""
    N, m, _ = M.shape
    out = np.broadcast_to(np.eye(m, dtype=complex), M.shape).copy()
    term = out.copy()
    for j in range(1, terms + 1):
        term = np.matmul(term, M) / j
        out += term
    return out


def _stiffness_from_transfer(T, n):
    """Stiffness of a slice from its transfer matrix y(h) = T y(0), y = (d, tau, sigma[, p])."""
    Tdd, Tds, Tsd, Tss = T[:, :n, :n], T[:, :n, n:], T[:, n:, :n], T[:, n:, n:]
    Ti = np.linalg.inv(Tds)
    J = np.ones(n)
    if n == 3:
        J[2] = -1.0  # s = (tau, sigma, -p)
    K = np.empty(T.shape, complex)
    K[:, :n, :n] = J[None, :, None] * np.matmul(Ti, Tdd)
    K[:, :n, n:] = -J[None, :, None] * Ti
    K[:, n:, :n] = J[None, :, None] * (Tsd - np.matmul(np.matmul(Tss, Ti), Tdd))
    K[:, n:, n:] = J[None, :, None] * np.matmul(Tss, Ti)
    return K


def _double(K, n):
    """Stiffness of two identical slices stacked (condensing the middle interface)."""
    K11, K12, K21, K22 = K[:, :n, :n], K[:, :n, n:], K[:, n:, :n], K[:, n:, n:]
    Xi = np.linalg.inv(K22 + K11)
    out = np.empty_like(K)
    out[:, :n, :n] = K11 - K12 @ Xi @ K21
    out[:, :n, n:] = -K12 @ Xi @ K12
    out[:, n:, :n] = -K21 @ Xi @ K21
    out[:, n:, n:] = K22 - K21 @ Xi @ K12
    return out


def _scaled_system(medium, k, omega):
    A = first_order_matrix(medium, k, omega)
    n = A.shape[-1] // 2
    Ab, s = _balance(A, n)
    return A, Ab, s, n


def _layer_transfer(medium, k, omega, h):
    """Exact layer stiffness by thin-slice Taylor exponential and stiffness doubling."""
    A, Ab, s, n = _scaled_system(medium, k, omega)
    norm = np.max(np.sum(np.abs(Ab), axis=1), axis=1)  # 1-norm of balanced A
    levels = np.maximum(0, np.ceil(np.log2(np.maximum(norm * h / 0.25, 1e-300)))).astype(int)
    K = np.empty(A.shape, complex)
    for L in np.unique(levels):
        sel = levels == L
        d = h / 2.0 ** L
        Tb = _taylor_expm(Ab[sel] * d)
        # undo balancing: y = diag(s) y~  ->  T = S Tb S^-1
        ss = s[sel]
        T = Tb * ss[:, :, None] / ss[:, None, :]
        Kl = _stiffness_from_transfer(T, n)
        for _ in range(L):
            Kl = _double(Kl, n)
        K[sel] = Kl
    return K


def _halfspace_sign(medium, k, omega):
    """Half-space stiffness from the stable invariant subspace of A (matrix sign function).

    Valid where no plane wave is undamped and propagating (A has no eigenvalue on the
    imaginary axis), which holds wherever ``auto`` uses it (|k_S| << kr, or Omega = 0, kr > 0).
    """
    A, Ab, s, n = _scaled_system(medium, k, omega)
    X = Ab.copy()
    m = 2 * n
    for it in range(60):
        Xi = np.linalg.inv(X)
        det = np.abs(np.linalg.det(X))
        g = np.where(det > 0, det ** (-1.0 / m), 1.0)[:, None, None]
        Xn = 0.5 * (g * X + Xi / g)
        delta = np.max(np.abs(Xn - X), axis=(1, 2)) / np.maximum(np.max(np.abs(Xn), axis=(1, 2)), 1e-300)
        X = Xn
        if np.all(delta < 1e-14) and it > 2:
            break
    P = 0.5 * (np.eye(m)[None] - X)      # projector onto decaying solutions (balanced coords)
    P = P * s[:, :, None] / s[:, None, :]  # back to physical coordinates
    Pd, Ps = P[:, :n, :], P[:, n:, :]
    # s~ = Z d on the subspace: Z = Ps Pd^H (Pd Pd^H)^-1
    PdH = np.conj(np.swapaxes(Pd, 1, 2))
    Z = np.matmul(np.matmul(Ps, PdH), np.linalg.inv(np.matmul(Pd, PdH)))
    J = np.ones(n)
    if n == 3:
        J[2] = -1.0
    return -J[None, :, None] * Z


# ----------------------------------------------------------------------------------------
# public per-medium matrices
# ----------------------------------------------------------------------------------------
SLOW_DEGENERACY = 1e-3


def _degenerate(media, k, omega):
    """Points the modal basis does not represent to ~1e-10: the static column kr = 0,
    Omega = 0, and, in Biot media, the drained regime |k_slow| < SLOW_DEGENERACY kr where
    the slow wave joins the fast-P/S pair near kr (round-off ~ eps (kr/|k_slow|)^2)."""
    bad = (k == 0) & (omega == 0)
    for med in media:
        if isinstance(med, BiotMedium):
            ksl2 = med.wavenumbers_squared(omega)[1]
            bad |= (omega != 0) & (np.abs(ksl2) < (SLOW_DEGENERACY * k) ** 2)
    return bad


GRAZING = 1e-4


def _grazing(medium, k, omega):
    """Points where a plane wave of a layer grazes, |nu_j| < GRAZING |k_j| (kr = k_j).

    There the down- and up-going waves of that family coincide (u_z and w_z of P, u_r of S
    are proportional to nu_j) and the modal layer matrix U is singular, although the exact
    stiffness is analytic in nu_j^2 (a removable singularity: the pair exp(-+nu z) becomes
    1 and z). Only undamped media reach nu_j = 0 at a real kr; the transfer evaluation has
    no eigenvector basis and is exact there. |nu|/|k| < 1e-4 is |kr/k - 1| < 5e-9, well
    inside the band where the modal result is still good to 1e-11.
    """
    k2 = np.asarray(k, float) ** 2
    bad = np.zeros(k2.shape, bool)
    for kj2 in medium.wavenumbers_squared(omega):
        kj2 = kj2 * np.ones(k2.shape)
        bad |= (omega != 0) & (np.abs(k2 - kj2) < GRAZING ** 2 * np.abs(kj2))
    return bad


def _effective(medium, omega_zero: bool):
    if omega_zero and isinstance(medium, BiotMedium):
        return medium.drained()
    return medium


def _embed(Kn, n_full, n_med, ports):
    """Embed a 2-dof-per-port matrix-first array (elastic, or drained Biot at Omega = 0)
    into the layout with n_full dofs per port (zero w_z rows and columns)."""
    if n_med == n_full:
        return Kn
    idx = np.array([p * n_full + j for p in range(ports) for j in (0, 1)])
    out = np.zeros((ports * n_full, ports * n_full) + Kn.shape[2:], complex)
    out[idx[:, None], idx[None, :]] = Kn
    return out


def _first(K):
    """Matrix-last (N, n, n) -> matrix-first (n, n, N)."""
    return np.ascontiguousarray(np.moveaxis(K, 0, -1))


def _last(K):
    """Matrix-first (n, n, N) -> matrix-last (N, n, n)."""
    return np.moveaxis(K, -1, 0)


def _per_medium(func_modal, func_transfer, medium, k, omega, method, extra=()):
    """Matrix-first (n, n, N) medium matrix: modal or transfer, Biot drained at Omega = 0."""
    k = np.asarray(k, float)
    omega = np.asarray(omega, float)
    N = k.shape[0]
    zero = omega == 0
    if method == "modal":
        trans = np.zeros(N, bool)
    elif method == "transfer":
        trans = np.ones(N, bool)
    elif method == "auto":
        trans = _degenerate([medium], k, omega)
        if extra:  # a layer (finite thickness): grazing waves make the modal basis singular
            trans |= _grazing(medium, k, omega)
    else:
        raise ValueError(f"method must be 'auto', 'modal' or 'transfer', got {method!r}")
    n_full = _ndof(medium)
    out = None
    for use_t in (False, True):
        for omz in (False, True):
            sel = (trans == use_t) & (zero == omz)
            if not np.any(sel):
                continue
            med = _effective(medium, omz)
            if use_t:
                Kp = _first(func_transfer(med, k[sel], omega[sel], *extra))
            else:
                Kp = func_modal(med, k[sel], omega[sel], *extra)
            n_here = _ndof(med)
            Kp = _embed(Kp, n_full, n_here, Kp.shape[0] // n_here)
            if out is None:
                if np.all(sel):
                    return Kp
                out = np.zeros(Kp.shape[:2] + (N,), complex)
            out[..., sel] = Kp
    return out


def layer_stiffness(medium, kr, omega, h, method="auto") -> np.ndarray:
    """Exact dynamic stiffness (N, 2n, 2n) of a layer of thickness h [m] (n = 3 Biot, 2 elastic).

    Biot media at Omega = 0 return their drained frame with zero w_z rows/columns.
    ``method`` is 'auto', 'modal' or 'transfer' (see the module docstring).
    """
    kr, omega = _flat(kr, omega)
    return _last(_per_medium(_layer_modal, _layer_transfer, medium, kr, omega, method, (float(h),)))


def halfspace_stiffness(medium, kr, omega, method="auto") -> np.ndarray:
    """Exact dynamic stiffness (N, n, n) of a half-space (radiation condition)."""
    kr, omega = _flat(kr, omega)
    return _last(_per_medium(_halfspace_modal, _halfspace_sign, medium, kr, omega, method))


def _flat(kr, omega):
    kr, omega = np.broadcast_arrays(np.asarray(kr, float), np.asarray(omega, float))
    return kr.ravel(), omega.ravel()


# ----------------------------------------------------------------------------------------
# assembly (matrix-first arrays (3, 3, N) inside)
# ----------------------------------------------------------------------------------------
def _masked(Mat, mask):
    """Mat with inactive dofs (mask 0) replaced by identity rows/columns."""
    out = Mat * mask[:, None, :] * mask[None, :, :]
    for i in range(3):
        out[i, i] += 1.0 - mask[i]
    return out


def _assemble(ground: Ground, kr, omega, method="auto", keep=False, pivots=None):
    """Condense the layered ground from the base upward (cost linear in the number of layers).

    Z_top = K11 - K12 (K22 + Z_below)^-1 K21 for each layer, starting from the half-space
    impedance (or a fixed bottom for a rigid base). The w_z dof of an interface is active
    only between two Biot media (w_z = 0 against an elastic medium or a rigid base; free
    with p = 0 at a drained surface over a Biot layer).

    Returns the surface impedance Z0 (3, 3, N), the active-dof masks (3, N) per interface,
    and (with keep) the layer matrices and X_n with d_bottom = -X_n d_top. With ``pivots`` a
    list, the masked condensation pivots K22 + Z_below (3, 3, N) are appended to it.
    """
    N = kr.shape[0]
    zero = omega == 0
    media = [l.medium for l in ground.layers]
    nl = len(media)

    def biot_eff(med):
        return np.full(N, isinstance(med, BiotMedium)) & ~zero

    masks = []
    for i in range(nl + 1):
        above = biot_eff(media[i - 1]) if i > 0 else np.ones(N, bool)
        if i < nl:
            below = biot_eff(media[i])
        elif isinstance(ground.base, Rigid):
            below = np.zeros(N, bool)
        else:
            below = biot_eff(ground.base)
        masks.append(np.stack([np.ones(N), np.ones(N), (above & below).astype(float)]))

    if isinstance(ground.base, Rigid):
        Z = None
    else:
        Z = _embed(_per_medium(_halfspace_modal, _halfspace_sign, ground.base, kr, omega, method),
                   3, _ndof(ground.base), 1)
    layers_K, Xs = [], []
    for i in range(nl - 1, -1, -1):
        lay = ground.layers[i]
        K = _per_medium(_layer_modal, _layer_transfer, lay.medium, kr, omega, method, (lay.thickness,))
        K = _embed(K, 3, _ndof(lay.medium), 2)
        K11, K12, K21, K22 = K[:3, :3], K[:3, 3:], K[3:, :3], K[3:, 3:]
        if Z is None:  # rigid base: bottom dofs fixed
            X = np.zeros((3, 3, N), complex)
            Zt = K11
        else:
            mb = masks[i + 1]
            pivot = _masked(K22 + Z, mb)
            if pivots is not None:
                pivots.append(pivot)
            X = solvef(pivot, K21 * mb[:, None, :]) * mb[:, None, :]
            Zt = K11 - mmf(K12, X)
        if keep:
            layers_K.append(K)
            Xs.append(X)
        Z = Zt
    if keep:
        layers_K.reverse()
        Xs.reverse()
    return Z, masks, layers_K, Xs


def _surface_solve(Z, m0):
    """Surface displacements (3, N) for f = (0, 1, 0), inactive dofs removed."""
    Zi = invf(_masked(Z, m0))
    return Zi[:, 1]


def surface_flexibility(ground: Ground, kr, omega, method="auto") -> np.ndarray:
    """Surface flexibility G(kr, Omega) = u_z(0) / q [m/Pa] for a downward surface pressure.

    Parameters
    ----------
    ground : Ground
    kr : array_like
        Horizontal wavenumber [rad/m], >= 0.
    omega : array_like
        Frequency Omega [rad/s] seen by the ground (any sign); broadcast against kr.
    method : {'auto', 'modal', 'transfer'}
        'auto': the reflection recursion of ground/reflection.py (the modal solution, without
        the full layer matrices) where it is valid, else the assembly with the routing of
        ``_per_medium``; 'modal' and 'transfer': the assembly with that evaluation.

    Returns
    -------
    ndarray of complex, the broadcast shape of (kr, omega). A static (Omega = 0) ground on a
    half-space has G = +inf at kr = 0 (integrable 1/kr singularity of the transform).
    """
    kr_b, om_b = np.broadcast_arrays(np.asarray(kr, float), np.asarray(omega, float))
    shape = kr_b.shape
    if np.any(kr_b < 0):
        raise ValueError("kr must be >= 0")
    if not ground.layers and isinstance(ground.base, Rigid):
        return np.zeros(shape, complex)
    if method == "auto":
        return _auto_flexibility(ground, kr_b, om_b).reshape(shape)
    return _assembled_flexibility(ground, kr_b.ravel().copy(), om_b.ravel().copy(), method).reshape(shape)


def _assembled_flexibility(ground, k, om, method):
    """G of flat (kr, Omega) by the stiffness assembly (any method, any point)."""
    singular = (k == 0) & (om == 0) & (not isinstance(ground.base, Rigid))
    k_eval = np.where(singular, 1.0, k)
    out = np.empty(k.shape, complex)
    with np.errstate(all="ignore"):
        for sl in _chunks(k.shape[0]):
            Z, masks, _, _ = _assemble(ground, k_eval[sl], om[sl], method)
            out[sl] = _surface_solve(Z, masks[0])[1]
    out[singular] = np.inf
    return out


#: points per block of the reflection recursion (1024 and 2048 measured no faster in a table)
_BLOCK = 4096


def _auto_flexibility(ground, kr_b, om_b):
    """'auto': the reflection recursion (ground/reflection.py) where the modal basis is valid,
    in blocks of rows of one Omega; the assembly with 'auto' routing at the other points."""

    from .reflection import omega_rows

    K, W = omega_rows(kr_b, om_b)
    out, ods = _reflection_rows(ground, K, W)
    bad = ~_modal_valid(ground, K, W, _body_wavenumbers(ods))
    if bad.any():
        Wb = np.broadcast_to(W, K.shape)
        out[bad] = _assembled_flexibility(ground, K[bad], Wb[bad], "auto")
    return out


def _reflection_rows(ground, K, W):
    """The reflection recursion on rows of one Omega: K (rows, m) [rad/m] (real or complex),
    W (rows, 1) [rad/s]; the Omega-only quantities once for all rows, then blocks of
    ~_BLOCK points with kr along the first axis (long inner loops). Returns G (rows, m) and
    the Omega-only quantities (``reflection.omega_data`` of the rows, (1, rows) arrays)."""
    from .reflection import omega_data, omega_data_block, reflection_flexibility

    KT, WT = np.ascontiguousarray(K.T), W.T    # kr (m, rows), Omega (1, rows)
    out = np.empty(KT.shape, complex)
    step = max(1, _BLOCK // KT.shape[0])
    with np.errstate(all="ignore"):
        ods = omega_data(ground, WT)
        for i in range(0, KT.shape[1], step):
            sl = slice(i, i + step)
            out[:, sl] = reflection_flexibility(ground, KT[:, sl], WT[:, sl], omega_data_block(ods, sl))
    return out.T, ods


def _body_wavenumbers(ods):
    """Per medium, its squared body wavenumbers (rows, 1) from ``reflection.omega_data``'s
    (1, rows) arrays, in the order of ``wavenumbers_squared`` (Biot: fast, slow, S)."""
    return [tuple(od[k].T for k in (("kf2", "ksl2", "ks2") if od["biot"] else ("kf2", "ks2"))) for od in ods]


#: the reflection recursion needs |k_slow| h >= SLOW_LAYER in every Biot layer (h its thickness)
SLOW_LAYER = 0.3


def complex_surface_flexibility(ground: Ground, kr, omega) -> tuple[np.ndarray, np.ndarray]:
    """G(kr, Omega) at complex kr, the analytic continuation of :func:`surface_flexibility` off
    the real axis (for integration contours through the complex ky plane).

    kr (R, m) complex with Re kr > 0, omega (R,) real, != 0: rows of one Omega. G is a function
    of kr^2 made of the layers' plane waves (even in each layer's vertical wavenumber nu, so
    without branch cuts there) and of the half-space's nu = sqrt(kr^2 - k^2), Re nu >= 0 (the
    principal root: continuous wherever kr^2 - k^2 stays off the negative real axis, e.g. for
    Im kr^2 of the sign of Omega with a passive medium). Only the reflection recursion is
    continued; returns (G, valid) with valid False where the recursion is not used on the real
    axis (``_modal_valid`` at these points: a grazing wave of a layer, a Biot layer in its
    drained regime), where G is 0 and must be had otherwise.
    """
    kr = np.asarray(kr, complex)
    W = np.asarray(omega, float).reshape(-1, 1)
    if not ground.layers and isinstance(ground.base, Rigid):
        return np.zeros(kr.shape, complex), np.ones(kr.shape, bool)
    out, ods = _reflection_rows(ground, kr, W)
    with np.errstate(all="ignore"):
        valid = _modal_valid(ground, kr, W, _body_wavenumbers(ods)) & np.isfinite(out)
    return np.where(valid, out, 0.0), valid


def _modal_valid(ground, k, omega, body=None):
    """Points of the blocks k, omega (broadcast together) where 'auto' takes the reflection recursion:
    where it would take the modal basis for every medium (Omega != 0, no point of
    ``_degenerate`` or, in a layer, ``_grazing``), and |k_slow| h >= SLOW_LAYER in each Biot
    layer. Below that (Omega < 0.09 c_v / h^2, c_v the consolidation coefficient: a near-static
    layer in its drained regime) the recursion's round-off grows past the assembly's, by up to
    1e3 at |k_slow| h ~ 1e-2; from 0.3 on, the two differ by <= 1e-9 and less than either
    differs from the transfer evaluation (tests/test_reflection.py). ``body``: the media's
    ``wavenumbers_squared(omega)`` if at hand (:func:`_body_wavenumbers`)."""
    media = [lay.medium for lay in ground.layers]
    if not isinstance(ground.base, Rigid):
        media.append(ground.base)
    ok = np.broadcast_to(omega != 0, k.shape).copy()
    k2 = k * k
    for j, med in enumerate(media):
        kj2s = med.wavenumbers_squared(omega) if body is None else body[j]
        if isinstance(med, BiotMedium):        # drained regime: |k_slow| < SLOW_DEGENERACY kr
            ok &= ~(np.abs(kj2s[1]) < SLOW_DEGENERACY ** 2 * np.abs(k2))
        if j < len(ground.layers) and isinstance(med, BiotMedium):
            ok &= ~(np.abs(kj2s[1]) * ground.layers[j].thickness ** 2 < SLOW_LAYER ** 2)
        if j < len(ground.layers):             # a grazing wave of a layer
            for kj2 in kj2s:                   # (impossible where |Im k_j^2| <= |k^2 - k_j^2| is large)
                lim = GRAZING ** 2 * np.abs(kj2)
                if np.any(np.abs(np.imag(kj2)) < lim):
                    ok &= ~(np.abs(k2 - kj2) < lim)
    return ok


def _det3(a):
    """Determinant of matrix-first (3, 3, N) arrays."""
    return (a[0, 0] * (a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1])
            - a[0, 1] * (a[1, 0] * a[2, 2] - a[1, 2] * a[2, 0])
            + a[0, 2] * (a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0]))


def secular_determinant(ground: Ground, kr, omega, method="auto") -> tuple[np.ndarray, np.ndarray]:
    """det of the assembled global stiffness of the surface-loaded ground, as (log|D|, D/|D|).

    The condensation of ``surface_flexibility`` from the base upward is a block elimination,
    so det K_global = det Z_0 * prod_i det(K22_i + Z_{i+1}) (inactive dofs removed; a rigid
    base's fixed dofs are not in K_global). Its zeros in kr are the free surface waves (the
    poles of G), but unlike 1/G it has no zeros where G vanishes: a mode that barely moves the
    surface (trapped in a buried soft layer) is a clean zero of D, while in G its pole nearly
    cancels against a zero. D has poles where a single layer with clamped faces resonates.
    Returned as the logarithm of its modulus and its phase factor (the product spans many
    decades). Real inputs as for :func:`surface_flexibility`; kr > 0.
    """
    kr_b, om_b = np.broadcast_arrays(np.asarray(kr, float), np.asarray(omega, float))
    shape = kr_b.shape
    k, om = kr_b.ravel().copy(), om_b.ravel().copy()
    if np.any(k <= 0):
        raise ValueError("kr must be > 0")
    if not ground.layers and isinstance(ground.base, Rigid):
        raise ValueError("a rigid base without layers has no secular determinant")
    logabs = np.empty(k.shape)
    phase = np.empty(k.shape, complex)
    with np.errstate(all="ignore"):
        for sl in _chunks(k.shape[0]):
            pivots = []
            Z, masks, _, _ = _assemble(ground, k[sl], om[sl], method, pivots=pivots)
            la, ph = np.zeros(Z.shape[-1]), np.ones(Z.shape[-1], complex)
            for M in pivots + [_masked(Z, masks[0])]:
                d = _det3(M)
                a = np.abs(d)
                la += np.log(np.where(a > 0, a, 1e-300))
                ph *= np.where(a > 0, d / np.where(a > 0, a, 1.0), 0.0)
            logabs[sl], phase[sl] = la, ph
    return logabs.reshape(shape), phase.reshape(shape)


def _chunks(n, size=4096):
    for i in range(0, n, size):
        yield slice(i, min(n, i + size))


def depth_response(ground: Ground, kr, omega, z, method="auto") -> np.ndarray:
    """Displacements and pore pressure at depths z per unit downward surface pressure.

    Parameters
    ----------
    ground : Ground
    kr, omega : array_like, broadcast together (N points after flattening)
    z : sequence of float
        Depths [m] >= 0 (inside the base allowed only for a rigid base at its top).

    Returns
    -------
    dict with 'z' (nz,), and 'u_r', 'u_z', 'p' of shape broadcast(kr, omega) + (nz,):
    u_r with the horizontal factor exp(i kr r) [m/Pa], u_z [m/Pa], p [Pa/Pa] (0 in
    elastic media and at Omega = 0).
    """
    z = np.atleast_1d(np.asarray(z, float))
    if np.any(z < 0):
        raise ValueError("z must be >= 0")
    if np.any(z > ground.depth) and (isinstance(ground.base, Rigid)):
        raise ValueError("depth below the top of a rigid base")
    # split the layers at the requested depths
    cuts = sorted(set(float(v) for v in z if 0 < v < ground.depth))
    layers, top = [], 0.0
    from .layers import Layer
    for lay in ground.layers:
        bot = top + lay.thickness
        inner = [c for c in cuts if top < c < bot]
        edges = [top] + inner + [bot]
        for a, b in zip(edges[:-1], edges[1:]):
            layers.append(Layer(lay.medium, b - a))
        top = bot
    below = [v for v in z if v > ground.depth]
    extra = 0.0
    if below:  # extend into the half-space with thin slices of base material at the depths
        for v in sorted(set(below)):
            layers.append(Layer(ground.base, v - ground.depth - extra))
            extra = v - ground.depth
    g2 = Ground(tuple(layers), ground.base)
    depths = np.concatenate([[0.0], np.cumsum([l.thickness for l in layers])])
    kr_b, om_b = np.broadcast_arrays(np.asarray(kr, float), np.asarray(omega, float))
    shape = kr_b.shape
    k, om = kr_b.ravel(), om_b.ravel()
    with np.errstate(all="ignore"):
        Z, masks, Ks, Xs = _assemble(g2, k, om, method, keep=True)
        d = _surface_solve(Z, masks[0])                       # (3, N)
        ds = [d]
        for X in Xs:
            ds.append(-mmf(X, ds[-1][:, None, :])[:, 0])
        # pore pressure at each interface from an adjacent Biot layer
        ps = [np.zeros(k.shape, complex)]
        for i in range(1, len(ds)):
            dd = np.concatenate([ds[i - 1], ds[i]])[:, None, :]
            if isinstance(g2.layers[i - 1].medium, BiotMedium):
                fb = mmf(Ks[i - 1][3:], dd)[:, 0]            # f_bot = s = (tau, sigma, -p)
                ps.append(np.where(om == 0, 0.0, -fb[2]))
            elif i < len(Ks) and isinstance(g2.layers[i].medium, BiotMedium):
                ft = mmf(Ks[i][:3], np.concatenate([ds[i], ds[i + 1]])[:, None, :])[:, 0]
                ps.append(np.where(om == 0, 0.0, ft[2]))     # f_top = -s -> p = f_top[2]
            else:
                ps.append(np.zeros(k.shape, complex))
    ds = [dd.T for dd in ds]
    out = {"z": z}
    for name, comp in (("u_r", 0), ("u_z", 1)):
        vals = np.stack([dd[:, comp] for dd in ds], axis=-1)
        out[name] = np.stack([vals[:, int(np.argmin(np.abs(depths - v)))] for v in z], -1).reshape(shape + (len(z),))
    pv = np.stack(ps, axis=-1)
    out["p"] = np.stack([pv[:, int(np.argmin(np.abs(depths - v)))] for v in z], -1).reshape(shape + (len(z),))
    return out
