"""The singular points of the line path's kx integrand (poro_model.line_singularities) and their
use: breakpoints of the kx panels, and the convergence check's trigger (transforms.check_mode).

References are independent of the scan of h = 1/G along the line: the ky integral J itself,
sampled densely along kx by the line path's ky quadrature, and tight line solves.
"""

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.signal import find_peaks

from poro_model import transforms as T
from poro_model.case import load_case
from poro_model.ground.stiffness import surface_flexibility
from poro_model.line_singularities import LineSingularities, graded_breakpoints, line_singularities

K7 = load_case("examples/cases/seed_4_1_K1e-7.toml")
VISCO = load_case("examples/cases/seed_4_1_viscoelastic1.toml")
V_S_BIOT = float(K7.ground.layers[0].medium.shear_speed)      # 259.1 m/s
V_S_VISCO = float(VISCO.ground.layers[0].medium.shear_speed)  # 234.7 m/s


def _k7(ratio):
    return replace(K7.load, frequency=64.0, speed=ratio * V_S_BIOT)


def _visco_lossy(eta=1e-3):
    top = VISCO.ground.layers[0]
    return replace(VISCO.ground, layers=(replace(top, medium=replace(top.medium, loss_factor=eta)),))


def _hp(k, a=0.15):
    """(n + 1/2) pi / a >= k: the line path's truncation rounding."""
    return (math.ceil(k * a / math.pi - 0.5) + 0.5) * math.pi / a


def test_located_singular_points_are_the_peaks_of_J_along_the_line():
    # K = 1e-7, 64 Hz, 1.075 v_S: the modes met by the Doppler line at 0.3 < kx < 0.9 rad/m are
    # inverse-square-root peaks of |J| (d ~ 3e-3 - 8e-3 from the axis). J sampled every 5e-4
    # rad/m by the ky quadrature (tol 1e-6): every peak of |J| (prominence 0.05 in ln|J|) has a
    # located point within 2 d + 2 samples (a peak of |A / sqrt(kx - kx* - i d)| sits at Re kx*),
    # and all but one of the located points with d < 0.01 in the range have a peak (the one at
    # 0.399 is a dip of |1/G| without a peak of |J|: a mode that barely reaches the surface,
    # whose pole nearly cancels against a zero of G; a breakpoint there costs one panel)
    load = _k7(1.075)
    s = line_singularities(K7.ground, load, -5.0, 5.0)
    kx = np.linspace(0.3, 0.9, 1201)
    J = T._ky_integrals(surface_flexibility, K7.ground, load, kx, 0.0, 1e-6, 300.0, T._Stats())
    peaks, _ = find_peaks(np.log(np.abs(J)), prominence=0.05)
    assert peaks.size >= 5
    h = kx[1] - kx[0]
    for k in kx[peaks]:
        j = np.argmin(np.abs(s.kx - k))
        assert abs(s.kx[j] - k) <= 2 * s.distance[j] + 2 * h, (k, s.kx[j], s.distance[j])
    sharp = (s.kx > 0.31) & (s.kx < 0.89) & (s.distance < 0.01)
    assert sharp.sum() >= 6
    found = [np.min(np.abs(kx[peaks] - k)) <= 2 * d + 2 * h for k, d in zip(s.kx[sharp], s.distance[sharp])]
    assert sum(found) >= sharp.sum() - 1
    # and the scan is cheap against a line solve (> 3e5 G evaluations at tolerance 1e-3)
    assert s.evaluations < 5000


def test_bad_range_is_rejected():
    with pytest.raises(ValueError, match="kx range"):
        line_singularities(K7.ground, _k7(1.0), 1.0, 1.0)


def test_graded_breakpoints_hug_each_point_down_to_its_distance():
    s = LineSingularities(np.array([1.0]), np.array([1e-3]), 0, 0.01)
    bp = np.sort(graded_breakpoints(s, 0.5, 1e-8))
    gaps = np.diff(bp)
    assert 1.0 in bp
    assert gaps.min() == pytest.approx(5e-4)            # d / 2 on each side of kx*
    assert gaps.max() <= 0.5 * 0.75 + 1e-12              # grows by GRADING up to the panel width


