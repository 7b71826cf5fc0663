"""poro_model.ground.stiffness.surface_flexibility for layers on a rigid base vs the references."""

import analytic as A
import numpy as np
import pytest

from poro_model.ground import stiffness
from poro_model.ground.layers import Ground, Layer, Rigid
from poro_model.ground.materials import BiotMedium, ElasticMedium

surface_flexibility = stiffness.surface_flexibility

LAM, MU, RHO = 2.33e8, 1e8, 1489.6
SOIL = dict(lambda0=2.33e8, mu=1e8, rho_s=1816.0, rho_f=1000.0, porosity=0.4, beta=1.0,
            m=5.56e9, tortuosity=1.0)


def biot(K, eta=0.0):
    return BiotMedium(permeability=K, loss_factor=eta, **SOIL)


def G_code(layers, base, kr, w):
    return np.asarray(surface_flexibility(Ground(tuple(layers), base), kr, w))


def relerr(a, b):
    return np.abs(a - b) / np.abs(b)


@pytest.mark.parametrize("lam,mu", [(LAM, MU), (0.0, 5e7), (2e9, 3e7)])
def test_static_layer_on_rigid_vs_exact_kernel(lam, mu):
    """Omega = 0, kr h from 1e-3 to 1e3 (and kr = 0): the exact closed-form kernel is accurate to
    a few eps (no cancellation; checked against an expm transfer matrix in test_analytic_refs);
    1e-9 allows the code's stiffness arithmetic a condition number ~1e6."""
    h = 4.0
    med = ElasticMedium(lam, mu, 1800.0)
    kr = np.concatenate([[0.0], np.logspace(-3, 3, 25) / h])
    got = G_code([Layer(med, h)], Rigid(), kr, 0.0)
    ref = A.layer_on_rigid_static_flexibility(lam, mu, h, kr)
    assert np.all(np.isfinite(got))
    err = relerr(got, ref)
    assert np.all(err < 1e-9), list(zip(kr * h, err))
    # the two limits, by themselves (the kernel's own limits are tested in test_analytic_refs)
    assert got[0] == pytest.approx(h / (lam + 2 * mu), rel=1e-12)
    assert got[-1] == pytest.approx(A.static_halfspace_flexibility(lam, mu, kr[-1]), rel=1e-12)


@pytest.mark.parametrize("eta", [0.0, 0.05])
def test_column_on_rigid_kr0_dynamic(eta):
    """kr = 0: G = tan(kP h)/((lam+2mu) kP) (1D column, u(h) = 0), both signs of Omega, below
    and above the first resonance f1 = cP/(4h) (undamped points kept >2 % off resonances, where
    G's relative condition stays < 100); 1e-9 relative."""
    h = 6.0
    med = ElasticMedium(LAM, MU, RHO, loss_factor=eta)
    cP = np.sqrt((LAM + 2 * MU) / RHO)
    f1 = cP / (4 * h)
    fr = np.array([0.01, 0.3, 0.7, 1.5, 2.4, 3.6])   # f / f1 (resonances at 1, 3, 5)
    for sgn in (1, -1):
        w = sgn * 2 * np.pi * f1 * fr
        got = G_code([Layer(med, h)], Rigid(), 0.0, w)
        ref = A.column_on_rigid_flexibility(LAM, MU, RHO, h, w, eta)
        assert np.all(relerr(got, ref) < 1e-9), (relerr(got, ref))
    # sign: below the first resonance the column is compliant in phase (Re G > 0), above it
    # (between 1 and 2 f1... up to 3 f1) it is mass-controlled (Re G < 0)
    g = G_code([Layer(ElasticMedium(LAM, MU, RHO), h)], Rigid(), 0.0, 2 * np.pi * f1 * np.array([0.5, 1.5]))
    assert g[0].real > 0 > g[1].real


@pytest.mark.parametrize("eta", [0.0, 0.05])
def test_dynamic_elastic_layer_vs_transfer_matrix(eta):
    """kr > 0, Omega != 0: code vs the independent expm transfer-matrix reference (valid for
    kr h <= ~8, where its own error is <~1e-9). Undamped points below the layer's first cutoff
    (cS/(4h)) so no guided-mode pole lies on the real kr axis."""
    h = 3.0
    med = ElasticMedium(LAM, MU, RHO, loss_factor=eta)
    fc = np.sqrt(MU / RHO) / (4 * h)
    for f in ([0.3 * fc, 0.8 * fc] if eta == 0 else [0.3 * fc, 2.5 * fc, 6 * fc]):
        for sgn in (1, -1):
            w = sgn * 2 * np.pi * f
            for kr in [0.05, 0.5, 1.0, 2.5]:
                ref = A.layer_on_rigid_transfer_matrix_flexibility(LAM, MU, RHO, h, kr, w, eta)
                got = complex(G_code([Layer(med, h)], Rigid(), kr, w))
                assert abs(got - ref) <= 1e-8 * abs(ref), (f, sgn, kr, got, ref)


