"""The line path's convergence checks (poro_model.transforms._checked, _checked_truncation).

The seed's section 4.1 viscoelastic curves near c_R changed by 36 % between tolerances 1e-3 and
1e-4 while each claimed ~1e-3. The cause, measured since: the kx truncation (the Doppler line
meets a surface-wave mode beyond kx_max), not the per-panel estimate. The checks solve a step
further (a decade in tolerance, or sqrt(10) in kx_max) while the answers differ by more than
10 x tol; when they run is transforms.check_mode (tests/test_line_singularities.py).
"""

import math
import warnings
from dataclasses import replace

import numpy as np
import pytest

from poro_model import transforms as T
from poro_model.case import load_case
from poro_model.fmu.build import DEFAULT_CASE
from poro_model.transforms import LineResult, ResolutionWarning

VISCO = load_case("examples/cases/seed_4_1_viscoelastic1.toml")
V_S = math.sqrt(1.0e8 / 1816.0)   # 234.7 m/s, the layer's shear speed


def test_near_real_pole_flags_singular_points_on_the_axis_or_beyond_the_truncation():
    # undamped: the modes are real, so the line's singular points lie on the kx axis at any
    # moving speed (the tolerance check); with loss 1e-3 only where the Doppler line meets a
    # mode beyond kx_max (0.96 v_S: the Rayleigh crossing reaches 182 > 178 1/m)
    assert T.near_real_pole(VISCO.ground, replace(VISCO.load, speed=0.96 * V_S))
    assert T.near_real_pole(VISCO.ground, replace(VISCO.load, speed=0.5 * V_S))
    assert not T.near_real_pole(VISCO.ground, replace(VISCO.load, speed=0.0))
    top = VISCO.ground.layers[0]
    lossy = replace(VISCO.ground, layers=(replace(top, medium=replace(top.medium, loss_factor=1e-3)),))
    assert T.near_real_pole(lossy, replace(VISCO.load, speed=0.96 * V_S), 1e-3)
    assert not T.near_real_pole(lossy, replace(VISCO.load, speed=0.5 * V_S), 1e-3)
    damped = load_case(DEFAULT_CASE)   # soil loss 0.03: Im k_S / Re k_S = 0.015
    assert not T.near_real_pole(damped.ground, replace(damped.load, speed=0.96 * 100.0, frequency=30.0))


def _fake(errors):
    """solve(tol) whose answer misses 1 by errors[tol] (a slowly converging integral)."""
    def solve(tol):
        key = min(errors, key=lambda k: abs(math.log(k / tol)))
        return LineResult(np.zeros(1), np.array([1.0 + errors[key]]), {"evaluations": 1})
    return solve


def test_check_goes_on_while_the_per_panel_estimate_is_optimistic():
    # misses of 36 %, 5 %, 0.2 %, 0.05 % at 1e-3 .. 1e-6: the change 1e-3 -> 1e-4 (31 %) and
    # 1e-4 -> 1e-5 (4.8 %) exceed 10 tol = 1 %; 1e-5 -> 1e-6 (0.15 %) does not
    res = T._checked(_fake({1e-3: 0.36, 1e-4: 0.05, 1e-5: 0.002, 1e-6: 0.0005}), 1e-3)
    assert res.info["tolerance_used"] == pytest.approx(1e-6)
    assert res.info["error_estimate"] == pytest.approx(0.0015 / 1.0005, rel=1e-9)
    assert abs(res.u[0] - 1.0) <= res.info["error_estimate"]     # the estimate is honest here
    assert [t for t, _ in res.info["check"]] == pytest.approx([1e-3, 1e-4, 1e-5, 1e-6])


def test_check_warns_when_it_cannot_converge_and_stops_when_converged():
    with pytest.warns(ResolutionWarning, match="not converged"):
        T._checked(_fake({1e-4: 0.5, 1e-5: 0.2, 1e-6: 0.05}), 1e-4)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = T._checked(_fake({1e-4: 1e-5, 1e-5: 2e-6}), 1e-4)
    assert r.info["tolerance_used"] == pytest.approx(1e-5)



def _line(u, x, kmax=None):
    return LineResult(np.asarray(x, float), np.asarray(u, complex), {"evaluations": 1, "kmax_x": kmax})


