"""Internal invariants of the stiffness matrices and their assembly.

The analytic limits (Lamb, Boussinesq, layer on rigid base, undrained/drained) are in
test_analytic_*.py; here: two independent evaluations of the same exact matrices agree,
reciprocity, real-signal symmetry, limits that must be finite, and assembly identities.
"""

import numpy as np
import pytest

from poro_model.ground import stiffness as S
from poro_model.ground.layers import Ground, Layer, Rigid
from poro_model.ground.materials import BiotMedium, ElasticMedium

SOIL = dict(lambda0=2.33e8, mu=1e8, rho_s=1816.0, rho_f=1000.0, porosity=0.4, beta=1.0,
            m=5.56e9, tortuosity=1.0)
MEDIA = {
    "elastic": ElasticMedium(2.33e8, 1e8, 1816.0, 0.0),
    "elastic_lossy": ElasticMedium(2.33e8, 1e8, 1816.0, 0.05),
    "biot_K1e-9": BiotMedium(**SOIL, permeability=1e-9),
    "biot_K1e-7_lossy": BiotMedium(**SOIL, permeability=1e-7, loss_factor=0.02),
    "stiff_base": ElasticMedium(2.33e11, 1e11, 2000.0),
}


def _points(seed=0, n=400):
    """Random (kr, Omega) over the seed's range, plus the awkward ones: kr = 0, tiny Omega,
    Omega < 0, |k_S|/kr from 1e-7 to 10."""
    rng = np.random.default_rng(seed)
    kr = np.concatenate([rng.uniform(0, 120, n), [0.0, 0.0, 1e-6, 50.0, 120.0, 3.0]])
    om = np.concatenate([rng.uniform(-800, 800, n), [400.0, -30.0, 1e-3, 1e-4, -1e-9, 2.0]])
    return kr, om


@pytest.mark.parametrize("name", list(MEDIA))
@pytest.mark.parametrize("h", [0.3, 5.0, 18.0])
def test_layer_modal_equals_transfer(name, h):
    # Two independent evaluations of one exact matrix: plane waves with the confluent column,
    # and thin-slice Taylor exponential + stiffness doubling. Observed agreement <= 3e-11;
    # 1e-8 leaves room for the conditioning of thick layers at large kr, and a wrong sign or
    # factor in any entry fails by O(1).
    # Where modal is not claimed valid (Biot drained regime, see stiffness.SLOW_DEGENERACY)
    # 'auto' must route to transfer: checked by comparing 'auto' everywhere.
    med = MEDIA[name]
    kr, om = _points()
    valid = ~S._degenerate([med], kr, om)
    km = S.layer_stiffness(med, kr[valid], om[valid], h, method="modal")
    kt = S.layer_stiffness(med, kr, om, h, method="transfer")
    ka = S.layer_stiffness(med, kr, om, h, method="auto")
    scale = np.max(np.abs(kt), axis=(1, 2))
    err = np.max(np.abs(km - kt[valid]), axis=(1, 2)) / scale[valid]
    assert np.all(np.isfinite(km))
    assert err.max() < 1e-8, err.max()
    err_auto = np.max(np.abs(ka - kt), axis=(1, 2)) / scale
    assert err_auto.max() < 1e-8, err_auto.max()


def test_drained_regime_is_routed():
    # The modal basis degrades as eps (kr/|k_slow|)^2 in a Biot medium; 'auto' must not use it
    # there. At |k_slow|/kr ~ 4e-8 (Omega = 1e-9) modal alone is off by O(1e-2).
    med = MEDIA["biot_K1e-7_lossy"]
    kr, om = np.array([120.0, 50.0]), np.array([-1e-9, 1e-4])
    assert S._degenerate([med], kr, om).all()


