"""The reference formulas of tests/analytic.py checked against each other and quadrature.

These tests do not touch the code under test (no poro_model import except none at all): they
make sure the expected values used by the other test files are themselves right.
"""

import analytic as A
import numpy as np
import pytest
from scipy import integrate

# Section 4.1 drained frame (seed paper) and a few other Poisson ratios.
LAM, MU, RHO = 2.33e8, 1.0e8, 1489.6
MEDIA = [
    (LAM, MU, RHO),                 # nu = 0.35
    (0.0, 5e7, 1800.0),             # nu = 0
    (-0.3 * 4e7, 4e7, 2000.0),      # nu < 0 (three real cubic roots)
    (2.0e9, 3e7, 1900.0),           # nu ~ 0.49, nearly incompressible
]


# ---------------------------------------------------------------- statics -----------------
@pytest.mark.parametrize("a,b", [(0.15, 0.15), (0.5, 0.1), (1.0, 3.0)])
@pytest.mark.parametrize("where", ["centre", "corner"])
def test_love_rectangle_vs_boussinesq_dblquad(a, b, where):
    """Love's closed form equals Boussinesq's point solution integrated over the rectangle."""
    q = 1.0e4
    lam, mu = LAM, MU
    if where == "centre":
        # four a x b quadrants sharing the observation point as a corner
        val, err = integrate.dblquad(
            lambda y, x: A.boussinesq_point_displacement(q, np.hypot(x, y), lam, mu),
            0.0, a, 0.0, b, epsabs=0, epsrel=1e-11)
        num = 4 * val
    else:
        val, err = integrate.dblquad(
            lambda y, x: A.boussinesq_point_displacement(q, np.hypot(x, y), lam, mu),
            0.0, 2 * a, 0.0, 2 * b, epsabs=0, epsrel=1e-11)
        num = val
    ref = A.love_rectangle_static(q, a, b, lam, mu, where=where)
    # quadrature asked for 1e-11 relative; the 1/r corner singularity is integrable and
    # QUADPACK meets ~1e-10; 1e-8 leaves margin but would catch any factor / log error.
    assert num == pytest.approx(ref, rel=1e-8)


def test_love_centre_is_twice_corner_for_any_rectangle():
    """Homogeneity: corner of 2a x 2b = I(2a, 2b) = 2 I(a, b) = centre / 2 (exact algebra)."""
    for a, b in [(0.15, 0.15), (0.2, 1.3)]:
        c = A.love_rectangle_static(1.0, a, b, LAM, MU, "centre")
        k = A.love_rectangle_static(1.0, a, b, LAM, MU, "corner")
        assert k == pytest.approx(c / 2, rel=1e-14)  # rounding only


@pytest.mark.parametrize("a,b", [(0.15, 0.15), (0.4, 0.1)])
def test_love_centre_via_wavenumber_integral_checks_fourier_pair(a, b):
    """u(0) = int int q^ G dkx dky with q^ = (1/4pi^2) q 4ab sinc sinc and G = (1-nu)/(mu kr).

    In polar coordinates the k-integral is exact (int_0^inf sin(A k) sin(B k)/k^2 dk =
    pi min(A, B)/2), leaving u(0) = (2 q a b (1-nu)/(pi mu)) int_0^{pi/2} dth / max(a cos, b sin).
    This checks the 1/(4 pi^2) of the README's Fourier pair together with the static kernel.
    """
    q = 1.0e4
    nu = LAM / (2 * (LAM + MU))
    def f(th):
        return 1.0 / max(a * np.cos(th), b * np.sin(th))
    th_c = np.arctan2(a, b)  # kink
    v = integrate.quad(f, 0, th_c, epsrel=1e-13)[0] + integrate.quad(f, th_c, np.pi / 2, epsrel=1e-13)[0]
    u = 2 * q * a * b * (1 - nu) / (np.pi * MU) * v
    assert u == pytest.approx(A.love_rectangle_static(q, a, b, LAM, MU), rel=1e-11)  # smooth quad


