"""The truncation check's reuse of kx lines (poro_model.transforms._LineMemo, _nested_panels).

A truncation check re-solves the line path with kx_max raised by sqrt(10), at the same tolerance
and ky_max. Each kx line's J is its own adaptive ky integral, so a re-solve that keeps the
previous dynamic panels meets most of its kx nodes again; the memo hands their J back instead
of solving them afresh. What must hold: the re-solves give what fresh solves give (the same
nodes, the same J: equal to round-off), and cost less.
"""

import math
from dataclasses import replace

import numpy as np
import pytest

from poro_model import transforms as T
from poro_model.case import load_case

CASE = load_case("examples/cases/seed_4_1_K1e-9.toml")
V_S = math.sqrt(1.0e8 / (0.6 * 1816.0 + 0.4 * 1000.0))   # 259.1 m/s
LOAD = replace(CASE.load, frequency=64.0, speed=0.5 * V_S)


def test_memo_returns_what_it_was_given_and_solves_only_new_lines():
    memo = T._LineMemo()
    calls = []

    def compute(k):
        calls.append(k.copy())
        return np.stack([k + 1j, 2 * k])

    key = (1e-3, 100.0, 0.0, False)
    a = memo.values(key, np.array([0.5, -1.0, 2.0]), compute)
    b = memo.values(key, np.array([2.0, 3.0, -1.0, 3.0]), compute)
    assert np.array_equal(a[:, 0], [0.5 + 1j, 1.0])
    assert np.array_equal(b, np.stack([np.array([2.0, 3.0, -1.0, 3.0]) + 1j, [4.0, 6.0, -2.0, 6.0]]))
    assert np.array_equal(calls[1], [3.0, 3.0])          # only the lines not met before
    assert memo.hits == 2
    memo.values((1e-4, 100.0, 0.0, False), np.array([2.0]), compute)   # another tolerance: cleared
    assert np.array_equal(calls[2], [2.0]) and memo.k.size == 1


def test_nested_panels_keep_the_previous_panels_and_cover_the_range():
    p = T._line_plan(CASE.ground, LOAD, None, 1e-3, None, None, None, 801)
    bp = np.array([-2 * p.KA, -1.7 * p.KA, 1.3 * p.KA, 2 * p.KA])
    lo, hi, kept = T._nested_panels(p, bp, -2 * p.KA, 2 * p.KA, 0.5)
    assert kept == p.lo.size
    inside = (lo >= p.k_lo) & (hi <= p.KA)
    assert np.array_equal(np.sort(lo[inside]), np.sort(p.lo)) and np.array_equal(np.sort(hi[inside]), np.sort(p.hi))
    order = np.argsort(lo)
    assert lo[order][0] == -2 * p.KA and hi[order][-1] == 2 * p.KA
    assert np.allclose(lo[order][1:], hi[order][:-1], rtol=0, atol=1e-12)        # no gap, no overlap
    assert np.max((hi - lo)[~inside]) <= 0.5 + 1e-12
    assert np.isin([-1.7 * p.KA, 1.3 * p.KA], lo).all()                          # split at the new points


def test_truncation_check_reuses_lines_and_agrees_with_fresh_solves():
    tol = 1e-3
    res = T.line_response(CASE.ground, LOAD, tolerance=tol, check="truncation")
    kms, hist = res.info["check_kmax"], res.info["check"]
    assert len(kms) >= 2
    first = T.line_response(CASE.ground, LOAD, tolerance=tol, check=False)
    fresh = [first] + [T.line_response(CASE.ground, LOAD, tolerance=tol, kmax=km, ky_max=first.info["kmax_y"],
                                       check=False) for km in kms[1:]]
    # the same nodes and J: each step's u_max equals the fresh solve's to round-off (the sums
    # run in another order); the fresh steps are what the check did before the memo
    for (_t, u), f in zip(hist, fresh):
        assert u == pytest.approx(float(np.max(np.abs(f.u))), rel=1e-10)
    assert np.allclose(res.u, fresh[-1].u, rtol=0, atol=1e-10 * np.max(np.abs(res.u)))
    # ... at a fraction of the cost: the last re-solve keeps the previous dynamic panels and
    # solves anew only the lines of its smooth range (coarse panels from KA to the new kx_max)
    assert res.info["kx_panels_kept"] > 0
    last = T._line_plan(CASE.ground, LOAD, None, tol, kms[-1], first.info["kmax_y"], None, 801)
    coarse_lines = last.cmid.size * T._NC * len(last.signs)
    assert res.info["kx_lines_evaluated"] - res.info["kx_lines_reused"] <= coarse_lines
    spent = sum(f.info["evaluations"] for f in fresh)
    assert res.info["evaluations"] < 0.6 * spent