@pytest.mark.parametrize("name", list(MEDIA))
def test_halfspace_modal_equals_sign_function(name):
    # Matrix sign function (stable invariant subspace) needs no imaginary-axis eigenvalue,
    # i.e. every wave evanescent or damped: use kr above all body wavenumbers there.
    med = MEDIA[name]
    kr, om = _points(1)
    ks = np.abs(med.body_wavenumbers(om)["S"])
    sel = (kr > 1.2 * ks) | ((om == 0) & (kr > 0))
    sel &= ~S._degenerate([med], kr, om)
    hm = S.halfspace_stiffness(med, kr[sel], om[sel], method="modal")
    ht = S.halfspace_stiffness(med, kr[sel], om[sel], method="transfer")
    err = np.max(np.abs(hm - ht), axis=(1, 2)) / np.max(np.abs(ht), axis=(1, 2))
    assert err.max() < 1e-8, err.max()


@pytest.mark.parametrize("name", ["elastic_lossy", "biot_K1e-9", "biot_K1e-7_lossy"])
def test_reciprocity(name):
    # With u_r -> i u_r the stiffness of a reciprocal medium is symmetric (Betti / Biot's
    # reciprocity with the work-conjugate pairs (u, sigma.n), (w_z, -p)). Round-off ~1e-15.
    med = MEDIA[name]
    kr, om = _points(2, 50)
    n = 3 if isinstance(med, BiotMedium) else 2
    s = np.ones(2 * n, complex)
    s[0] = s[n] = 1j
    K = S.layer_stiffness(med, kr, om, 4.0)
    Kt = s[None, :, None] * K / s[None, None, :]
    asym = np.max(np.abs(Kt - np.swapaxes(Kt, 1, 2)), axis=(1, 2)) / np.max(np.abs(Kt), axis=(1, 2))
    assert asym.max() < 1e-10
    H = S.halfspace_stiffness(med, kr, om)
    Ht = s[None, :n, None] * H / s[None, None, :n]
    asym = np.max(np.abs(Ht - np.swapaxes(Ht, 1, 2)), axis=(1, 2)) / np.max(np.abs(Ht), axis=(1, 2))
    assert asym.max() < 1e-10


def seed_ground(K=1e-9, loss=0.0):
    return Ground((Layer(BiotMedium(**SOIL, permeability=K, loss_factor=loss), 18.0),),
                  MEDIA["stiff_base"])


@pytest.mark.parametrize("ground", [seed_ground(), seed_ground(1e-7, 0.02),
                                    Ground((Layer(MEDIA["elastic_lossy"], 2.0),), Rigid()),
                                    Ground((Layer(MEDIA["biot_K1e-9"], 1.0),
                                            Layer(MEDIA["elastic_lossy"], 2.0),
                                            Layer(MEDIA["biot_K1e-7_lossy"], 3.0)), MEDIA["biot_K1e-9"])])
def test_real_signal_symmetry_and_finite(ground):
    # G(kr, -Omega) = conj(G(kr, Omega)): real inputs give real outputs (loss carries sgn Omega).
    kr, om = _points(3)
    g1 = S.surface_flexibility(ground, kr, om)
    g2 = S.surface_flexibility(ground, kr, -om)
    ok = ~((kr == 0) & (om == 0))
    assert np.all(np.isfinite(g1[ok]))
    assert np.allclose(g2, np.conj(g1), rtol=1e-10, atol=0)


def test_static_kr0_limits():
    # Static column (kr = 0, Omega = 0): a layer on a rigid base has G = h / (lambda0 + 2 mu)
    # (drained); a half-space base makes it infinite (the 1/kr singularity), flagged as inf.
    b = MEDIA["biot_K1e-9"]
    g = Ground((Layer(b, 2.0),), Rigid())
    assert S.surface_flexibility(g, 0.0, 0.0) == pytest.approx(2.0 / (b.lambda0 + 2 * b.mu), rel=1e-12)
    assert np.isinf(S.surface_flexibility(seed_ground(), 0.0, 0.0))
    # approaching the column: finite and continuous
    assert S.surface_flexibility(g, 1e-6, 0.0) == pytest.approx(2.0 / (b.lambda0 + 2 * b.mu), rel=1e-9)