def test_the_check_leaves_out_the_load_edges_where_the_truncation_converges_slowly():
    # at x = +-a the truncated kx integral converges like 1 / (kmax a) whatever the poles do
    # (seed 4.1 case, 0.8 v_S: 1.1e-3 between tolerances 1e-4 and 1e-5 at x = a, <= 4.7e-4
    # one sample away): the change is measured outside |x -+ a| < pi / kmax
    a, kmax = 0.15, 500.0
    x = np.linspace(-1.0, 1.0, 201)                    # includes x = -0.15 and 0.15
    base = np.where(x == 0.0, 2.0, 1.0)                # the maximum, 2, at x = 0
    prev = _line(base, x, kmax)
    du = np.where(np.isclose(np.abs(x), a), 5e-3, 1e-5)
    cur = _line(base + du, x)
    assert T._change(cur, prev, ()) == pytest.approx(5e-3 / (2 + 1e-5))
    assert T._change(cur, prev, (-a, a)) == pytest.approx(1e-5 / (2 + 1e-5))
    # a point one band away counts again
    du_near = np.where(np.isclose(np.abs(x), a + 0.01), 5e-3, 1e-5)     # 0.01 m > pi/500
    assert T._change(_line(base + du_near, x), prev, (-a, a)) == pytest.approx(5e-3 / (2 + 1e-5))
    # the maximum's change counts wherever it lies: an edge peak that grows
    edge_peak = np.where(np.isclose(x, -a), 3.0, 1.0)
    grown = np.where(np.isclose(x, -a), 3.03, 1.0)
    assert T._change(_line(grown, x), _line(edge_peak, x, kmax), (-a, a)) == pytest.approx(0.03 / 3.03)
    # only edge points asked for: they are all that can be compared
    xe = np.array([-a, a])
    assert T._change(_line([1.0, 1.002], xe), _line([1.0, 1.0], xe, kmax), (-a, a)) == \
        pytest.approx(0.002 / 1.002)


@pytest.mark.slow
def test_viscoelastic_near_c_r_is_converged_with_the_check():
    # the seed's 4.1 viscoelastic 1 case with the figures' loss factor 1e-3 (the case file's
    # layer is lossless: its trapped modes are real poles, the moving harmonic load has no
    # answer without a loss, and the API refuses it; a tolerance-1e-3 solve of it took > 2
    # CPU-min), 64 Hz, c = 0.96 v_S (just above its c_R): the checked answer agrees with an
    # independent tight solution (tol 1e-5, a 1.5x wider window, so other kx nodes; no check)
    # within the reported error estimate (and within 1 %, the check's acceptance 10 x tol)
    top = VISCO.ground.layers[0]
    ground = replace(VISCO.ground, layers=(replace(top, medium=replace(top.medium, loss_factor=1e-3)),))
    load = replace(VISCO.load, speed=0.96 * V_S)
    xs = np.linspace(-3, 3, 61)
    new = T.line_response(ground, load, x=xs, tolerance=1e-3)
    assert new.info.get("error_estimate") is not None            # the check ran
    window = 1.5 * new.info["window"]
    ref = T.line_response(ground, load, x=xs, tolerance=1e-5, window=window, check=False)
    plain = T.line_response(ground, load, x=xs, tolerance=1e-3, check=False)
    u_plain, u_new, u_ref = (float(np.max(np.abs(r.u))) for r in (plain, new, ref))
    assert abs(u_new / u_ref - 1) <= max(new.info["error_estimate"], 1e-3)
    assert abs(u_new / u_ref - 1) < 0.01
    # and the check mattered: measured +1.28 % unchecked (the kx truncation), -0.049 % checked
    assert abs(u_plain / u_ref - 1) > 5 * abs(u_new / u_ref - 1)


