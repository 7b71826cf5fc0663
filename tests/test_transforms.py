"""Tests of poro_model.transforms: quadrature rules, the 2-D FFT path and the line path."""

import math

import numpy as np

from poro_model import transforms as T
from poro_model.ground.layers import Ground
from poro_model.ground.materials import ElasticMedium
from poro_model.ground.stiffness import surface_flexibility
from poro_model.loads import RectangularLoad


def damped_halfspace(loss=0.3):
    return Ground((), ElasticMedium(2.0e8, 1.0e8, 1800.0, loss))


def hankel_line(ground, load, x, kmax=400.0, nth=48):
    """Independent c = 0 path: u(x, 0) = int_0^inf G(kr) kr Q(kr, x) dkr,
    Q = int_0^{2 pi} q^(kr cos t, kr sin t) e^{i kr x cos t} dt = 4 int_0^{pi/2} q^ cos(kr x cos t) dt
    (G is radially symmetric when c = 0). Dense fixed Gauss-Legendre in kr (damped grounds only)."""
    edges = np.concatenate([np.linspace(0, 6, 1201), np.geomspace(6, kmax, 300)[1:]])
    xg, wg = np.polynomial.legendre.leggauss(6)
    a, b = edges[:-1], edges[1:]
    k = (0.5 * (a + b)[:, None] + 0.5 * (b - a)[:, None] * xg).ravel()
    wk = (0.5 * (b - a)[:, None] * wg).ravel()
    th, wt = np.polynomial.legendre.leggauss(nth)
    th, wt = (th + 1) * np.pi / 4, wt * np.pi / 4
    Gk = surface_flexibility(ground, k, load.omega)
    out = []
    for xx in np.atleast_1d(x):
        Q = 4 * (load.spectrum(k[:, None] * np.cos(th), k[:, None] * np.sin(th))
                 * np.cos(k[:, None] * xx * np.cos(th)) * wt).sum(1)
        out.append(np.sum(wk * Gk * k * Q))
    return np.array(out)


def love_centre(load, medium):
    """Centre deflection of a uniformly loaded rectangle on a static elastic half-space (Love 1929)."""
    a, b = load.half_length, load.half_width
    q = load.pressure
    nu = medium.poisson_ratio
    E = 2 * medium.mu * (1 + nu)
    m = a / b
    return 4 * q * b * (1 - nu ** 2) / (math.pi * E) * (
        m * math.log((1 + math.sqrt(1 + m * m)) / m) + math.log(m + math.sqrt(1 + m * m)))


def test_gauss_kronrod_rule_exactness():
    # K15 is exact to degree 22, G7 to degree 13: round-off only (1e-14)
    for d in range(23):
        exact = (1 - (-1) ** (d + 1)) / (d + 1)
        assert abs((T.GK_WK * T.GK_NODES ** d).sum() - exact) < 1e-14
        if d <= 13:
            assert abs((T.GK_WG * T.GK_NODES ** d).sum() - exact) < 1e-14


def test_mean_of_inverse_radius_over_square_cell():
    # the kr = 0 cell value of fft2: <1/r> over a square of side dk is 4 ln(1+sqrt2)/dk;
    # midpoint sum on a 2000^2 sub-grid (avoiding r = 0) converges like 1/n: 1e-3
    dk, n = 0.37, 2000
    s = (np.arange(n) + 0.5) / n * dk - dk / 2
    r = np.hypot(s[:, None], s[None, :])
    assert abs(np.mean(1 / r) * dk / (4 * math.log(1 + math.sqrt(2))) - 1) < 1e-3


def test_love_static_square_line_path():
    # Love's closed form; the line path's stated accuracy is tol (1e-4) -> 0.1 % margin
    med = ElasticMedium(2.0e8, 1.0e8, 1800.0)
    load = RectangularLoad(1.0, 0.2, 0.2)
    r = T.line_response(Ground((), med), load, x=[0.0], tolerance=1e-4)
    assert abs(r.u[0].imag) < 1e-6 * abs(r.u[0])
    assert abs(r.u[0].real / love_centre(load, med) - 1) < 1e-3


def test_love_rectangular_and_fft2_static_no_nan():
    # 2:1 rectangle by the line path (0.1 %); fft2 on a small grid with the singular cell
    # averaged: finite everywhere, and within 2 % (kmax*a = 16 and a 256^2 grid: the
    # truncation of the sinc tail and the periodic images of a static 1/r field, ~1 %)
    med = ElasticMedium(2.0e8, 1.0e8, 1800.0)
    load = RectangularLoad(1.0, 0.4, 0.2)
    ref = love_centre(load, med)
    r = T.line_response(Ground((), med), load, x=[0.0], tolerance=1e-4)
    assert abs(r.u[0].real / ref - 1) < 1e-3
    x, y, u, info = T.fft2_surface_field(Ground((), med), load, 256, 80.0)
    assert np.all(np.isfinite(u))
    assert abs(u[128, 128].real / ref - 1) < 0.02


