"""poro_model.ground.materials checked against the independent references of tests/analytic.py."""

import analytic as A
import numpy as np
import pytest

from poro_model.ground.materials import BiotMedium, ElasticMedium

# Section 4.1 soil of the seed paper (Theodorakopoulos' parameters), K in m^3 s/kg.
SOIL = dict(lambda0=2.33e8, mu=1e8, rho_s=1816.0, rho_f=1000.0, porosity=0.4, beta=1.0,
            m=5.56e9, tortuosity=1.0)


def soil(K=1e-9, loss_factor=0.0, **kw):
    p = dict(SOIL, **kw)
    return BiotMedium(permeability=K, loss_factor=loss_factor, **p)


OMEGAS = 2 * np.pi * np.array([1e-3, 0.1, 1.0, 64.0, 1e3, 1e5])


def _rel_residual(med, w, k):
    return abs(A.biot_dispersion_determinant(med, w, k)) / A.biot_determinant_scale(med, w, k)


@pytest.mark.parametrize("K", [1e-14, 1e-9, 1e-7, 1e-3])
@pytest.mark.parametrize("eta", [0.0, 0.05])
def test_biot_wavenumbers_are_roots_of_the_determinant(K, eta):
    """P_fast and P_slow satisfy det[k^2 K_P - W^2 M + i W C] = 0 to rounding relative to the
    size of its terms (backward error of a stable quadratic solve: a few eps; the bound 1e-12
    leaves 4 decades for the conditioning of the 3-term sum and of k -> k^2)."""
    med = soil(K, eta)
    for w in np.concatenate([OMEGAS, -OMEGAS]):
        k = med.body_wavenumbers(w)
        for name in ("P_fast", "P_slow"):
            assert _rel_residual(med, w, k[name]) < 1e-12, (K, eta, w, name, k[name])
        # and the residual is NOT small for a wrong k (the check can fail): swap in S
        assert _rel_residual(med, w, k["S"]) > 1e-6


@pytest.mark.parametrize("K", [1e-14, 1e-9, 1e-5])
def test_biot_mode_ratios_and_shear(K):
    """(k^2 K_P - W^2 M + i W C)(1, r)^T = 0 row by row for both P modes; shear: the u-w
    transverse equations mu k_S^2 = W^2 (rho + rho_f r_S), 0 = W^2 rho_f + r_S B."""
    med = soil(K)
    for w in OMEGAS:
        KP, M, C = A.biot_matrices(med, w)
        k2 = np.array(med.wavenumbers_squared(w))
        for i in (0, 1):
            r = med.mode_ratios(w, k2[i])
            Z = k2[i] * KP - w * w * M + 1j * w * C
            v = Z @ np.array([1.0, r])
            # size of the individual terms (Z's entries themselves cancel on a root)
            T = abs(k2[i]) * np.abs(KP) + w * w * np.abs(M) + abs(w) * np.abs(C)
            scale = T @ np.abs(np.array([1.0, r]))
            assert np.all(np.abs(v) <= 1e-11 * scale), (w, i, v, scale)
        rS = complex(med.shear_ratio(w))
        kS2 = k2[2]
        B = w * w * M[1, 1] - 1j * w / K
        assert abs(med.mu * kS2 - w * w * (M[0, 0] + M[0, 1] * rS)) <= 1e-13 * abs(med.mu * kS2)
        assert abs(w * w * M[0, 1] + rS * B) <= 1e-13 * abs(w * w * M[0, 1])