@pytest.mark.slow
def test_check_catches_the_36_percent_of_the_viscoelastic_figure_curve():
    # the figure run's worst point (examples/paper/README.md, accuracy): viscoelastic 2 with
    # the figures' loss factor 1e-3, 64 Hz, c = 241.2 m/s (near its c_R): tolerance 1e-3 gave
    # u_max 36 % below tolerance 1e-4 while each claimed ~1e-3. With the check (the default
    # there) the answer is that of an independent tight solution (tolerance 1e-5, a wider x
    # window, so other kx nodes; no check) within 1 %; the check's own history shows the jump.
    case = load_case("examples/cases/seed_4_1_viscoelastic2.toml")
    top = case.ground.layers[0]
    ground = replace(case.ground, layers=(replace(top, medium=replace(top.medium, loss_factor=1e-3)),))
    load = replace(case.load, speed=241.2)
    assert T.near_real_pole(ground, load, 1e-3)     # its kx_max: the crossing reaches 480 > 178 1/m
    res = T.line_response(ground, load, tolerance=1e-3)
    window = 1.5 * res.info["window"]
    ref = T.line_response(ground, load, x=np.linspace(-window, window, 1201), tolerance=1e-5,
                          window=window, check=False)
    u_ref = float(np.max(np.abs(ref.u)))
    (t0, u_plain), (t1, u_next) = res.info["check"][:2]
    # the cause is the kx truncation (the same tolerance with kx_max = 1644 1/m is within 3e-5
    # of the tight solve): the Doppler line meets the layer's Rayleigh wave far beyond kx_max
    # (near c_R, at ~ -390 1/m), so the check raises kx_max, at tolerance 1e-3
    assert res.info["check_reason"] == "singular point beyond kx_max"
    assert (t0, t1) == pytest.approx((1e-3, 1e-3))
    assert res.info["kmax_used"] > 3 * res.info["check_kmax"][0]
    assert u_plain / u_ref - 1 < -0.2                   # the unchecked tolerance-1e-3 answer
    assert u_next / u_plain - 1 > 0.2                   # the jump the check sees
    assert abs(float(np.max(np.abs(res.u))) / u_ref - 1) < 0.01


def _bump_line(x, amplitude, x0=0.005, sigma=1e-3, kmax=None):
    """A line 0.5 + amplitude exp(-(x - x0)^2 / 2 sigma^2) as a kx sum (nodes and weights, like
    the line path's), sampled at x."""
    k = np.linspace(-6.0 / sigma, 6.0 / sigma, 4001)
    w = amplitude * sigma / math.sqrt(2 * math.pi) * np.exp(-0.5 * (k * sigma) ** 2 - 1j * k * x0) * (k[1] - k[0])
    nodes, weights = np.append(k, 0.0), np.append(w, 0.5)[None, :]
    res = LineResult(x, None, {"evaluations": 1, "kmax_x": kmax}, None, nodes, weights)
    res.u = res.evaluate(x)[0]
    return res


def test_the_check_sees_a_peak_between_the_samples():
    # a 1 mm wide peak between two samples 10 mm apart (like the edge peak of a load near c_R)
    # grows by 5 %: the samples barely move, the line's maximum does
    x = np.linspace(-1.0, 1.0, 201)
    prev, cur = _bump_line(x, 1.0, kmax=500.0), _bump_line(x, 1.05)
    assert np.max(np.abs(cur.u - prev.u)) < 1e-4                 # what the samples see
    assert T._change(cur, prev, (-0.15, 0.15)) == pytest.approx(0.05 / 1.55, rel=1e-3)


def test_truncation_check_raises_kmax_until_two_solves_agree():
    # a fake solve whose answer misses 1 by 3 / kmax (the edge term of a slowly decaying tail):
    # at tol 1e-3 the check goes on while two kx_max a factor sqrt(10) apart differ by > 1 %
    def solve(tol, km=None, kym=None):
        km = 178.0 if km is None else km
        return LineResult(np.zeros(1), np.array([1.0 - 3.0 / km]), {"evaluations": 1, "kmax_x": km,
                                                                   "kmax_y": 178.0, "half_length": 0.15})
    first = solve(1e-3)
    res = T._checked_truncation(solve, first, 1e-3, ())
    kms = res.info["check_kmax"]
    assert kms[0] == 178.0 and all(b > 3.0 * a for a, b in zip(kms[:-1], kms[1:]))
    # changes 3/178 - 3/kms[1] = 1.2 % (> 1 %), then 0.4 %: two steps
    assert len(kms) == 3
    assert res.info["error_estimate"] <= 10 * 1e-3
    assert res.info["evaluations"] == 3
    assert abs(res.u[0] - 1.0) <= 3.0 / kms[-1] + 1e-12