def test_breakpoints_at_the_singular_points_save_evaluations():
    # viscoelastic 1 (loss 1e-3), 64 Hz, 0.96 v_S, tolerance 1e-4, no check: with breakpoints at
    # Re kx* the adaptive kx rule needs 32 % fewer G evaluations (measured 1.73e6 against
    # 2.55e6) for the same answer; switched off, the count goes back up
    ground, load = _visco_lossy(), replace(VISCO.load, speed=0.96 * V_S_VISCO)
    old = T.SINGULAR_BREAKPOINTS
    try:
        T.SINGULAR_BREAKPOINTS = "off"
        off = T.line_response(ground, load, tolerance=1e-4, check=False)
        T.SINGULAR_BREAKPOINTS = "points"
        on = T.line_response(ground, load, tolerance=1e-4, check=False)
    finally:
        T.SINGULAR_BREAKPOINTS = old
    top = float(np.max(np.abs(on.u)))
    assert np.max(np.abs(on.u - off.u)) / top < 1e-3
    assert on.info["evaluations"] < 0.85 * off.info["evaluations"]


@pytest.mark.parametrize("ratio", [1.075, 1.087])
def test_the_trigger_fires_on_K1e7_near_1_08_vs(ratio):
    # the a-priori part (the plan's scan) and the plain solve's diagnosis
    load = _k7(ratio)
    assert T.near_real_pole(K7.ground, load, 1e-3)
    plain = T.line_response(K7.ground, load, tolerance=1e-3, check=False)
    assert T.check_mode(plain.info) == "truncation"
    assert plain.info["kx_singular_reach"] > plain.info["kmax_x"]


def test_the_trigger_stays_off_on_the_damped_default_case():
    # soil loss 0.03 (Im k_S / Re k_S = 0.015), 96 m/s at 30 Hz, tolerance 1e-4: converged already
    # (2e-4 between tolerances 1e-3 and 1e-4); no singular point beyond kx_max, |J| ~ kx^-0.98
    from poro_model.fmu.build import DEFAULT_CASE

    case = load_case(DEFAULT_CASE)
    load = replace(case.load, speed=96.0, frequency=30.0)
    assert not T.near_real_pole(case.ground, load)
    plain = T.line_response(case.ground, load, tolerance=1e-4)
    assert plain.info["check_reason"] is None and "check" not in plain.info


@pytest.mark.slow
def test_the_checked_K1e7_answer_is_honest():
    # K = 1e-7, 64 Hz, 1.075 v_S (fig. 3(a)/4(a)): the damping threshold (Im k_S / Re k_S =
    # 0.0134 > 0.01) left it unchecked and 3.6 % low at tolerance 1e-3. The Doppler line meets
    # the Biot layer's high-frequency Rayleigh wave beyond kx_max (the scan's far point, ~ -120
    # rad/m, d ~ 140): the truncation check runs, and its answer agrees with a tight solve
    # (tolerance 1e-5, kx_max ~ 4000 rad/m, a wider window; no check) within its error estimate.
    load = _k7(1.075)
    res = T.line_response(K7.ground, load, tolerance=1e-3)
    assert res.info["check_reason"] == "singular point beyond kx_max"
    assert len(res.info["check"]) >= 2
    w = 1.5 * res.info["window"]
    ref = T.line_response(K7.ground, load, x=np.linspace(-w, w, 1201), window=w, tolerance=1e-5,
                          kmax=_hp(4000.0), check=False)
    u_ref = float(np.max(np.abs(ref.evaluate(res.x)[0])))
    u_plain, u = res.info["check"][0][1], float(np.max(np.abs(res.u)))
    assert u_plain / u_ref - 1 < -0.02                       # the unchecked answer
    assert abs(u / u_ref - 1) <= res.info["error_estimate"]
    assert abs(u / u_ref - 1) < 2e-3


