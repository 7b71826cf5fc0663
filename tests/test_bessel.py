"""poro_model.receptance.bessel.k0 (trapezoidal rule on DLMF 10.32.9) against scipy.special.k0
and against identities scipy does not use: the Wronskian-type integral and the asymptotics."""

import math

import numpy as np
import pytest
from scipy.special import k0 as scipy_k0

from poro_model.receptance.bessel import k0


def test_against_scipy_over_the_float_range():
    """1e-300 ... 700 (K0 from 690 down to 1e-306): relative 5e-14 (the sum's round-off over
    <= 126 terms is ~1e-14; the series below 1e-6 is exact to r^4 ln r)."""
    r = np.concatenate([np.logspace(-300, math.log10(700.0), 20001),
                        [1e-6, 1e-6 * (1 + 1e-12), 1.0, 1.0 + 1e-15, 10.0, 100.0]])
    ref = scipy_k0(r)
    np.testing.assert_allclose(k0(r), ref, rtol=5e-14, atol=0)


def test_special_values_and_shape():
    got = k0(np.array([[0.0, -1.0], [np.nan, 800.0]]))
    assert got.shape == (2, 2)
    assert got[0, 0] == np.inf and np.isnan(got[0, 1]) and np.isnan(got[1, 0]) and got[1, 1] == 0.0
    assert k0(np.inf) == 0.0 and np.ndim(k0(2.0)) == 0
    tiny = 5e-324                                # K0 ~ -ln(r/2) - gamma; r/2 underflows
    assert k0(tiny) == pytest.approx(-(math.log(tiny) - math.log(2)) - np.euler_gamma, rel=1e-15)


def test_integral_and_asymptotics():
    """int_0^inf K0(r) dr = pi/2 (DLMF 10.43.19 at nu = 0, mu = 1), by Gauss-Legendre in
    u, r = (u / (1 - u))^2; K0(r) ~ sqrt(pi/2r) e^-r (1 - 1/8r + 9/128 r^2) at r = 400."""
    s, w = np.polynomial.legendre.leggauss(400)
    u = 0.5 * (s + 1.0)                          # (0, 1)
    r = (u / (1.0 - u)) ** 2
    dr = 2.0 * u / (1.0 - u) ** 3 * 0.5
    assert np.sum(w * k0(r) * dr) == pytest.approx(math.pi / 2, rel=1e-10)
    x = 400.0
    asym = math.sqrt(math.pi / (2 * x)) * math.exp(-x) * (1 - 1 / (8 * x) + 9 / (128 * x * x))
    assert k0(x) == pytest.approx(asym, rel=1e-8)