# ---------------------------------------------------------------- half-space ---------------
@pytest.mark.parametrize("lam,mu,rho", MEDIA)
def test_halfspace_closed_form_vs_bc_solve(lam, mu, rho):
    """Closed-form Lamb kernel = numerical 2x2 boundary-condition solve (away from near-static)."""
    cS = np.sqrt(mu / rho)
    for kr in [0.0, 0.05, 0.5, 1.0, 2.0, 7.0]:
        for w in [-400.0, -30.0, 30.0, 100.0, 400.0]:
            for eta in [0.0, 0.05]:
                if kr > 0 and abs(w) / (kr * cS) < 1e-2:
                    continue  # the BC solve itself loses ~(kr cS/w)^2 eps there
                if eta == 0 and kr > 0:
                    kR = abs(w) / A.rayleigh_speed(lam, mu, rho)
                    if abs(kr - kR) < 1e-3 * kR:
                        continue
                g1 = A.elastic_halfspace_flexibility(lam, mu, rho, kr, w, eta)
                g2 = A.elastic_halfspace_flexibility_bc_solve(lam, mu, rho, kr, w, eta)
                # two double-precision routes; the 2x2 solve's condition number is at most
                # ~1e4 here -> agreement to 1e-10 relative
                assert abs(g1 - g2) <= 1e-10 * abs(g2), (kr, w, eta, g1, g2)


@pytest.mark.parametrize("lam,mu,rho", MEDIA)
def test_halfspace_static_limit_and_sign(lam, mu, rho):
    """Omega -> 0: G -> (lam+2mu)/(2mu(lam+mu)kr) > 0, deviation O((Omega/(kr cS))^2)."""
    cS = np.sqrt(mu / rho)
    for kr in [1e-3, 1.0, 1e3]:
        g0 = A.static_halfspace_flexibility(lam, mu, kr)
        assert g0 > 0
        assert A.elastic_halfspace_flexibility(lam, mu, rho, kr, 0.0) == pytest.approx(g0, rel=1e-14)
        for r in [1e-6, 1e-3]:
            w = r * kr * cS
            g = A.elastic_halfspace_flexibility(lam, mu, rho, kr, w)
            # leading correction is a few r^2 (Taylor of nu's): allow 10 r^2 + rounding
            assert abs(g - g0) <= (10 * r * r + 1e-14) * g0
        # and the deviation is really O(r^2), not zero: at r = 1e-1 it exceeds r^2/10
        w = 0.1 * kr * cS
        assert abs(A.elastic_halfspace_flexibility(lam, mu, rho, kr, w) - g0) > 1e-3 * g0


def test_halfspace_kr0_is_radiating_column():
    """kr = 0: G = -i/(rho cP Omega) (1D outgoing P wave) and conj for Omega < 0."""
    cP = np.sqrt((LAM + 2 * MU) / RHO)
    for w in [1.0, 100.0, 1e4]:
        g = A.elastic_halfspace_flexibility(LAM, MU, RHO, 0.0, w)
        assert g == pytest.approx(-1j / (RHO * cP * w), rel=1e-14)   # exact algebra, rounding
        gm = A.elastic_halfspace_flexibility(LAM, MU, RHO, 0.0, -w)
        assert gm == pytest.approx(1j / (RHO * cP * w), rel=1e-14)


def test_halfspace_radiation_sign_energy():
    """Power into an undamped half-space is >= 0: Re(q^* v) = Re(i Omega G) |q|^2 >= 0,
    i.e. Im G <= 0 for Omega > 0 (and >= 0 for Omega < 0); G real where all waves evanesce."""
    cP = np.sqrt((LAM + 2 * MU) / RHO)
    w = 300.0
    kP = w / cP
    kS = w / np.sqrt(MU / RHO)
    kr = np.linspace(0, 3 * kS, 301)
    g = A.elastic_halfspace_flexibility(LAM, MU, RHO, kr, w)
    assert np.all(g.imag[kr < kS] < 0)   # radiating; strictly, not rounding
    assert np.all(g.imag[kr > kS * 1.001] == 0)   # evanescent: exactly real
    gm = A.elastic_halfspace_flexibility(LAM, MU, RHO, kr, -w)
    assert np.all(gm.imag[kr < kS] > 0)
    assert kP < kS


