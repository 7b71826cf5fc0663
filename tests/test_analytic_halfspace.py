"""poro_model.ground.stiffness.surface_flexibility on half-spaces vs the independent references."""

import analytic as A
import numpy as np
import pytest

from poro_model.ground import stiffness
from poro_model.ground.layers import Ground, Layer
from poro_model.ground.materials import BiotMedium, ElasticMedium

surface_flexibility = stiffness.surface_flexibility

LAM, MU, RHO = 2.33e8, 1e8, 1489.6           # section 4.1 frame, rho of the saturated soil
SOIL = dict(lambda0=2.33e8, mu=1e8, rho_s=1816.0, rho_f=1000.0, porosity=0.4, beta=1.0,
            m=5.56e9, tortuosity=1.0)
CS = np.sqrt(MU / RHO)


def biot(K, eta=0.0):
    return BiotMedium(permeability=K, loss_factor=eta, **SOIL)


def G_code(medium, kr, w, layers=()):
    return np.asarray(surface_flexibility(Ground(tuple(layers), medium), kr, w))


def relerr(a, b):
    return np.abs(a - b) / np.abs(b)


KR = np.array([0.0, 1e-3, 0.1, 0.5, 1.0, 1.5, 2.0, 3.0, 10.0, 100.0])
OM = np.array([-2 * np.pi * 64, -50.0, -1e-3, 0.0, 1e-3, 50.0, 2 * np.pi * 64, 2000.0])


def _grid(lam, mu, rho, eta):
    kr, w = np.meshgrid(KR, OM, indexing="ij")
    keep = ~((kr == 0) & (w == 0))
    if eta == 0:   # stay off the undamped Rayleigh pole, where G itself is ill-conditioned
        kR = np.abs(w) / A.rayleigh_speed(lam, mu, rho)
        keep &= ~(np.abs(kr - kR) < 1e-3 * kR)
    return kr[keep], w[keep]


@pytest.mark.parametrize("eta", [0.0, 0.05])
@pytest.mark.parametrize("lam,mu,rho", [(LAM, MU, RHO), (0.0, 5e7, 1800.0), (2e9, 3e7, 1900.0)])
def test_elastic_halfspace_vs_lamb_closed_form(lam, mu, rho, eta):
    """Grid of (kr, Omega) incl. Omega < 0, Omega = 0, kr = 0 (not both), near-static
    |Omega|/(kr cS) down to 1e-8, with and without loss. The reference is accurate to a few eps
    (cancellation-free form); 1e-9 allows the code's exact-stiffness arithmetic a condition
    number up to ~1e6 (e.g. the confluent fast-P/S basis near the static limit)."""
    kr, w = _grid(lam, mu, rho, eta)
    med = ElasticMedium(lam, mu, rho, loss_factor=eta)
    ref = A.elastic_halfspace_flexibility(lam, mu, rho, kr, w, eta)
    got = G_code(med, kr, w)
    err = relerr(got, ref)
    bad = err > 1e-9
    assert not bad.any(), list(zip(kr[bad], w[bad], got[bad], ref[bad], err[bad]))


@pytest.mark.parametrize("ratio", [1e-8, 1e-6, 1e-4, 1e-2])
def test_elastic_halfspace_near_static(ratio):
    """Omega = ratio * kr * cS: naive Lamb formulas lose ~log10(1/ratio^2) digits here; the
    reference does not (F D = kS^2 * cubic). Also against the static value: the deviation is
    O(ratio^2) (<= 10 ratio^2, see test_analytic_refs)."""
    med = ElasticMedium(LAM, MU, RHO)
    kr = np.array([1e-2, 1.0, 50.0])
    w = ratio * kr * CS
    ref = A.elastic_halfspace_flexibility(LAM, MU, RHO, kr, w)
    got = G_code(med, kr, w)
    assert np.all(relerr(got, ref) < 1e-9), (got, ref)
    assert np.all(relerr(got, A.static_halfspace_flexibility(LAM, MU, kr)) < 10 * ratio ** 2 + 1e-12)


def test_static_halfspace_kr0_is_inf_and_static_value():
    """Contract: Omega = 0, kr = 0 returns +inf; Omega = 0, kr > 0 Boussinesq (rel 1e-12)."""
    med = ElasticMedium(LAM, MU, RHO)
    assert np.isposinf(np.real(G_code(med, 0.0, 0.0)))
    kr = np.logspace(-4, 4, 9)
    assert np.all(relerr(G_code(med, kr, 0.0), A.static_halfspace_flexibility(LAM, MU, kr)) < 1e-12)


