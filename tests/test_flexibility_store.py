"""The G(kr, Omega) store (poro_model.ground.flexibility_store) against the direct path.

The store interpolates kr G on adaptive Chebyshev panels held to tol * STORE_SAFETY of the
scale |kr G| at K_dyn; the transforms built on it must agree with the direct evaluation to a
small fraction of their own tolerance (damped grounds, where the poles are off the real axis).
"""

import math

import numpy as np
import pytest

from poro_model import transforms as T
from poro_model.case import load_case
from poro_model.fmu.build import DEFAULT_CASE
from poro_model.ground.flexibility_store import STORE_SAFETY, FlexibilityStore
from poro_model.ground.layers import Ground
from poro_model.ground.materials import ElasticMedium
from poro_model.ground.stiffness import surface_flexibility
from poro_model.loads import RectangularLoad
from poro_model.receptance import Envelope, ReceptanceTable
from poro_model.receptance.table import table_grid
from poro_model.transforms import line_flexibility, line_response

CASE = load_case(DEFAULT_CASE)   # soil loss 0.03, viscous track


def test_store_interpolates_g_within_its_tolerance():
    # |kr (G_store - G)| <= tol * STORE_SAFETY * S (S = |kr G| at K_dyn) at 4000 random kr,
    # at 0, 10, 64 and 150 Hz (the estimate is the Chebyshev tail: allow a factor 3)
    tol = 1e-3
    store = FlexibilityStore(CASE.ground, 60.0, tol, size_scale=0.8)
    kr = np.random.default_rng(1).uniform(1e-3, 60.0, 4000)
    for f in (0.0, 10.0, 64.0, 150.0):
        w = 2 * math.pi * f
        gd = surface_flexibility(CASE.ground, kr, w) * kr
        gs = store(CASE.ground, kr, w) * kr
        assert np.max(np.abs(gs - gd)) <= 3 * tol * STORE_SAFETY * store.column(w).scale
    assert store.evaluations < 4 * 17 * 400   # a few hundred panels per Omega
    assert store.unconverged == []


def test_horner_evaluation_equals_the_chebyshev_series():
    # A column is evaluated by Horner's rule on the power series in t of each panel's
    # Chebyshev interpolant; numpy's chebval (Clenshaw's recurrence on the Chebyshev
    # coefficients) evaluates the same polynomial independently. The round-off bound of the
    # power form is 3e-15 S (_Column.__call__; observed <= 2.2e-15 S); 1e-13 S leaves room, and a wrong conversion
    # matrix or an off-by-one degree fails by O(S).
    store = FlexibilityStore(CASE.ground, 60.0, 1e-4, size_scale=0.8)
    rng = np.random.default_rng(5)
    for f in (0.0, 10.0, 64.0, 150.0):
        col = store.column(2 * math.pi * f)
        kr = np.concatenate([rng.uniform(0.0, 60.0, 3000), col.lo, col.hi])
        i = np.clip(np.searchsorted(col.lo, kr, side="right") - 1, 0, col.lo.size - 1)
        t = (2.0 * kr - (col.lo[i] + col.hi[i])) / (col.hi[i] - col.lo[i])
        ref = np.polynomial.chebyshev.chebval(t, col.coef[:, i], tensor=False)
        assert np.max(np.abs(col(kr) - ref)) <= 1e-13 * col.scale


def test_store_groups_broadcast_omega_rows_like_single_points():
    # the quadratures pass one Omega per row (broadcast along the nodes): the store groups the
    # rows; the same points with Omega materialised (grouped point by point) give the same G,
    # also with points outside the stored range (kr = 0, kr > kr_max: direct evaluation)
    store = FlexibilityStore(CASE.ground, 40.0, 1e-3, size_scale=0.8)
    rng = np.random.default_rng(2)
    om_rows = 2 * math.pi * rng.choice([5.0, 30.0, 90.0], 12)
    kr = rng.uniform(0.0, 45.0, (12, 15))
    kr[0, 0], kr[3, 7] = 0.0, 41.0
    om_b = np.broadcast_to(om_rows[:, None], kr.shape)
    assert om_b.strides[-1] == 0
    g_rows = store(CASE.ground, kr, om_b)
    g_points = store(CASE.ground, kr.ravel(), np.ascontiguousarray(om_b).ravel()).reshape(kr.shape)
    assert np.array_equal(g_rows, g_points)
    inside = (kr > 0) & (kr <= 40.0)
    g_direct = surface_flexibility(CASE.ground, kr[inside], om_b[inside])
    assert np.max(np.abs(g_rows[inside] - g_direct) / np.abs(g_direct)) < 1e-2


