"""Independent analytic reference solutions for the poro-model verification tests.

Nothing here imports ``poro_model``: every formula below was derived (or checked) by hand and
with sympy/mpmath in a scratch directory, from the model statement in
model as the README states it and the classical literature cited in each docstring. The tests use
these functions as expected values for the code under test.

Conventions (README, "Conventions"): SI units; z DOWN; vertical displacement and vertical load
positive DOWN; time factor exp(i Omega t); spatial factor exp(+i kr x); Fourier pair
g(x) = int g^(k) exp(i k x) dk, g^ = (1/2 pi) int g exp(-i k x) dx (per dimension).
A downward surface pressure q means sigma_zz(z=0) = -q (tension positive). Flexibility
G = u_z^(0) / q^.

Hysteretic damping: a modulus X -> X (1 + i eta sgn Omega).

Vertical wavenumber branch rule (used by every half-space formula here)
-----------------------------------------------------------------------
A field in the half-space is exp(i Omega t + i kr x - nu z) with nu^2 = kr^2 - k^2. It must
decay (or, undamped, radiate) away from the surface, z -> +inf.
* Re nu > 0 whenever kr^2 - k^2 is not real-negative: principal square root.
* Undamped, kr < k (propagating): nu = i sgn(Omega) sqrt(k^2 - kr^2). For Omega > 0,
  exp(i(Omega t - alpha z)) with alpha > 0 has phase moving to +z: outgoing. This is also
  the limit of the principal root under a small loss (k^2 gets Im k^2 < 0 for Omega > 0,
  so kr^2 - k^2 gets Im > 0 and nu tends to +i|..|).
* Omega < 0: for real material constants (and loss with sgn Omega) the response of a real
  signal satisfies H(kr, -Omega) = conj(H(kr, Omega)); the functions below evaluate at
  |Omega| and conjugate.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "love_rectangle_static",
    "boussinesq_point_displacement",
    "static_halfspace_flexibility",
    "elastic_halfspace_flexibility",
    "elastic_halfspace_flexibility_bc_solve",
    "rayleigh_cubic_coefficients",
    "rayleigh_speed",
    "rayleigh_residue",
    "moving_line_load_coefficient",
    "moving_line_load_displacement_difference",
    "layer_on_rigid_static_flexibility",
    "column_on_rigid_flexibility",
    "layer_on_rigid_transfer_matrix_flexibility",
    "biot_matrices",
    "biot_dispersion_determinant",
    "biot_determinant_scale",
    "gassmann_speeds",
    "biot_fast_wave_k2_low_frequency",
    "biot_shear_k2_low_frequency",
    "biot_slow_wave_k2_diffusive",
    "biot_consolidation_coefficient",
    "biot_inviscid_speeds",
    "biot_shear_speed_high_frequency",
]


# ------------------------------------------------------------------------------------------
# Statics: Boussinesq, Love, Flamant
# ------------------------------------------------------------------------------------------
def boussinesq_point_displacement(P, r, lam, mu):
    """Vertical surface displacement at distance r from a point load P (down) on a half-space.

    Boussinesq (1885); e.g. Johnson, *Contact Mechanics* (1985) eq. (3.21c) at z = 0:
    u_z = P (1 - nu^2) / (pi E r) = P (1 - nu) / (2 pi mu r), nu = lam / (2 (lam + mu)).
    """
    nu = lam / (2.0 * (lam + mu))
    return P * (1.0 - nu) / (2.0 * np.pi * mu * np.asarray(r, dtype=float))


def _corner_integral(L, B):
    """int_0^L int_0^B dx dy / sqrt(x^2 + y^2) = L asinh(B/L) + B asinh(L/B) (elementary)."""
    return L * np.arcsinh(B / L) + B * np.arcsinh(L / B)


def love_rectangle_static(q, a, b, lam, mu, where="centre"):
    """Surface displacement (down) under a uniform pressure q on a 2a x 2b rectangle.

    Love, A. E. H. (1929), Phil. Trans. R. Soc. A 228, 377-420; as in Johnson (1985) sec. 3.2
    or Poulos & Davis (1974) table 3.1: integrating Boussinesq's point solution
    P (1 - nu)/(2 pi mu r) over the loaded area gives, at a corner of an L x B rectangle,
    w = q (1 - nu)/(2 pi mu) [L asinh(B/L) + B asinh(L/B)]
    (= q (1 - nu^2)/(pi E) [L ln((B + d)/L) + B ln((L + d)/B)], d = sqrt(L^2 + B^2)).
    The centre of 2a x 2b is the common corner of four a x b rectangles (superposition).

    where : 'centre' (or 'center') or 'corner'.
    """
    nu = lam / (2.0 * (lam + mu))
    pref = q * (1.0 - nu) / (2.0 * np.pi * mu)
    if where in ("centre", "center"):
        return pref * 4.0 * _corner_integral(a, b)
    if where == "corner":
        return pref * _corner_integral(2.0 * a, 2.0 * b)
    raise ValueError(f"where must be 'centre' or 'corner', got {where!r}")


def static_halfspace_flexibility(lam, mu, kr):
    """Static G(kr) = (lam + 2 mu) / (2 mu (lam + mu) kr) = (1 - nu)/(mu kr).

    Fourier transform of Boussinesq's 1/r: with the 2D Fourier pair of the README,
    (1/4 pi^2) int int 1/r exp(-i k.x) dx dy = 1/(2 pi kr), so u^ = q^ (1 - nu)/(mu kr).
    """
    return (lam + 2.0 * mu) / (2.0 * mu * (lam + mu) * np.asarray(kr, dtype=float))


# ------------------------------------------------------------------------------------------
# Elastic half-space in the (kr, Omega) domain (Lamb's problem)
# ------------------------------------------------------------------------------------------
def _nu_radiating(x):
    """sqrt(x) for nu^2 = x = kr^2 - k^2 at Omega > 0: principal root, +i sqrt(-x) on the cut."""
    x = np.asarray(x, dtype=complex)
    nu = np.sqrt(x)
    on_cut = (x.imag == 0.0) & (x.real < 0.0)
    return np.where(on_cut, 1j * np.sqrt(np.abs(x.real)), nu)


def _elastic_complex(lam, mu, eta):
    f = 1.0 + 1j * eta
    return lam * f, mu * f


def _halfspace_positive_omega(lam, mu, rho, kr, w):
    """G for Omega = w >= 0, complex moduli lam, mu (loss already with sgn = +1 if w > 0)."""
    kr = np.asarray(kr, dtype=float)
    w = np.asarray(w, dtype=float)
    s = rho * w * w / mu                  # kS^2
    p = rho * w * w / (lam + 2.0 * mu)    # kP^2
    gam = mu / (lam + 2.0 * mu)           # p / s, independent of Omega
    k2 = kr * kr
    nuP = _nu_radiating(k2 - p)
    nuS = _nu_radiating(k2 - s)
    with np.errstate(divide="ignore", invalid="ignore"):
        # direct form: G = -s nuP / (mu F), F = (2 kr^2 - s)^2 - 4 kr^2 nuP nuS
        F = (2.0 * k2 - s) ** 2 - 4.0 * k2 * nuP * nuS
        G_direct = -s * nuP / (mu * F)
        # cancellation-free form (F times its "conjugate" D): F D = s * cubic, where
        # cubic = s^3 - 8 s^2 kr^2 + (24 - 16 gam) s kr^4 + 16 (gam - 1) kr^6 (Rayleigh cubic)
        D = (2.0 * k2 - s) ** 2 + 4.0 * k2 * nuP * nuS
        cubic = s ** 3 - 8.0 * s ** 2 * k2 + (24.0 - 16.0 * gam) * s * k2 ** 2 + 16.0 * (gam - 1.0) * k2 ** 3
        G_stable = -nuP * D / (mu * cubic)
    use_stable = np.abs(s) <= k2
    G = np.where(use_stable, G_stable, G_direct)
    return np.where((kr == 0) & (w == 0), np.inf + 0j, G)


def elastic_halfspace_flexibility(lam, mu, rho, kr, omega, loss_factor=0.0):
    """Surface flexibility G(kr, Omega) = u_z^(0)/q^ of an elastic half-space [m/Pa].

    Lamb (1904) in the frequency-wavenumber domain (e.g. Kausel, *Fundamental Solutions in
    Elastodynamics* (2006) sec. 10; Sheng et al. (1999) for the railway use). Derived here
    from potentials phi = A exp(-nuP z), psi = B exp(-nuS z) with sigma_zz(0) = -q,
    sigma_xz(0) = 0 (re-checked numerically by :func:`elastic_halfspace_flexibility_bc_solve`):

        G = kS^2 nuP / ( mu [ 4 kr^2 nuP nuS - (2 kr^2 - kS^2)^2 ] ),
        nuP,S = sqrt(kr^2 - kP,S^2) (branch: module docstring).

    NOTE the sign: the form kS^2 nuP / (mu [(2kr^2 - kS^2)^2 - 4 kr^2 nuP nuS]) is the UPWARD
    displacement; with z down, u down, its static limit would be negative. Checks of this
    form: Omega -> 0 gives (lam+2mu)/(2 mu (lam+mu) kr) > 0 (Boussinesq); kr = 0 gives
    -i/(rho cP Omega), the 1D radiating column (sigma_zz = -rho cP v).

    Numerics: near-static (|kS| << kr) the Rayleigh denominator F loses all digits
    (F ~ 2 kr^2 (kP^2 - kS^2) while its terms are ~4 kr^4). Multiplying by
    D = (2kr^2 - kS^2)^2 + 4 kr^2 nuP nuS gives F D = kS^2 * [Rayleigh cubic in kS^2/kr^2]
    exactly, so for |kS^2| <= kr^2 G = -nuP D / (mu cubic), free of cancellation.
    Omega < 0: conj(G(kr, |Omega|)) (real-signal symmetry, loss with sgn Omega).
    Omega = 0 and kr = 0: +inf (the integrable 1/kr static singularity).
    """
    kr = np.asarray(kr, dtype=float)
    omega = np.asarray(omega, dtype=float)
    w = np.abs(omega)
    eta = np.where(w > 0, loss_factor, 0.0)
    lamc, muc = lam * (1 + 1j * eta), mu * (1 + 1j * eta)
    G = _halfspace_positive_omega(lamc, muc, rho, kr, w)
    return np.where(omega < 0, np.conj(G), G)


def elastic_halfspace_flexibility_bc_solve(lam, mu, rho, kr, omega, loss_factor=0.0):
    """The same G by solving the 2x2 boundary-condition system numerically (scalar inputs).

    Independent route to check the closed form's algebra and sign: plane strain (x, z),
    u = grad phi + curl(psi e_y): u_x = i kr phi - d_z psi, u_z = d_z phi + i kr psi,
    phi = A e^{-nuP z}, psi = B e^{-nuS z}, sigma_zz = lam div u + 2 mu d_z u_z,
    sigma_xz = mu (d_z u_x + i kr u_z); impose sigma_zz(0) = -1, sigma_xz(0) = 0.
    """
    sgn = np.sign(omega)
    w = abs(omega)
    lamc, muc = _elastic_complex(lam, mu, loss_factor if w > 0 else 0.0)
    kP2 = rho * w * w / (lamc + 2 * muc)
    kS2 = rho * w * w / muc
    nuP = complex(_nu_radiating(kr * kr - kP2))
    nuS = complex(_nu_radiating(kr * kr - kS2))
    k = kr
    # sigma_zz(0) = [-lam kP^2 + 2 mu nuP^2] A + [-2 i mu k nuS] B
    # sigma_xz(0) = [-2 i mu k nuP] A + [-mu (nuS^2 + k^2)] B
    Mtx = np.array([[-lamc * kP2 + 2 * muc * nuP ** 2, -2j * muc * k * nuS],
                    [-2j * muc * k * nuP, -muc * (nuS ** 2 + k * k)]], dtype=complex)
    A, B = np.linalg.solve(Mtx, np.array([-1.0, 0.0], dtype=complex))
    G = -nuP * A + 1j * k * B
    return np.conj(G) if sgn < 0 else G


def rayleigh_cubic_coefficients(lam, mu):
    """Coefficients of the rationalised Rayleigh equation in xi = (cR/cS)^2, highest first.

    Rayleigh (1885); e.g. Achenbach, *Wave Propagation in Elastic Solids* (1973) eq. (5.3.8):
    (2 - xi)^2 = 4 sqrt(1 - xi) sqrt(1 - gam xi), gam = cS^2/cP^2 = mu/(lam + 2 mu);
    squaring and dividing by xi: xi^3 - 8 xi^2 + (24 - 16 gam) xi - 16 (1 - gam) = 0.
    """
    gam = mu / (lam + 2.0 * mu)
    return np.array([1.0, -8.0, 24.0 - 16.0 * gam, -16.0 * (1.0 - gam)])


def rayleigh_speed(lam, mu, rho):
    """Rayleigh speed [m/s]: the physical root of the Rayleigh cubic (numpy.roots).

    Physical root: real, 0 < xi < 1 (slower than S), and satisfying the UNsquared equation
    (squaring can add a spurious root when nu < 0.263, where all three roots are real).
    """
    gam = mu / (lam + 2.0 * mu)
    roots = np.roots(rayleigh_cubic_coefficients(lam, mu))
    best = None
    for r in roots:
        if abs(r.imag) > 1e-10 or not (0.0 < r.real < 1.0):
            continue
        xi = r.real
        res = (2 - xi) ** 2 - 4 * np.sqrt(1 - xi) * np.sqrt(1 - gam * xi)
        if abs(res) < 1e-8:
            best = xi
    if best is None:
        raise RuntimeError("no physical Rayleigh root")
    # polish on the cubic (Newton), roots() is backward stable but one step is free
    c = rayleigh_cubic_coefficients(lam, mu)
    for _ in range(3):
        best -= np.polyval(c, best) / np.polyval(np.polyder(c), best)
    return float(np.sqrt(best * mu / rho))


def rayleigh_residue(lam, mu, rho, omega):
    """Residue of G(kr, Omega) in kr at the Rayleigh pole kR = Omega/cR (undamped, Omega>0).

    G = -s nuP/(mu F(kr)), F = (2kr^2 - s)^2 - 4 kr^2 nuP nuS, so
    Res = -s nuP(kR) / (mu F'(kR)), with (d nu/d kr = kr/nu)
    F' = 8 kr (2 kr^2 - s) - 8 kr nuP nuS - 4 kr^3 (nuS/nuP + nuP/nuS).
    Real (both nu real at kR > kS). Returns (kR, Res).
    """
    cR = rayleigh_speed(lam, mu, rho)
    kR = omega / cR
    s = rho * omega ** 2 / mu
    p = rho * omega ** 2 / (lam + 2 * mu)
    nuP = np.sqrt(kR ** 2 - p)
    nuS = np.sqrt(kR ** 2 - s)
    dF = 8 * kR * (2 * kR ** 2 - s) - 8 * kR * nuP * nuS - 4 * kR ** 3 * (nuS / nuP + nuP / nuS)
    return kR, -s * nuP / (mu * dF)


# ------------------------------------------------------------------------------------------
# Moving line load (Cole & Huth 1958)
# ------------------------------------------------------------------------------------------
def moving_line_load_coefficient(lam, mu, rho, c):
    """C(c) with G(|kx|, -kx c) = C(c)/|kx| for a line load moving at subsonic 0 <= c < cR.

    Steady state in the moving frame: Omega = -kx c, so kS^2 = kx^2 c^2/cS^2 etc. and every
    nu = |kx| a with a_P,S = sqrt(1 - c^2/cP,S^2) real (c < cS < cP): G is real, even in kx and
    homogeneous of degree -1. From :func:`elastic_halfspace_flexibility`:

        C(c) = M2^2 a_P / ( mu [ 4 a_P a_S - (2 - M2^2)^2 ] ),  M2 = c/cS,

    which is Cole & Huth (1958), J. Appl. Mech. 25, 433-436, vertical displacement
    coefficient (their (1 + alpha_2^2)^2 = (2 - M2^2)^2); Fryba, *Vibration of Solids and
    Structures under Moving Loads* (1972/1999), ch. on the elastic half-space. The
    denominator is minus the Rayleigh function; C -> +inf as c -> cR.
    Evaluated as -a_P [(2 - xi)^2 + 4 a_P a_S] / (mu cubic(xi)), xi = M2^2, which at c = 0
    gives Flamant's (lam + 2 mu)/(2 mu (lam + mu)) = (1 - nu)/mu without 0/0.
    """
    c = np.asarray(c, dtype=float)
    cS2 = mu / rho
    cP2 = (lam + 2 * mu) / rho
    if np.any(c < 0) or np.any(c >= rayleigh_speed(lam, mu, rho)):
        raise ValueError("moving_line_load_coefficient needs 0 <= c < cR")
    xi = c * c / cS2
    gam = mu / (lam + 2 * mu)
    aP = np.sqrt(1 - c * c / cP2)
    aS = np.sqrt(1 - xi)
    cubic = xi ** 3 - 8 * xi ** 2 + (24 - 16 * gam) * xi - 16 * (1 - gam)
    return -aP * ((2 - xi) ** 2 + 4 * aP * aS) / (mu * cubic)


def moving_line_load_displacement_difference(P, C, x1, x2):
    """u_z(x1) - u_z(x2) = -(P C / pi) ln|x1/x2| for a line load P [N/m] (down).

    Load q(x) = P delta(x) has q^ = P/(2 pi) in the 1D Fourier pair of the README; u_z(x) =
    int (P/2pi)(C/|k|) e^{ikx} dk = (P C/pi) int_0^inf cos(kx)/k dk, divergent, but the
    difference is a Frullani integral: int_0^inf (cos k x1 - cos k x2)/k dk = ln|x2/x1|.
    At c = 0: u_z = -(P (1 - nu)/(pi mu)) ln r + const, Flamant (1892).
    """
    return -(P * C / np.pi) * np.log(np.abs(np.asarray(x1, dtype=float) / x2))


# ------------------------------------------------------------------------------------------
# Layer on a rigid base
# ------------------------------------------------------------------------------------------
def layer_on_rigid_static_flexibility(lam, mu, h, kr):
    """Static surface flexibility of an elastic layer (thickness h) bonded to a rigid base.

    Derived with sympy (scratch, not shipped): general static Fourier-domain solution
    u_z = (E + F z) e^{-kz} + (G + H z) e^{kz}, u_x = i[(A + B z) e^{-kz} + (C + D z) e^{kz}]
    (A..D fixed by Navier's equations), sigma_zz(0) = -q, sigma_xz(0) = 0, u(h) = 0. With
    t = exp(-2 kr h) (never a growing exponential), kappa = (lam + 3 mu)/(lam + mu) = 3 - 4 nu:

        G = (lam+2mu)/(2 mu (lam+mu) kr) * N / D,
        N = kappa (1 - t^2) - 4 kr h t,
        D = kappa (1 + t^2) + 2 t (kappa + 2 (kr h)^2 + 2 mu^2/(lam+mu)^2).

    (Burmister's 1945 two-layer solution with a rigid lower layer.) Limits: kr h -> inf:
    Boussinesq (lam+2mu)/(2mu(lam+mu)kr); kr h -> 0: the 1D column h/(lam + 2 mu). Written as
    G = h (lam+2mu)/(2 mu (lam+mu)) * [kappa (1-t^2)/(kr h) - 4 t] / D with 1 - t^2 =
    -expm1(-4 kr h), which is finite at kr = 0.
    """
    kr = np.asarray(kr, dtype=float)
    L = lam + mu
    kappa = (lam + 3 * mu) / L
    x = kr * h
    t = np.exp(-2 * x)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(x > 0, -np.expm1(-4 * x) / np.where(x > 0, x, 1.0), 4.0)
    N_over_x = kappa * ratio - 4 * t
    D = kappa * (1 + t * t) + 2 * t * (kappa + 2 * x * x + 2 * mu * mu / (L * L))
    return h * (lam + 2 * mu) / (2 * mu * L) * N_over_x / D


def column_on_rigid_flexibility(lam, mu, rho, h, omega, loss_factor=0.0):
    """kr = 0 dynamic flexibility of a layer on a rigid base: tan(kP h)/((lam + 2 mu) kP).

    1D column: (lam+2mu) u'' + rho Omega^2 u = 0, u(h) = 0, (lam+2mu) u'(0) = sigma_zz = -q.
    u = A sin(kP (h - z)) gives -(lam+2mu) A kP cos(kP h) = -q, u(0) = A sin(kP h):
    G = tan(kP h) / ((lam + 2 mu) kP), positive below the first resonance
    (kP h = pi/2, f = cP/(4h)); even in kP, so no branch choice; -> h/(lam+2mu) as Omega -> 0.
    Loss: lam, mu -> (1 + i eta sgn Omega); Omega < 0 gives the conjugate.
    """
    omega = np.asarray(omega, dtype=float)
    eta = loss_factor * np.sign(omega)
    M = (lam + 2 * mu) * (1 + 1j * eta)
    kP = omega * np.sqrt(rho / M)
    with np.errstate(divide="ignore", invalid="ignore"):
        G = np.tan(kP * h) / (M * kP)
    return np.where(omega == 0, h / (lam + 2 * mu) + 0j, G)


def layer_on_rigid_transfer_matrix_flexibility(lam, mu, rho, h, kr, omega, loss_factor=0.0):
    """Layer on rigid base by a numerical transfer matrix (scipy expm); scalar inputs.

    Independent route for modest kr h (expm of the growing modes loses digits beyond
    kr h ~ 10): state y = (u_x, u_z, sigma_xz, sigma_zz) with exp(i kr x), z down,
        u_x' = sigma_xz/mu - i k u_z,  u_z' = (sigma_zz - i k lam u_x)/(lam + 2 mu),
        sigma_xz' = -rho Omega^2 u_x - i k sigma_xx,  sigma_xx = i k (lam+2mu) u_x + lam u_z',
        sigma_zz' = -rho Omega^2 u_z - i k sigma_xz;
    y(h) = expm(A h) y(0), y(0) = (u_x0, u_z0, 0, -1), u(h) = 0 -> G = u_z0.
    """
    from scipy.linalg import expm

    eta = loss_factor * np.sign(omega)
    lamc, muc = _elastic_complex(lam, mu, eta)
    k = kr
    P = lamc + 2 * muc
    w2 = omega * omega
    A = np.zeros((4, 4), dtype=complex)
    # u_x'
    A[0, 1] = -1j * k
    A[0, 2] = 1 / muc
    # u_z'
    A[1, 0] = -1j * k * lamc / P
    A[1, 3] = 1 / P
    # sigma_xx = i k P u_x + lam u_z' = (i k P - i k lam^2/P) u_x + lam/P sigma_zz
    sxx_ux = 1j * k * P - 1j * k * lamc * lamc / P
    sxx_szz = lamc / P
    # sigma_xz'
    A[2, 0] = -rho * w2 - 1j * k * sxx_ux
    A[2, 3] = -1j * k * sxx_szz
    # sigma_zz'
    A[3, 1] = -rho * w2
    A[3, 2] = -1j * k
    T = expm(A * h)
    # u(h) = T[0:2, 0:2] (u_x0, u_z0) + T[0:2, 3] * (-1) = 0
    sol = np.linalg.solve(T[0:2, 0:2], T[0:2, 3])
    return complex(sol[1])


# ------------------------------------------------------------------------------------------
# Biot medium (u-w form; the README's model section)
# ------------------------------------------------------------------------------------------
def _p(medium):
    """Parameters of a BiotMedium-like object (duck-typed attributes, no poro_model import)."""
    phi = medium.porosity
    rho = (1 - phi) * medium.rho_s + phi * medium.rho_f
    return dict(lam0=medium.lambda0, mu=medium.mu, rho=rho, rf=medium.rho_f, phi=phi,
                beta=medium.beta, m=medium.m, a=medium.tortuosity, K=medium.permeability,
                eta=getattr(medium, "loss_factor", 0.0))


def biot_matrices(medium, omega):
    """(K_P, M, C) of the Biot u-w equations at Omega (frame loss (1 + i eta sgn Omega) on lam0, mu).

    K_P = [[lam0 + 2mu + m beta^2, m beta], [m beta, m]], M = [[rho, rho_f],
    [rho_f, a rho_f/phi]], C = [[0, 0], [0, 1/K]]  (seed eqs. (14)-(16) corrected).
    """
    q = _p(medium)
    f = 1 + 1j * q["eta"] * np.sign(omega)
    lam0, mu = q["lam0"] * f, q["mu"] * f
    m, b = q["m"], q["beta"]
    KP = np.array([[lam0 + 2 * mu + m * b * b, m * b], [m * b, m]], dtype=complex)
    M = np.array([[q["rho"], q["rf"]], [q["rf"], q["a"] * q["rf"] / q["phi"]]], dtype=complex)
    C = np.array([[0, 0], [0, 1 / q["K"]]], dtype=complex)
    return KP, M, C


def biot_dispersion_determinant(medium, omega, k):
    """det[k^2 K_P - Omega^2 M + i Omega C] written out (Biot u-w equations); k may be an array.

    = (k^2 H - W^2 rho)(k^2 m - W^2 a rho_f/phi + i W/K) - (k^2 m beta - W^2 rho_f)^2,
    H = lam0 + 2 mu + m beta^2, W = Omega.
    """
    KP, M, C = biot_matrices(medium, omega)
    k2 = np.asarray(k, dtype=complex) ** 2
    w = omega
    a11 = k2 * KP[0, 0] - w * w * M[0, 0] + 1j * w * C[0, 0]
    a12 = k2 * KP[0, 1] - w * w * M[0, 1] + 1j * w * C[0, 1]
    a22 = k2 * KP[1, 1] - w * w * M[1, 1] + 1j * w * C[1, 1]
    return a11 * a22 - a12 * a12


def biot_determinant_scale(medium, omega, k):
    """Size of the determinant's terms: (|k^2 H| + |W^2 rho|)(|k^2 m| + |W^2 m_w| + |W/K|)
    + (|k^2 m beta| + |W^2 rho_f|)^2. |det| / scale is the relative residual."""
    KP, M, C = biot_matrices(medium, omega)
    k2 = np.abs(np.asarray(k, dtype=complex) ** 2)
    w2 = omega * omega
    t11 = k2 * abs(KP[0, 0]) + w2 * abs(M[0, 0])
    t22 = k2 * abs(KP[1, 1]) + w2 * abs(M[1, 1]) + abs(omega) * abs(C[1, 1])
    t12 = k2 * abs(KP[0, 1]) + w2 * abs(M[0, 1])
    return t11 * t22 + t12 * t12


def gassmann_speeds(medium):
    """Low-frequency (Omega K -> 0) speeds: fast P sqrt((lam0 + m beta^2 + 2 mu)/rho), S sqrt(mu/rho).

    Gassmann (1951); Biot (1956) low-frequency limit: the fluid moves with the frame.
    """
    q = _p(medium)
    H = q["lam0"] + q["m"] * q["beta"] ** 2 + 2 * q["mu"]
    return np.sqrt(H / q["rho"]), np.sqrt(q["mu"] / q["rho"])


def biot_fast_wave_k2_low_frequency(medium, omega):
    """Fast-wave k^2 to first order in Omega K, and the size of the next term (sympy, scratch).

    Put k^2 = W^2 x in det/W^3 = (xH - rho)(W (x m - m_w) + i/K) - W (x m beta - rho_f)^2 = 0
    and expand x = x0 + W x1 + W^2 x2: x0 = rho/H,
    x1/x0 = -i K (beta m rho - H rho_f)^2 / (H^2 rho),
    x2/x0 = -K^2 (beta m rho - H rho_f)^2 (H^2 m_w - 2 H beta m rho_f - H m rho
            + 2 beta^2 m^2 rho) / (H^4 rho).
    Returns (k2_gassmann, k2_first_order, |x2/x0| W^2) (undamped frame).
    """
    q = _p(medium)
    H = q["lam0"] + 2 * q["mu"] + q["m"] * q["beta"] ** 2
    rho, rf, m, b, K = q["rho"], q["rf"], q["m"], q["beta"], q["K"]
    mw = q["a"] * rf / q["phi"]
    x0 = rho / H
    r1 = -1j * K * (b * m * rho - H * rf) ** 2 / (H * H * rho)
    r2 = -K * K * (b * m * rho - H * rf) ** 2 * (H * H * mw - 2 * H * b * m * rf - H * m * rho
                                                 + 2 * b * b * m * m * rho) / (H ** 4 * rho)
    w = omega
    return w * w * x0, w * w * x0 * (1 + w * r1), abs(r2) * w * w


def biot_shear_k2_low_frequency(medium, omega):
    """k_S^2 = (W^2/mu)(rho - rho_f^2/(m_w - i/(W K))) = (W^2 rho/mu)(1 - i W K rho_f^2/rho + O((W K m_w)^2 ...)).

    Returns (W^2 rho/mu, first-order value)."""
    q = _p(medium)
    w = omega
    k0 = w * w * q["rho"] / q["mu"]
    return k0, k0 * (1 - 1j * w * q["K"] * q["rf"] ** 2 / q["rho"])


def biot_consolidation_coefficient(medium):
    """D = K m (lam0 + 2 mu)/(lam0 + m beta^2 + 2 mu) [m^2/s] (Biot 1941 consolidation)."""
    q = _p(medium)
    return q["K"] * q["m"] * (q["lam0"] + 2 * q["mu"]) / (q["lam0"] + q["m"] * q["beta"] ** 2 + 2 * q["mu"])


def biot_slow_wave_k2_diffusive(medium, omega):
    """Slow-wave k^2 ~ -i W/D (diffusion), with the first-order correction in W K.

    k^2 = W y, (yH - W rho)(y m - W m_w + i/K) - (y m beta - W rho_f)^2 = 0; at W = 0:
    y0 = -i H/(K m (lam0 + 2 mu)) = -i/D; first order (sympy, scratch):
    y1/y0 = i K (H^2 m_w - 2 H beta m rho_f + beta^2 m^2 rho)/H^2.
    Returns (k2_diffusive, k2_first_order, relative first-order size |W y1/y0|).
    """
    q = _p(medium)
    H = q["lam0"] + 2 * q["mu"] + q["m"] * q["beta"] ** 2
    rho, rf, m, b, K = q["rho"], q["rf"], q["m"], q["beta"], q["K"]
    mw = q["a"] * rf / q["phi"]
    D = biot_consolidation_coefficient(medium)
    r1 = 1j * K * (H * H * mw - 2 * H * b * m * rf + b * b * m * m * rho) / (H * H)
    k0 = -1j * omega / D
    return k0, k0 * (1 + omega * r1), abs(omega * r1)


def biot_inviscid_speeds(medium):
    """Biot's high-frequency (inviscid, 1/K -> 0) P speeds: v^2 = eigenvalues of M^-1 K_P.

    det[k^2 K_P - W^2 M] = 0 <=> det[K_P - v^2 M] = 0, v = W/k (Biot 1956 part II high-frequency
    limit without the viscous correction). Solved as a generalized symmetric eigenproblem
    (scipy.linalg.eigh), not by the quadratic formula. Returns (v_fast, v_slow).
    """
    from scipy.linalg import eigh

    KP, M, _ = biot_matrices(_Undamped(medium), 1.0)
    v2 = eigh(KP.real, M.real, eigvals_only=True)
    return float(np.sqrt(v2.max())), float(np.sqrt(v2.min()))


def biot_shear_speed_high_frequency(medium):
    """sqrt(mu / (rho - rho_f^2 phi/(a rho_f))) = sqrt(mu/(rho - phi rho_f/a)) (inviscid S)."""
    q = _p(medium)
    return np.sqrt(q["mu"] / (q["rho"] - q["rf"] ** 2 * q["phi"] / (q["a"] * q["rf"])))


class _Undamped:
    def __init__(self, medium):
        self.__dict__.update({k: getattr(medium, k) for k in (
            "lambda0", "mu", "rho_s", "rho_f", "porosity", "beta", "m", "tortuosity", "permeability")})
        self.loss_factor = 0.0