def test_elastic_halfspace_kr0_radiating_column():
    """kr = 0: G = -i/(rho cP Omega) (outgoing 1D P wave); catches a wrong radiation branch."""
    med = ElasticMedium(LAM, MU, RHO)
    cP = np.sqrt((LAM + 2 * MU) / RHO)
    w = np.array([-500.0, -1.0, 1.0, 500.0])
    assert np.all(relerr(G_code(med, 0.0, w), -1j / (RHO * cP * w)) < 1e-12)


def test_rayleigh_pole():
    """G has a simple pole at kr = Omega/cR (undamped): the symmetric estimate
    (G(kR+d) - G(kR-d)) d/2 -> residue with error (d/gap)^2 (gap = 1 - kS/kR, the distance to
    the S branch point); and |G| (kr - kR) stays ~ constant (|G| grows like 1/|kr - kR|)."""
    med = ElasticMedium(LAM, MU, RHO)
    w = 2 * np.pi * 64
    kR, res = A.rayleigh_residue(LAM, MU, RHO, w)
    gap = 1 - (w / CS) / kR
    for d in [1e-4, 1e-6]:
        gp = complex(G_code(med, kR * (1 + d), w))
        gm = complex(G_code(med, kR * (1 - d), w))
        est = (gp - gm) * kR * d / 2
        # truncation (d/gap)^2 + the code's rounding amplified by 1/d (eps * 1e3 / d)
        assert abs(est - res) <= ((d / gap) ** 2 + 1e-12 / d) * abs(res), (d, est, res)
        assert abs(gp) * kR * d == pytest.approx(abs(res), rel=10 * d / gap)
    # the pole is at the reference cR, not elsewhere: 1 % off cR the growth is absent
    g_off = complex(G_code(med, kR * 1.01, w))
    assert abs(g_off) * kR * 1e-6 < 1e-3 * abs(res)


@pytest.mark.parametrize("eta", [0.0, 0.05])
def test_real_signal_symmetry(eta):
    """G(kr, -Omega) = conj(G(kr, Omega)) for elastic with loss and for Biot (to 1e-12: both
    sides are computed independently by the code, so only its rounding differs)."""
    kr = np.array([0.0, 0.3, 1.0, 2.0, 30.0])
    for med in (ElasticMedium(LAM, MU, RHO, loss_factor=eta), biot(1e-9, eta), biot(1e-6, eta)):
        for w in [1e-2, 10.0, 2 * np.pi * 64, 3000.0]:
            gp = G_code(med, kr, w)
            gm = G_code(med, kr, -w)
            assert np.all(np.abs(gm - np.conj(gp)) <= 1e-12 * np.abs(gp)), (med, w)


@pytest.mark.parametrize("frac", [0.1, 0.5, 0.8, 0.95])
def test_moving_line_load_coefficient(frac):
    """|kx| G(|kx|, -kx c) = C(c) (Cole & Huth) for c < cR, both signs of kx, over 4 decades of
    |kx| (homogeneity of degree -1). The BC-solve check in test_analytic_refs shows the
    closed form to 1e-12; the code gets 1e-9 (same conditioning argument as the grid test,
    with 1/(1 - c/cR) growth near cR)."""
    med = ElasticMedium(LAM, MU, RHO)
    c = frac * A.rayleigh_speed(LAM, MU, RHO)
    C = A.moving_line_load_coefficient(LAM, MU, RHO, c)
    kx = np.array([-100.0, -3.0, -0.01, 0.01, 1.0, 3.0, 100.0])
    g = G_code(med, np.abs(kx), -kx * c)
    assert np.all(np.abs(np.abs(kx) * g - C) <= 1e-9 / (1 - frac) * C), (np.abs(kx) * g, C)


# ---------------------------------------------------------------- Biot limits --------------
def _slow_k(med, w):
    return abs(med.body_wavenumbers(w)["P_slow"])


def undrained_bound(med, kr, w, factor=3.0):
    """A-priori size of the drained-surface boundary layer's effect (see the test docstring)."""
    H_u = med.lambda_u + 2 * med.mu
    H_d = med.lambda0 + 2 * med.mu
    kP = abs(med.body_wavenumbers(w)["P_fast"])
    return factor * (H_u / H_d) * np.maximum(kr, kP) / _slow_k(med, w)