def test_store_locates_the_surface_wave_poles_of_a_lightly_damped_layer():
    # the refinement concentrates at the Rayleigh pole of a lightly damped half-space:
    # k_R = omega / c_R with c_R from the Rayleigh equation (ElasticMedium.rayleigh_speed)
    med = ElasticMedium(2.0e8, 1.0e8, 1800.0, 0.002)
    g = Ground((), med)
    w = 2 * math.pi * 40.0
    store = FlexibilityStore(g, 50.0, 1e-4, size_scale=0.3)
    kR = w / med.rayleigh_speed()
    poles = store.poles(w)
    assert poles.size and np.min(np.abs(poles - kR)) < 1e-3 * kR


def test_a6_store_equals_direct_on_a_damped_table_column_set(monkeypatch):
    # A6 on 10 Omega columns of the 150 Hz table grid, all kx: the store's A6 within 1e-2 tol
    # of the direct path (both at tol 1e-3), with >= 5x fewer G evaluations. The same ky
    # quadrature on the axis for both (a store's G is not continued off the axis), so that the
    # difference is the store's interpolation alone
    monkeypatch.setattr(T, "KY_CONTOUR", False)
    env = Envelope(150.0, 60.0, 10.0, ())
    kx, om, _ = table_grid(CASE.ground, CASE.track, env)
    K, W = np.meshgrid(kx, om[1::24], indexing="ij")
    vs, i_s = line_flexibility(CASE.ground, K, W, 0.8, 0.0, tolerance=1e-3, store=True)
    vd, i_d = line_flexibility(CASE.ground, K, W, 0.8, 0.0, tolerance=1e-3, store=False)
    assert np.max(np.abs(vs - vd)) < 1e-5 * np.max(np.abs(vd))
    assert i_s["evaluations"] * 5 < i_d["evaluations"]


def test_line_path_at_rest_store_equals_direct():
    # c = 0: one Omega for every kx line, so line_flexibility's store is used through A6 and
    # the soil's J; u(x) against the direct path within 1e-5 of max |u| (tol 1e-4)
    g = Ground((), ElasticMedium(2.0e8, 1.0e8, 1800.0, 0.05))
    load = RectangularLoad(1.0, 0.15, 0.15, 30.0, 0.0)
    xs = np.linspace(-8, 8, 17)
    direct = line_response(g, load, x=xs, tolerance=1e-4, store=False)
    store = FlexibilityStore(g, 1.001 * math.hypot(direct.info["kmax_x"], direct.info["kmax_y"]), 1e-4,
                             size_scale=0.15)
    fast = line_response(g, load, x=xs, tolerance=1e-4, flexibility=store)
    assert np.max(np.abs(fast.u - direct.u)) < 1e-5 * np.max(np.abs(direct.u))
    assert store.evaluations * 5 < direct.info["evaluations"]


def test_store_refuses_another_ground_and_bad_parameters():
    store = FlexibilityStore(CASE.ground, 10.0, 1e-3)
    with pytest.raises(ValueError, match="another ground"):
        store(Ground((), ElasticMedium(2.0e8, 1.0e8, 1800.0, 0.05)), [1.0], 1.0)
    with pytest.raises(ValueError, match="kr_max"):
        FlexibilityStore(CASE.ground, -1.0, 1e-3)
    with pytest.raises(ValueError, match="tolerance"):
        FlexibilityStore(CASE.ground, 1.0, 2.0)


@pytest.mark.slow
def test_table_store_equals_direct_damped_case():
    # the benchmark's damped table (soil loss 0.03, viscous track), reduced to 60 Hz, 30 m/s:
    # the rail difference T - T_rigid within 0.5 % of max |T - T_rigid| of the direct table
    env = Envelope(60.0, 30.0, 10.0, ())
    fast = ReceptanceTable.compute(CASE.ground, CASE.track, env, workers=1, store=True)
    slow = ReceptanceTable.compute(CASE.ground, CASE.track, env, workers=1, store=False)
    d = fast.delta["rail"] - slow.delta["rail"]
    assert np.max(np.abs(d)) < 5e-3 * np.max(np.abs(slow.delta["rail"]))
    assert fast.meta["evaluations"] * 5 < slow.meta["evaluations"]