@pytest.mark.parametrize("lam,mu,rho", MEDIA)
def test_rayleigh_speed_cubic_vs_bisection_of_unsquared(lam, mu, rho):
    """numpy.roots of the cubic = bisection on the unsquared Rayleigh function, and the
    Viktorov approximation (0.87 + 1.12 nu)/(1 + nu) to its stated ~0.5 % (nu >= 0)."""
    from scipy.optimize import brentq
    gam = mu / (lam + 2 * mu)
    def f(xi):
        return (2 - xi) ** 2 - 4 * np.sqrt(1 - xi) * np.sqrt(1 - gam * xi)
    xi = brentq(f, 0.3, 0.999999, xtol=1e-15, rtol=1e-15)
    cS = np.sqrt(mu / rho)
    cR = A.rayleigh_speed(lam, mu, rho)
    assert cR == pytest.approx(np.sqrt(xi) * cS, rel=1e-12)  # two root finders, both to eps
    nu = lam / (2 * (lam + mu))
    if nu >= 0:  # Viktorov's fit is stated for 0 <= nu <= 0.5
        assert cR / cS == pytest.approx((0.87 + 1.12 * nu) / (1 + nu), rel=6e-3)


@pytest.mark.parametrize("lam,mu,rho", MEDIA[:2])
def test_rayleigh_residue_vs_closed_form(lam, mu, rho):
    """The residue formula matches (G(kR+d) - G(kR-d)) d / 2 = Res + O(d^2)."""
    w = 250.0
    kR, res = A.rayleigh_residue(lam, mu, rho, w)
    # distance (relative to kR) to the nearest other singularity, the S branch point: the
    # Laurent series converges within it, so the O(d^2) term is ~ (d / gap)^2
    gap = 1 - (w / np.sqrt(mu / rho)) / kR
    for d in [1e-3, 1e-4, 1e-5]:
        gp = A.elastic_halfspace_flexibility(lam, mu, rho, kR * (1 + d), w)
        gm = A.elastic_halfspace_flexibility(lam, mu, rho, kR * (1 - d), w)
        est = (gp - gm) * kR * d / 2
        # O((d/gap)^2) truncation (measured ~0.08 (d/gap)^2 for nu = 0.35) + rounding
        # ~eps/d from evaluating F ~ F' kR d by cancellation
        assert abs(est - res) <= ((d / gap) ** 2 + 1e-13 / d) * abs(res)


# ---------------------------------------------------------------- moving line load ----------
@pytest.mark.parametrize("lam,mu,rho", MEDIA)
def test_line_load_coefficient_flamant_limit(lam, mu, rho):
    """C(0) = (lam+2mu)/(2mu(lam+mu)) = (1-nu)/mu (Flamant) and C increases to +inf at cR."""
    nu = lam / (2 * (lam + mu))
    C0 = A.moving_line_load_coefficient(lam, mu, rho, 0.0)
    assert C0 == pytest.approx((lam + 2 * mu) / (2 * mu * (lam + mu)), rel=1e-14)
    assert C0 == pytest.approx((1 - nu) / mu, rel=1e-14)
    cR = A.rayleigh_speed(lam, mu, rho)
    c = np.linspace(0, cR * (1 - 1e-6), 200)
    C = A.moving_line_load_coefficient(lam, mu, rho, c)
    assert np.all(np.diff(C) > 0)
    assert C[-1] > 1e3 * C0   # pole at cR: C ~ 1/(cR - c)
    with pytest.raises(ValueError):
        A.moving_line_load_coefficient(lam, mu, rho, cR * 1.0001)


@pytest.mark.parametrize("lam,mu,rho", MEDIA[:2])
def test_line_load_coefficient_is_homogeneous_kernel(lam, mu, rho):
    """|kx| G(|kx|, -kx c) = C(c) for both signs of kx and several |kx| (exact homogeneity),
    with G from the independent BC solve."""
    cR = A.rayleigh_speed(lam, mu, rho)
    for frac in [0.1, 0.5, 0.9, 0.99]:
        c = frac * cR
        C = A.moving_line_load_coefficient(lam, mu, rho, c)
        for kx in [-3.0, -0.2, 0.2, 1.0, 40.0]:
            g = A.elastic_halfspace_flexibility_bc_solve(lam, mu, rho, abs(kx), -kx * c)
            # the BC solve's conditioning grows like 1/(cR - c) near the pole: 1e-9 at 0.99 cR
            assert abs(abs(kx) * g - C) <= 1e-9 * C