def test_gassmann_and_shear_low_frequency_limit():
    """f = 0.01 Hz, K = 1e-9: Omega K (rho m beta/H - rho_f)^2/rho ~ 6e-9, so the fast P
    speed equals Gassmann's to ~3e-9 (half the k^2 deviation) and S to ~(W K rho_f^2/rho)/2
    ~ 1.3e-11. Tolerances: 3x these predicted first-order sizes."""
    med = soil(1e-9)
    w = 2 * np.pi * 0.01
    vP, vS = A.gassmann_speeds(med)
    k = med.body_wavenumbers(w)
    k0, k1, r2 = A.biot_fast_wave_k2_low_frequency(med, w)
    eps_fast = abs(k1 / k0 - 1)
    assert 1e-9 < eps_fast < 1e-8   # the order claimed above
    assert w / k["P_fast"].real == pytest.approx(vP, rel=3 * eps_fast / 2)
    s0, s1 = A.biot_shear_k2_low_frequency(med, w)
    eps_s = abs(s1 / s0 - 1)
    assert w / k["S"].real == pytest.approx(vS, rel=3 * eps_s / 2 + 1e-15)


@pytest.mark.parametrize("f", [0.01, 0.1, 1.0])
def test_fast_wave_first_order_correction(f):
    """Stronger than the speed limit: k_fast^2 matches the first-order expansion in W K
    (attenuation included) with a residual of the predicted second-order size."""
    med = soil(1e-9)
    w = 2 * np.pi * f
    k0, k1, r2 = A.biot_fast_wave_k2_low_frequency(med, w)
    kf2 = med.wavenumbers_squared(w)[0]
    assert abs(kf2 - k1) <= (3 * r2 + 1e-14) * abs(k0)
    # the first-order term is resolved (so the check would catch a wrong sign of i W/K)
    assert abs(kf2 - k0) > 10 * abs(kf2 - k1)


@pytest.mark.parametrize("f", [0.01, 1.0, 64.0])
def test_slow_wave_diffusive_limit(f):
    """k_slow^2 ~ -i W/D, D = K m (lam0+2mu)/(lam_u+2mu), relative correction
    |W y1/y0| = W K (H^2 m_w - 2 H beta m rho_f + beta^2 m^2 rho)/H^2 (~1.2e-5 f); compared at
    first order with a 3 (first-order size)^2 residual bound."""
    med = soil(1e-9)
    w = 2 * np.pi * f
    s0, s1, r1 = A.biot_slow_wave_k2_diffusive(med, w)
    ks2 = med.wavenumbers_squared(w)[1]
    assert abs(ks2 - s0) <= 3 * r1 * abs(s0)
    assert abs(ks2 - s1) <= (3 * r1 * r1 + 1e-13) * abs(s0)
    assert med.consolidation_coefficient == pytest.approx(A.biot_consolidation_coefficient(med), rel=1e-15)
    # slow wave is diffusive: k^2 phase -pi/2 -> k phase -pi/4 (equal real and -imag parts)
    k = med.body_wavenumbers(w)["P_slow"]
    assert -k.imag / k.real == pytest.approx(1.0, abs=3 * r1)


def test_high_frequency_inviscid_limit():
    """K = 1 m^3 s/kg, f = 1e4 Hz: the viscous term 1/(W K m_w) ~ 6e-9 relative to the inertia;
    the P speeds -> Biot's inviscid ones (generalized eigenproblem), S -> sqrt(mu/(rho - phi
    rho_f/a)). Deviations are O(1/(W K m_w)) ~ 6e-9 in k^2 -> tolerance 1e-8 on speeds."""
    med = soil(1.0)
    w = 2 * np.pi * 1e4
    eps = 1 / (w * 1.0 * med.tortuosity * med.rho_f / med.porosity)
    vf, vs = A.biot_inviscid_speeds(med)
    k = med.body_wavenumbers(w)
    assert w / k["P_fast"].real == pytest.approx(vf, rel=2 * eps)
    assert w / k["P_slow"].real == pytest.approx(vs, rel=2 * eps)
    assert w / k["S"].real == pytest.approx(A.biot_shear_speed_high_frequency(med), rel=2 * eps)
    # and it is genuinely different from the low-frequency values (the limit is not trivial)
    assert abs(A.biot_shear_speed_high_frequency(med) / A.gassmann_speeds(med)[1] - 1) > 0.1