def test_stationary_line_equals_hankel():
    # c = 0: the line path (ky adaptive, kx direct sum) against an independent 1-D Hankel-type
    # integral; both resolve a damped ground (loss 0.3) to ~1e-4, allow 0.1 %
    g = damped_halfspace(0.3)
    load = RectangularLoad(1.0, 0.15, 0.15, 64.0, 0.0)
    xs = np.array([0.0, 0.5, 1.5])
    r = T.line_response(g, load, x=xs, tolerance=1e-4)
    ref = hankel_line(g, load, xs)
    assert np.max(np.abs(r.u - ref)) < 1e-3 * np.abs(ref[0])


def test_line_path_equals_fft2_moving_damped():
    # loss 0.3 damps the images of the fft2 period (dk = 0.078, period 80 m) by e^-6: both
    # converge; the fft2 truncation kmax*a = 20 leaves ~0.1 %; allow 0.5 % on u_max
    g = damped_halfspace(0.3)
    load = RectangularLoad(1.0, 0.5, 0.5, 30.0, 120.0)
    x, y, u, info = T.fft2_surface_field(g, load, 1024, 40.0)
    uf = np.abs(u[:, 512]).max()
    r = T.line_response(g, load, tolerance=1e-4)
    ul = np.abs(r.u).max()
    assert abs(ul / uf - 1) < 5e-3


def test_ky_integral_real_signal_symmetry():
    # J(-kx; -omega) = conj(J(kx; omega)): real loads give real responses;
    # both sides run the same adaptive path: round-off and tolerance only, 1e-8
    g = damped_halfspace(0.1)

    class L:
        def __init__(s, om):
            s.omega, s.speed, s.half_length, s.half_width = om, 80.0, 0.15, 0.15
            s._l = RectangularLoad(1.0, 0.15, 0.15)

        def spectrum(s, kx, ky):
            return s._l.spectrum(kx, ky)

    kx = np.array([0.3, 1.2, 3.0])
    st = T._Stats()
    flex = T.CountingFlexibility(surface_flexibility)
    Jp = T._ky_integrals(flex, g, L(400.0), kx, 0.0, 1e-6, 300.0, st)
    Jm = T._ky_integrals(flex, g, L(-400.0), -kx, 0.0, 1e-6, 300.0, st)
    assert np.max(np.abs(Jm - np.conj(Jp))) < 1e-6 * np.max(np.abs(Jp))


def test_moving_constant_load_is_not_front_back_symmetric():
    # f = 0, c > 0 with damping: the loss carries sgn(Omega) = -sgn(kx), which makes the
    # basin lag behind the load (|u(-x)| != |u(x)|); at c = 0 it is symmetric (round-off)
    g = damped_halfspace(0.2)
    xs = np.array([-1.0, 1.0])
    moving = T.line_response(g, RectangularLoad(1.0, 0.15, 0.15, 0.0, 150.0), x=xs, tolerance=1e-4).u
    still = T.line_response(g, RectangularLoad(1.0, 0.15, 0.15, 0.0, 0.0), x=xs, tolerance=1e-4).u
    assert abs(abs(moving[0]) / abs(moving[1]) - 1) > 1e-2
    assert abs(abs(still[0]) / abs(still[1]) - 1) < 1e-6


def test_line_path_converges_under_refinement():
    # u_max under tolerance 1e-3, 1e-4, 1e-5 (kmax follows the tolerance): successive changes shrink, the last
    # below 0.1 % (the stated convergence criterion)
    g = damped_halfspace(0.1)
    load = RectangularLoad(1.0, 0.15, 0.15, 64.0, 150.0)
    u = [np.abs(T.line_response(g, load, tolerance=t).u).max() for t in (1e-3, 1e-4, 1e-5)]
    d1, d2 = abs(u[1] - u[0]), abs(u[2] - u[1])
    assert d2 < d1
    assert d2 < 1e-3 * u[2]


def test_fft2_grid_refinement_converges():
    # static Love case: doubling kmax at fixed dk shrinks the fft2 error
    med = ElasticMedium(2.0e8, 1.0e8, 1800.0)
    load = RectangularLoad(1.0, 0.3, 0.3)
    ref = love_centre(load, med)
    errs = []
    for n, km in ((128, 20.0), (256, 40.0), (512, 80.0)):
        x, y, u, _ = T.fft2_surface_field(Ground((), med), load, n, km)
        errs.append(abs(u[n // 2, n // 2].real / ref - 1))
    assert errs[2] < errs[1] < errs[0]