def test_thick_layer_is_halfspace_and_no_overflow():
    # exp(-nu h) underflows for kr h ~ 1e5: the layer must act as the half-space, no NaN.
    b = MEDIA["biot_K1e-7_lossy"]
    kr = np.array([1.0, 50.0, 1e4])
    g_hs = S.surface_flexibility(Ground((), b), kr, 300.0)
    g_l = S.surface_flexibility(Ground((Layer(b, 1000.0),), Rigid()), kr, 300.0)
    assert np.allclose(g_l, g_hs, rtol=1e-9)


def test_split_layer_equals_layer():
    # Condensing an interface inside a homogeneous layer changes nothing (Biot w_z and p
    # continuous there): assembly check, round-off level.
    b = MEDIA["biot_K1e-9"]
    kr, om = _points(4, 100)
    g1 = S.surface_flexibility(Ground((Layer(b, 6.0),), MEDIA["stiff_base"]), kr, om)
    g2 = S.surface_flexibility(Ground((Layer(b, 1.0), Layer(b, 2.0), Layer(b, 3.0)),
                                      MEDIA["stiff_base"]), kr, om)
    ok = np.isfinite(g1)
    assert np.allclose(g1[ok], g2[ok], rtol=1e-9)


def test_depth_response_consistency():
    g = seed_ground(1e-7, 0.02)
    kr = np.array([0.5, 2.0, 10.0])
    om = np.array([400.0, -100.0, 50.0])
    r = S.depth_response(g, kr, om, [0.0, 4.0, 18.0, 25.0])
    assert np.allclose(r["u_z"][:, 0], S.surface_flexibility(g, kr, om), rtol=1e-12)
    assert np.all(r["p"][:, 0] == 0)                 # drained surface
    assert np.all(np.abs(r["p"][:, 2]) > 0)           # impermeable stiff base: pressure builds
    # decays into the stiff base
    assert np.all(np.abs(r["u_z"][:, 3]) < np.abs(r["u_z"][:, 2]))


def test_lossless_layer_grazing_wave_is_removable():
    # At kr = Omega/c of an undamped layer (c = c_S or c_P) the layer's down- and up-going
    # waves of that family coincide and the plane-wave basis is singular; the exact G is
    # analytic there (the pair exp(-+nu z) becomes 1, z). Before the fix 'auto' returned NaN
    # or 0 (errors 100 %). The value at the point must match the mean of its neighbours at
    # a relative 1e-10 either side; the slope |dG/dkr| kr ~ 10 gives a curvature term
    # ~ 1e-19, so 1e-9 is the round-off of the neighbours themselves (observed <= 3e-13).
    soft = ElasticMedium(1e8, 5e7, 1800.0)
    mid = ElasticMedium(3e8, 1.5e8, 1900.0)
    g = Ground((Layer(soft, 3.0), Layer(mid, 5.0)), ElasticMedium(2e9, 1e9, 2100.0))
    for om in (2 * np.pi * 20, -2 * np.pi * 7):
        for med in (soft, mid):
            for c in (np.sqrt(med.mu / med.rho), np.sqrt((med.lam + 2 * med.mu) / med.rho)):
                k0 = abs(om) / c
                G = S.surface_flexibility(g, k0 * np.array([1 - 1e-10, 1.0, 1 + 1e-10]), om)
                assert np.all(np.isfinite(G))
                assert abs(G[1] / (0.5 * (G[0] + G[2])) - 1) < 1e-9, (om, c)
                # the transfer evaluation (no basis) agrees at the point itself
                Gt = S.surface_flexibility(g, k0, om, method="transfer")
                assert abs(G[1] / Gt - 1) < 1e-8, (om, c)