def test_undrained_limit_K_to_zero():
    """K = 1e-14 at 64 Hz: W K rho ~ 6e-9 -> fast P = sqrt((lam_u + 2mu)/rho) and S = sqrt(mu/rho)
    to ~1e-8 (3x the first-order size); materials' undrained() medium has the same speeds."""
    med = soil(1e-14)
    w = 2 * np.pi * 64
    vP, vS = A.gassmann_speeds(med)
    k = med.body_wavenumbers(w)
    k0, k1, _ = A.biot_fast_wave_k2_low_frequency(med, w)
    eps = abs(k1 / k0 - 1)
    assert w / k["P_fast"].real == pytest.approx(vP, rel=3 * eps / 2 + 1e-15)
    assert w / k["S"].real == pytest.approx(vS, rel=1e-12)
    u = med.undrained()
    assert u.lam == pytest.approx(SOIL["lambda0"] + SOIL["m"] * SOIL["beta"] ** 2, rel=1e-15)
    assert u.p_speed == pytest.approx(vP, rel=1e-14)


# Phase speeds W / Re k for the section 4.1 soil at 64 Hz, K = 1e-9, computed OFFLINE with
# mpmath (40 digits) from the written-out determinant quadratic and k_S^2 of the Biot u-w equations
# section 2 (scratch script, see tests/README.md): 259.098693551, 2005.79855095, 17.9674270884.
SEED_SPEEDS = {"S": 259.098693551, "P_fast": 2005.79855095, "P_slow": 17.9674270884}


def test_seed_section_4_1_wave_speeds():
    """Phase speeds at 64 Hz, K = 1e-9, against the independent values (to their 7 digits).

    The paper labels its speeds P1 = 19 m/s (the SLOW wave) and P2 = 2006 m/s (the FAST one).
    Independent values: the fast P speed is the Gassmann limit to 4e-7 and the slow one is
    sqrt(2 W D) (diffusive, phase W/Re k) to r1/2 ~ 4e-4 (first-order size r1 ~ 1.9e-6 W)."""
    med = soil(1e-9)
    w = 2 * np.pi * 64
    k = med.body_wavenumbers(w)
    v = {n: w / k[n].real for n in k}
    for n, ref in SEED_SPEEDS.items():
        # stored to 12 digits; the double-precision root costs ~1e-13 (slow root, cond ~10)
        assert v[n] == pytest.approx(ref, rel=1e-10), n
    # cross-checks of those stored numbers with the closed-form limits
    vP, vS = A.gassmann_speeds(med)
    assert SEED_SPEEDS["P_fast"] == pytest.approx(vP, rel=1e-6)
    assert SEED_SPEEDS["S"] == pytest.approx(vS, rel=1e-6)
    D = A.biot_consolidation_coefficient(med)
    s0, s1, r1 = A.biot_slow_wave_k2_diffusive(med, w)    # r1 = 7.7e-4 at 64 Hz
    # diffusive sqrt(2 W D) is off by ~r1/2; the first-order k^2 by O(r1^2) ~ 6e-7
    assert SEED_SPEEDS["P_slow"] == pytest.approx(np.sqrt(2 * w * D), rel=r1)
    assert SEED_SPEEDS["P_slow"] == pytest.approx(w / np.sqrt(s1).real, rel=3 * r1 * r1)
    # the fast P speed reproduces the paper's printed 2006 m/s (P2)
    assert round(v["P_fast"]) == 2006


@pytest.mark.xfail(strict=True, reason=(
    "seed paper prints v_S = 260 and v_P1 (slow) = 19 m/s; the model gives 259.10 and 17.97 "
    "(sqrt(mu/rho) with rho = 1489.6, and the diffusive sqrt(2 W D)). The paper itself gives "
    "259 m/s for 'viscoelastic 2' with the same rho, so 260 is its rounding/typo."))
def test_seed_printed_speeds_to_printed_precision():
    med = soil(1e-9)
    w = 2 * np.pi * 64
    k = med.body_wavenumbers(w)
    assert round(w / k["S"].real) == 260
    assert round(w / k["P_slow"].real) == 19