def test_check_mode_reads_the_plan_and_the_tail():
    base = {"kmax_x": 178.0, "kx_axis_singularities": 0, "kx_singular_reach": 50.0,
            "kx_tail_decay": [1.2, 1.1]}
    assert T.check_mode(dict(base)) is None
    assert T.check_mode(dict(base, kx_axis_singularities=1)) == "tolerance"
    assert T.check_mode(dict(base, kx_singular_reach=400.0)) == "truncation"
    assert T.check_mode(dict(base, kx_tail_decay=[1.2, 0.5])) == "truncation"
    assert T.check_mode(dict(base, kx_tail_decay=None)) is None


def test_singular_maps_cover_the_same_panels():
    k9 = load_case("examples/cases/seed_4_1_K1e-9.toml")
    p = T._line_plan(k9.ground, replace(k9.load, frequency=64.0, speed=0.5 * V_S_BIOT), None, 1e-4, None, None,
                     None, 801)
    lo, hi, (origin, scale, two) = T._singular_maps(p)
    mapped = np.isfinite(origin)
    assert mapped.sum() >= 0.5 * p.sing.kx.size        # most of K = 1e-9's points are sharp
    assert np.all(np.isin(origin[mapped], p.sing.kx))
    # a panel between two sharp points: one panel in the two-sided map, both ends singular
    assert two.sum() >= 3 and np.all(mapped[two]) and np.all(scale[two] > 0)
    assert np.all(np.isin(origin[two] + scale[two], p.sing.kx))
    # the mapped panels' k ranges: [k*, k* + W] or [k* - |W|, k*]; with the others they tile
    # the dynamic range as the planned panels do
    a = np.where(mapped, np.minimum(origin, origin + scale), lo)
    b = np.where(mapped, np.maximum(origin, origin + scale), hi)
    order = np.argsort(a)
    assert a[order][0] == p.lo.min() and b[order][-1] == p.hi.max()
    assert np.allclose(a[order][1:], b[order][:-1], rtol=0, atol=1e-12)


def test_singular_maps_save_kx_lines_at_the_same_accuracy(monkeypatch):
    # J ~ (kx - kx*)^(-1/2) next to each sharp singular point: in u (kx = kx* + W u^2) the
    # adaptive rule needs no geometric refinement towards kx*. Measured on K = 1e-9 at 0.5 and
    # 0.9 v_S: 23 % fewer kx lines, the same error against tolerance 1e-6 (K = 1e-7, whose
    # points are broad, is left as it was: within 2 % of the lines)
    k9 = load_case("examples/cases/seed_4_1_K1e-9.toml")
    load = replace(k9.load, frequency=64.0, speed=0.5 * V_S_BIOT)
    ref = T.line_response(k9.ground, load, tolerance=1e-6, check=False)
    out = {}
    for on, two in ((False, False), (True, False), (True, True)):
        monkeypatch.setattr(T, "SINGULAR_MAP", on)
        monkeypatch.setattr(T, "TWO_SIDED_MAP", two)
        r = T.line_response(k9.ground, load, tolerance=1e-4, check=False)
        out[on, two] = (r.info["kx_lines_evaluated"], np.max(np.abs(r.u - ref.u)) / np.max(np.abs(ref.u)), r.u)
    assert out[True, False][0] < 0.9 * out[False, False][0]
    # a panel between two sharp points in one two-sided map instead of two halves: measured
    # 7 % fewer kx lines again (1225 against 1315), the same error (3.14e-4 against 3.17e-4)
    assert out[True, True][0] < 0.96 * out[True, False][0]
    # the solves agree within their tolerance, and their error against the tight solve is
    # the same (3.1e-4 and 3.2e-4 measured: it lies elsewhere than at the mapped panels)
    for mapped in ((True, False), (True, True)):
        assert np.max(np.abs(out[mapped][2] - out[False, False][2])) <= 1e-4 * np.max(np.abs(ref.u))
        assert out[mapped][1] <= 1.05 * out[False, False][1]