def test_line_load_log_difference_vs_fourier_quadrature():
    """u(x1) - u(x2) = (P C/pi) int_0^inf (cos k x1 - cos k x2)/k dk computed by QAWF
    quadrature equals -(P C/pi) ln|x1/x2| (the 1/pi factor of the 1D pair)."""
    P, C = 1e5, A.moving_line_load_coefficient(LAM, MU, RHO, 150.0)
    x1, x2 = 0.7, 2.3
    # split: [0, 1] regular integrand (removable at 0), [1, inf) Fourier-weighted tails
    def f(k):
        return (np.cos(k * x1) - np.cos(k * x2)) / k if k > 0 else 0.0
    head = integrate.quad(f, 0, 1, epsabs=1e-14, limit=200)[0]
    t1 = integrate.quad(lambda k: 1 / k, 1, np.inf, weight="cos", wvar=x1)[0]
    t2 = integrate.quad(lambda k: 1 / k, 1, np.inf, weight="cos", wvar=x2)[0]
    val = P * C / np.pi * (head + t1 - t2)
    ref = A.moving_line_load_displacement_difference(P, C, x1, x2)
    assert val == pytest.approx(ref, rel=1e-8)   # QAWF tails ~1e-10


# ---------------------------------------------------------------- layer on rigid base -------
@pytest.mark.parametrize("lam,mu,rho", MEDIA)
def test_static_layer_kernel_vs_transfer_matrix(lam, mu, rho):
    """Closed-form static layer kernel = numerical expm transfer matrix, kr h in [1e-3, 8]."""
    h = 2.0
    for x in [1e-3, 0.03, 0.3, 1.0, 3.0, 8.0]:
        g = A.layer_on_rigid_static_flexibility(lam, mu, h, x / h)
        t = A.layer_on_rigid_transfer_matrix_flexibility(lam, mu, rho, h, x / h, 0.0)
        # expm of modes growing like e^{kh}: ~eps e^{2 kh} at kh = 8 -> 1e-8 is the honest bound
        assert abs(g - t) <= 1e-8 * abs(g), (x, g, t)


@pytest.mark.parametrize("lam,mu,rho", MEDIA)
def test_static_layer_kernel_limits(lam, mu, rho):
    """kh -> 0: G/col = 1 + c2 (kh)^2 + O(kh^4), c2 = lam (lam - mu)/(3 mu (lam + 2 mu))
    (sympy series of the exact kernel, scratch); kh -> inf: Boussinesq with error
    ~ -(4/kappa) (kh)^2 e^{-2kh} (leading term of N/D in t); finite at kr = 0, no overflow."""
    h = 3.0
    col = h / (lam + 2 * mu)
    c2 = lam * (lam - mu) / (3 * mu * (lam + 2 * mu))
    assert A.layer_on_rigid_static_flexibility(lam, mu, h, 0.0) == pytest.approx(col, rel=1e-15)
    for x in [1e-6, 1e-3, 1e-2]:
        g = A.layer_on_rigid_static_flexibility(lam, mu, h, x / h)
        # next term O(x^4) (coefficient O(c2^2 + 1)) plus rounding of the t-form (~1e-15/x
        # from expm1/x is absent; ~1e-15 from the sums)
        assert abs(g / col - 1 - c2 * x * x) <= 10 * (1 + c2 * c2) * x ** 4 + 1e-14
    kappa = (lam + 3 * mu) / (lam + mu)
    for x in [5.0, 20.0, 100.0, 1e3, 1e5]:
        with np.errstate(over="raise", invalid="raise", divide="raise"):
            g = A.layer_on_rigid_static_flexibility(lam, mu, h, x / h)
        hs = A.static_halfspace_flexibility(lam, mu, x / h)
        lead = -(4 / kappa) * x * x * np.exp(-2 * x)
        # next order is O(x e^{-2x}) relative to hs, i.e. lead * O(1/x)
        assert abs(g / hs - 1 - lead) <= 10 * abs(lead) / x + 1e-14
    # monotone between the limits: thicker layer (or smaller kr) is softer per kr... G*kr
    # increases from 0 (column) to the half-space constant
    x = np.logspace(-3, 3, 61)
    gk = A.layer_on_rigid_static_flexibility(lam, mu, h, x / h) * x / h
    assert np.all(np.diff(gk) > -1e-15 * gk[-1])