def test_biot_layer_on_rigid_undrained_limit():
    """Biot layer (K tiny) on a rigid (impermeable) base -> undrained elastic layer (lam_u, rho).

    Reference: transfer-matrix solution of the elastic layer with lam_u (independent of the
    code). Expected deviation: the drained top surface's boundary layer (depth
    delta = 1/|k_slow|, drained modulus H_d instead of H_u) adds a compliance ~delta/H_d to the
    undrained one ~l/H_u, l = min(h, 1/kr, 1/|kP|) the depth the load strains: relative
    ~ (H_u/H_d) delta/l = (H_u/H_d) max(kr, |kP|, 1/h)/|k_slow| (the layer version of the
    half-space estimate in test_analytic_halfspace); tolerance 3x that.
    Frequencies below the layer's first cutoff (no guided-mode poles on the real axis).
    100x smaller K must shrink the deviation ~10x (boundary layer ~ sqrt(K))."""
    h = 5.0
    lam_u = SOIL["lambda0"] + SOIL["m"] * SOIL["beta"] ** 2
    rho = biot(1e-14).rho
    kr = np.array([0.0, 0.2, 1.0, 2.0])
    for f in [1.0, 8.0]:
        w = 2 * np.pi * f
        ref = np.array([A.layer_on_rigid_transfer_matrix_flexibility(lam_u, SOIL["mu"], rho, h, k, w)
                        for k in kr])
        devs = {}
        for K in (1e-12, 1e-14):
            med = biot(K)
            got = G_code([Layer(med, h)], Rigid(), kr, w)
            H_u, H_d = med.lambda_u + 2 * med.mu, med.lambda0 + 2 * med.mu
            kb = med.body_wavenumbers(w)
            k_eff = np.maximum(np.maximum(kr, abs(kb["P_fast"])), 1 / h)
            bound = 3 * (H_u / H_d) * k_eff / abs(kb["P_slow"]) + 1e-9
            dev = relerr(got, ref)
            assert np.all(dev <= bound), (f, K, dev, bound)
            devs[K] = dev
        ratio = devs[1e-12] / devs[1e-14]
        assert np.all((ratio > 5) & (ratio < 20)), (f, ratio)


def test_biot_layer_static_is_drained():
    """Omega = 0: Biot layer on rigid base = drained elastic static kernel (lam0), 1e-9."""
    h = 4.0
    kr = np.concatenate([[0.0], np.logspace(-3, 3, 13) / h])
    got = G_code([Layer(biot(1e-9), h)], Rigid(), kr, 0.0)
    ref = A.layer_on_rigid_static_flexibility(SOIL["lambda0"], SOIL["mu"], h, kr)
    assert np.all(relerr(got, ref) < 1e-9)


@pytest.mark.parametrize("kind", ["elastic", "elastic_loss", "biot", "biot_loss"])
@pytest.mark.parametrize("base", ["rigid", "halfspace"])
def test_stacked_thin_layers_equal_one_thick_layer(kind, base):
    """N identical sublayers (N = 2, 7, with unequal thicknesses) = one layer of the total
    thickness, over a rigid base or a (different) half-space: checks the assembly and the
    interface conditions (u, w_z, tractions, p continuous; all identities here). 1e-9."""
    med = {"elastic": ElasticMedium(LAM, MU, RHO), "elastic_loss": ElasticMedium(LAM, MU, RHO, 0.05),
           "biot": biot(1e-9), "biot_loss": biot(1e-7, 0.03)}[kind]
    bottom = Rigid() if base == "rigid" else ElasticMedium(4 * LAM, 4 * MU, 2000.0)
    H = 6.0
    kr = np.array([0.0, 0.1, 0.7, 2.0, 9.0, 60.0])
    for w in [0.0, 2 * np.pi * 1.0, -2 * np.pi * 64, 2 * np.pi * 64]:
        ref = G_code([Layer(med, H)], bottom, kr, w)
        for parts in ([0.5, 0.5], [0.05, 0.1, 0.15, 0.2, 0.25, 0.1, 0.15]):
            got = G_code([Layer(med, H * p) for p in parts], bottom, kr, w)
            ok = np.isfinite(ref)
            assert np.all(relerr(got[ok], ref[ok]) < 1e-9), (kind, base, w, relerr(got, ref))