@pytest.mark.parametrize("w", [2 * np.pi * 1.0, 2 * np.pi * 64])
def test_biot_halfspace_undrained_limit(w):
    """K -> 0: the Biot half-space -> undrained elastic (lam_u = lam0 + m beta^2, rho).

    Expected deviation: the drained surface (p = 0) leaves a pore-pressure boundary layer of
    depth delta = 1/|k_slow| = sqrt(D/Omega) in which the frame works drained (modulus
    H_d = lam0 + 2mu instead of H_u = lam_u + 2mu). The compliance it adds, ~delta/H_d, relative
    to the undrained ~1/(H_u k), gives a relative deviation ~ (H_u/H_d) k delta with
    k = max(kr, |kP|) (H_u/H_d = 13.8 for this soil). Tolerance: 3x that estimate (the bulk
    correction W K rho ~ 1e-9 is far below). Also checks the boundary-layer scaling:
    100x smaller K -> deviation 10x smaller (accepted 5..20)."""
    kr = np.array([0.0, 0.1, 1.0, 3.0, 10.0])
    lam_u = SOIL["lambda0"] + SOIL["m"] * SOIL["beta"] ** 2
    rho = biot(1e-14).rho
    ref = A.elastic_halfspace_flexibility(lam_u, SOIL["mu"], rho, kr, w)
    devs = {}
    for K in (1e-12, 1e-14):
        med = biot(K)
        got = G_code(med, kr, w)
        bound = undrained_bound(med, kr, w) + 1e-10
        dev = relerr(got, ref)
        assert np.all(dev <= bound), (K, dev, bound)
        devs[K] = dev
    ratio = devs[1e-12] / devs[1e-14]
    assert np.all((ratio > 5) & (ratio < 20)), ratio


def test_biot_halfspace_drained_static_limit():
    """Omega -> 0 at finite K: Biot -> drained frame statics (lam0). At Omega = 0 exactly
    (code: drained by definition) to 1e-12; at tiny Omega the deviation is
    O(Omega/(D kr^2)) (slow wave not yet diffusing over 1/kr) + O((Omega/(kr cS))^2):
    tolerance 10x those."""
    med = biot(1e-9)
    D = A.biot_consolidation_coefficient(med)
    kr = np.array([0.1, 1.0, 10.0])
    ref = A.static_halfspace_flexibility(SOIL["lambda0"], SOIL["mu"], kr)
    assert np.all(relerr(G_code(med, kr, 0.0), ref) < 1e-12)
    for w in [1e-9, 1e-7]:
        got = G_code(med, kr, w)
        bound = 10 * (w / (D * kr ** 2) + (w / (kr * CS)) ** 2) + 1e-11
        assert np.all(relerr(got, ref) <= bound), (w, relerr(got, ref), bound)
    # and the drained and undrained statics genuinely differ (>10 %), so this can fail
    und = A.static_halfspace_flexibility(SOIL["lambda0"] + SOIL["m"], SOIL["mu"], kr)
    assert np.all(relerr(und, ref) > 0.1)


# ---------------------------------------------------------------- assembly -----------------
@pytest.mark.parametrize("kind", ["elastic", "elastic_loss", "biot", "biot_perm"])
def test_layer_over_same_halfspace_is_halfspace(kind):
    """A layer (or three) of the base's own material changes nothing: interface continuity is
    then an identity. 1e-9 relative (assembly of exact stiffnesses, conditioning < 1e6)."""
    med = {"elastic": ElasticMedium(LAM, MU, RHO), "elastic_loss": ElasticMedium(LAM, MU, RHO, 0.05),
           "biot": biot(1e-9), "biot_perm": biot(1e-6, 0.02)}[kind]
    kr = np.array([0.0, 0.2, 1.0, 1.6, 5.0, 40.0])
    for w in [-2 * np.pi * 64, 2 * np.pi * 1.0, 2 * np.pi * 64, 2 * np.pi * 200]:
        ref = G_code(med, kr, w)
        for layers in ([Layer(med, 2.5)], [Layer(med, 0.3), Layer(med, 1.0), Layer(med, 7.0)]):
            got = G_code(med, kr, w, layers)
            assert np.all(relerr(got, ref) < 1e-9), (kind, w, got, ref)
    # elastic: the half-space itself is the closed form
    if kind.startswith("elastic"):
        eta = med.loss_factor
        kr2 = np.array([0.2, 1.0, 5.0])
        assert np.all(relerr(G_code(med, kr2, 300.0, [Layer(med, 2.5)]),
                             A.elastic_halfspace_flexibility(LAM, MU, RHO, kr2, 300.0, eta)) < 1e-9)