def test_column_formula_vs_transfer_matrix_and_limit():
    """tan(kP h)/((lam+2mu) kP) = expm transfer matrix at kr = 0 (and tiny kr), with loss."""
    h = 5.0
    for w in [10.0, 200.0, 900.0, -200.0]:
        for eta in [0.0, 0.1]:
            g = complex(A.column_on_rigid_flexibility(LAM, MU, RHO, h, w, eta))
            t = A.layer_on_rigid_transfer_matrix_flexibility(LAM, MU, RHO, h, 0.0, w, eta)
            assert abs(g - t) <= 1e-10 * abs(g)   # kP h <= ~2.3*pi: mild expm growth (oscill.)
    g = complex(A.column_on_rigid_flexibility(LAM, MU, RHO, h, 1e-4))
    assert g == pytest.approx(h / (LAM + 2 * MU), rel=1e-10)   # O((kP h)^2) ~ 1e-13


def test_dynamic_layer_transfer_matrix_tends_to_static_kernel():
    """The two layer routes meet at Omega -> 0 for kr > 0 (dynamic TM vs static closed form)."""
    h = 2.0
    for kr in [0.1, 1.0, 3.0]:
        t = A.layer_on_rigid_transfer_matrix_flexibility(LAM, MU, RHO, h, kr, 1e-3)
        g = A.layer_on_rigid_static_flexibility(LAM, MU, h, kr)
        assert abs(t - g) <= 1e-9 * g   # inertia O((Omega h/cS)^2) ~ 1e-10; expm ~ 1e-12


# ---------------------------------------------------------------- Biot references ----------
class _Soil:
    """Section 4.1 soil as a plain object (the references duck-type BiotMedium)."""
    lambda0, mu, rho_s, rho_f, porosity, beta, m, tortuosity = 2.33e8, 1e8, 1816.0, 1000.0, 0.4, 1.0, 5.56e9, 1.0

    def __init__(self, K, loss_factor=0.0):
        self.permeability = K
        self.loss_factor = loss_factor


def test_biot_low_frequency_expansions_vs_determinant():
    """The sympy expansions (fast P, slow P) are roots of the written-out determinant to the
    order claimed: residual |det|/scale at the first-order value is O(next term)."""
    soil = _Soil(1e-9)
    for f in [0.01, 0.1, 1.0]:
        w = 2 * np.pi * f
        k0, k1, r2 = A.biot_fast_wave_k2_low_frequency(soil, w)
        def rel(k2, w=w):
            k = np.sqrt(k2)
            return abs(A.biot_dispersion_determinant(soil, w, k)) / A.biot_determinant_scale(soil, w, k)
        assert rel(k1) < rel(k0) or rel(k0) < 1e-15
        s0, s1, r1 = A.biot_slow_wave_k2_diffusive(soil, w)
        assert rel(s1) < rel(s0)


def test_biot_inviscid_speeds_vs_quadratic():
    """eigh-based inviscid speeds satisfy det[K_P - v^2 M] = 0 (quadratic in v^2)."""
    soil = _Soil(1.0)
    vf, vs = A.biot_inviscid_speeds(soil)
    KP, M, _ = A.biot_matrices(soil, 1.0)
    for v in (vf, vs):
        d = np.linalg.det(KP.real - v * v * M.real)
        assert abs(d) <= 1e-12 * abs(KP[0, 0] * KP[1, 1]).real
    assert vf > vs > 0