@pytest.mark.parametrize("lam,mu,rho", [(2.33e8, 1e8, 1489.6), (0.0, 5e7, 1800.0),
                                         (-1.2e7, 4e7, 2000.0), (2e9, 3e7, 1900.0)])
def test_elastic_rayleigh_speed_vs_cubic(lam, mu, rho):
    """materials' bisection vs numpy.roots of the Rayleigh cubic (both to ~eps: 1e-12)."""
    assert ElasticMedium(lam, mu, rho).rayleigh_speed() == pytest.approx(A.rayleigh_speed(lam, mu, rho), rel=1e-12)


def test_biot_rayleigh_speed_is_drained_frame():
    med = soil()
    assert med.rayleigh_speed() == pytest.approx(A.rayleigh_speed(SOIL["lambda0"], SOIL["mu"], med.rho), rel=1e-12)


def test_elastic_wavenumbers():
    """kP = W sqrt(rho/((lam+2mu)(1+i eta sgn W))), kS likewise, Re k >= 0."""
    e = ElasticMedium(2.33e8, 1e8, 1800.0, loss_factor=0.04)
    for w in [-300.0, -1.0, 1.0, 300.0]:
        f = 1 + 0.04j * np.sign(w)
        k = e.body_wavenumbers(w)
        kp = abs(w) * np.sqrt(1800.0 / ((2.33e8 + 2e8) * f))
        ks = abs(w) * np.sqrt(1800.0 / (1e8 * f))
        assert k["P"] == pytest.approx(kp, rel=1e-14)
        assert k["S"] == pytest.approx(ks, rel=1e-14)
        if w > 0:
            assert k["S"].imag < 0   # attenuation -Im k > 0 for Omega > 0


@pytest.mark.parametrize("eta", [0.0, 0.05])
@pytest.mark.parametrize("K", [1e-9, 1e-6])
def test_negative_frequency_symmetry(K, eta):
    """Real signals: k^2(-W) = conj(k^2(W)) and, with Re k >= 0, k(-W) = conj(k(W)),
    mode ratios conj too (exact up to rounding of the conjugated arithmetic: 1e-13)."""
    med = soil(K, eta)
    for w in OMEGAS:
        kp = med.body_wavenumbers(w)
        km = med.body_wavenumbers(-w)
        for n in kp:
            assert km[n] == pytest.approx(np.conj(kp[n]), rel=1e-13), (w, n)
        k2p = med.wavenumbers_squared(w)
        k2m = med.wavenumbers_squared(-w)
        for a, b in zip(k2p, k2m):
            assert b == pytest.approx(np.conj(a), rel=1e-13)
        assert complex(med.mode_ratios(-w, k2m[1])) == \
            pytest.approx(np.conj(complex(med.mode_ratios(w, k2p[1]))), rel=1e-11)
    e = ElasticMedium(2.33e8, 1e8, 1800.0, loss_factor=eta)
    for w in OMEGAS:
        assert e.body_wavenumbers(-w)["S"] == pytest.approx(np.conj(e.body_wavenumbers(w)["S"]), rel=1e-14)


def test_undrained_limit_with_frame_loss():
    """K -> 0 with frame loss eta: the loss sits on lam0 and mu only (the frame loss), so the
    fast P wave -> k^2 = rho W^2 / (lam0 (1 + i eta) + m beta^2 + 2 mu (1 + i eta)), NOT the
    elastic medium with the loss on all of lam_u. Tolerance 3x the first-order W K size."""
    eta = 0.05
    med = soil(1e-14, eta)
    w = 2 * np.pi * 64
    f = 1 + 1j * eta
    k2 = med.rho * w * w / (SOIL["lambda0"] * f + SOIL["m"] * SOIL["beta"] ** 2 + 2 * SOIL["mu"] * f)
    k0, k1, _ = A.biot_fast_wave_k2_low_frequency(soil(1e-14), w)   # undamped first-order size
    eps = abs(k1 / k0 - 1)                                          # ~ W K 98 ~ 4e-11
    assert med.wavenumbers_squared(w)[0] == pytest.approx(k2, rel=3 * eps + 1e-14)
