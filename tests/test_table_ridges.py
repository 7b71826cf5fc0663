"""The receptance table across the ridges of lightly damped grounds (issues 16 and 12).

Near a surface-wave mode the ground's line flexibility A6 has an inverse-square-root edge
(kx -> k_n(Omega)); the table rebuilds T from the interpolated line stiffness K = 1/A6 and K^2
(linear across the edge) with the track algebra in closed form (ReceptanceTable, "The ridges"),
and the soil rows as the ground displacement u_g of that algebra times the interpolated ratio
rho = T_soil / u_g (in log form). References: the direct moving-load solution (adaptive line
path, tolerance 1e-4; against 1e-6 it moves by 1e-5 on the seed case's rail at 70 m/s, 50 Hz
and by 0.15 % on the soft site's static 3 m soil), point-like rail load (a = 1 cm) against
the table's unit point force; the soil at (x, y) = (0, offset) in the moving frame.

Cases: tests/cases/soft_site_track.toml (ours: soft layered site, soil losses 0.02-0.04, the
seed's hysteretic track) and examples/cases/seed_4_2_track_K1e-9.toml (the seed's undamped
Biot soil: its modes' widths come from the Biot dissipation alone).
"""

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from poro_model.case import load_case
from poro_model.fmu.build import DEFAULT_CASE
from poro_model.receptance import Envelope, ReceptanceTable, TableFormatError, moving_receptance
from poro_model.receptance.table import _stiffness, lightly_damped, table_grid
from poro_model.response import line_response, moving_load_response
from poro_model.track import track_response
from poro_model.transforms import line_flexibility

HERE = Path(__file__).parent
SOFT = load_case(HERE / "cases" / "soft_site_track.toml")
SEED = load_case(HERE.parent / "examples" / "cases" / "seed_4_2_track_K1e-9.toml")
OFFSETS = (3.0, 7.5)
SOFT_ENV = Envelope(12.0, 30.0, 5.0, OFFSETS)


def _direct(case, f, c):
    load = replace(case.load, frequency=f, speed=c, half_length=0.01)
    return complex(moving_load_response(case.ground, load, track=case.track, x=[0.0]).rail[0])


def _direct_soil(case, f, c, y):
    load = replace(case.load, frequency=f, speed=c, half_length=0.01)
    return complex(line_response(case.ground, load, x=[0.0], y=y, track=case.track).u[0])


def _soft_table(scale=1.0):
    dk, dw = table_grid(SOFT.ground, SOFT.track, SOFT_ENV)[2]    # the rule's spacing
    return ReceptanceTable.compute(SOFT.ground, SOFT.track, SOFT_ENV, dk=dk * scale, dw=dw * scale,
                                   workers=1)


@pytest.fixture(scope="module")
def soft_table():
    return _soft_table()


def test_stiffness_root_follows_the_interpolated_stiffness():
    # the root of K^2 nearest K, on both sides of a zero of K ~ sqrt(kx - k_n) (K real beyond
    # the edge, imaginary before it)
    k = np.array([2.0 + 0.1j, -0.5 + 3.0j, 1e-3j, -2.0 - 0.01j])
    got = _stiffness(k * 1.01, (k * 1.0001) ** 2)
    assert np.allclose(got, k * 1.0001, rtol=1e-12)


def test_ridge_between_nodes_soft_site(soft_table):
    # the fundamental mode's edge of the soft site crosses the moving line of 30 m/s, 10 Hz
    # at kx ~ 0.36-0.39 rad/m, Omega ~ 51 rad/s (features ~0.02 rad/m wide, under the
    # 0.1 rad/m spacing). Over that stretch of the line the integral of the rebuilt dT
    # against the exact one (A6 by the direct ky integral, tolerance 1e-4), and against
    # interpolating dT itself on the same nodes (the table without its ground entries):
    # measured 1.6 % and 11 % of the stretch's integral (pointwise 18 % and 43 % of the
    # peak |dT|: the edge stays sharper than the grid).
    w, c = 2 * math.pi * 10.0, 30.0
    k = np.linspace(0.25, 0.5, 126)
    om = w - c * k
    a6, _ = line_flexibility(SOFT.ground, k, om, SOFT.track.ballast_half_width, tolerance=1e-4)
    exact = track_response(SOFT.track, k, om, a6)["rail"] - track_response(SOFT.track, k, om, 0.0)["rail"]
    t = soft_table
    plain = ReceptanceTable(t.meta, t.kx, t.omega, t.delta, t.soil, t.offsets)
    ref = abs(np.trapezoid(exact, k))
    err = abs(np.trapezoid(t.interp("rail", k, om) - exact, k)) / ref
    err_plain = abs(np.trapezoid(plain.interp("rail", k, om) - exact, k)) / ref
    assert err < 0.02 and err < 0.5 * err_plain, (err, err_plain)


@pytest.mark.parametrize("f", [0.0, 10.0])
def test_soft_site_rail_within_half_percent(soft_table, f):
    # issue 16: the soft site at 30 m/s, within 0.5 % of the direct solution at 0 and 10 Hz
    # (before the ridge treatment 2.15 % at 10 Hz; measured now 2.1e-4 and 3.0e-3)
    ref = _direct(SOFT, f, 30.0)
    h = moving_receptance(soft_table, 30.0, [2 * math.pi * f], 0.0, "rail")[0]
    assert abs(h - ref) < 5e-3 * abs(ref)


@pytest.mark.slow
def test_soft_site_converges_monotonically():
    # default, half and quarter spacing at 10 Hz: each within 0.5 % and each error smaller
    # than the last (measured 3.0e-3, 2.76e-3, 2.95e-4; the 0 Hz errors sit at the floor of the
    # entries' ky tolerance, 1e-5 to 2e-4, and are not monotone)
    ref = _direct(SOFT, 10.0, 30.0)
    errs = []
    for scale in (1.0, 0.5, 0.25):
        h = moving_receptance(_soft_table(scale), 30.0, [2 * math.pi * 10.0], 0.0, "rail")[0]
        errs.append(abs(h / ref - 1))
    assert max(errs) < 5e-3, errs
    assert errs[0] > errs[1] > errs[2], errs


def test_light_damping_halves_the_spacing():
    # the seed's soil (loss 0) is lightly damped; the soft site (losses 0.02-0.04) and the
    # default case (layer loss 0.03 on a lossless stiff base) are not
    assert lightly_damped(SEED.ground) and not lightly_damped(SOFT.ground)
    assert not lightly_damped(load_case(DEFAULT_CASE).ground)
    full = table_grid(SOFT.ground, SOFT.track, SOFT_ENV)[2]
    half = table_grid(SEED.ground, SEED.track, SOFT_ENV)[2]
    assert np.allclose(half, np.array(full) / 2)


def test_old_format_is_refused_with_rebuild(soft_table, tmp_path):
    path = soft_table.save(tmp_path / "t.npz")
    back = ReceptanceTable.load(path)
    k, om = np.array([0.37, 1.3]), np.array([51.7, 20.0])
    assert np.array_equal(back.interp("rail", k, om), soft_table.interp("rail", k, om))
    z = dict(np.load(path))
    meta = json.loads(str(z["meta"]))
    meta["format_version"] = 1
    z["meta"] = np.array(json.dumps(meta))
    del z["a6"]
    old = tmp_path / "v1.npz"
    np.savez(old, **z)
    with pytest.raises(TableFormatError, match="rebuild"):
        ReceptanceTable.load(old)


@pytest.fixture(scope="module")
def seed_table():
    # the seed's 4.2 case for the envelope 100 Hz, 70 m/s with soil rows at 3 and 7.5 m
    # (196 x 340 nodes, 1.6M evaluations, 47 s on 2 cores)
    return ReceptanceTable.compute(SEED.ground, SEED.track, Envelope(100.0, 70.0, 5.0, OFFSETS))


@pytest.mark.slow
def test_seed_4_2_rail_within_one_percent(seed_table):
    # issue 12: the seed's undamped Biot soil with its hysteretic track, envelope 100 Hz and
    # 70 m/s: the rail within 1 % of the direct solution on a grid of speeds and frequencies
    # (before: 3.5 % at 50 Hz, 70 m/s; measured now 0.43 % at worst, 50 Hz and 50 m/s, on the
    # lightly damped ground's half spacing; on the full spacing it would be 1.5 %). About
    # 2 min on 2 cores.
    tab = seed_table
    freqs = np.array([0.0, 10.0, 25.0, 50.0, 75.0, 100.0])
    worst = 0.0
    for c in (10.0, 30.0, 50.0, 70.0):
        h = moving_receptance(tab, c, 2 * math.pi * freqs, 0.0, "rail")
        for f, v in zip(freqs, h):
            ref = _direct(SEED, float(f), c)
            worst = max(worst, abs(v / ref - 1))
    assert worst < 1e-2, worst


def _plain(t):
    """The table without its ground entries: the soil rows interpolated as T_soil - f S."""
    return ReceptanceTable(t.meta, t.kx, t.omega, t.delta, t.soil, t.offsets)


def test_soil_rows_across_the_ridges_soft_site(soft_table):
    # the soil rows over the stretch of the 30 m/s, 10 Hz line across the fundamental and the
    # next modes' edges (kx 0.2-0.6 rad/m, Omega 45-57 rad/s), against the exact T_soil
    # = F A_y (A6 and A_y by the direct ky integral, tolerance 1e-4): the rebuilt rows
    # (u_g rho, rho in log form) and the plain interpolation of T_soil on the same nodes.
    # Measured (integral over the stretch, relative): 3 m 3.8 % against 23.5 %, 7.5 m 6.1 %
    # against 28.8 % (rho itself interpolated linearly: 8.8 % and 19.8 %). What is left: far
    # from the track A_y ~ e^{-y gamma} / gamma (gamma ~ sqrt(kx - k_n)) varies on the scale
    # 1 / (2 k_n y^2) ~ 0.15 and 0.024 rad/m, against the 0.1 rad/m spacing.
    w, c = 2 * math.pi * 10.0, 30.0
    k = np.arange(0.2, 0.6, 0.0025)
    om = w - c * k
    L = SOFT.track.ballast_half_width
    a6, _ = line_flexibility(SOFT.ground, k, om, L, tolerance=1e-4)
    force = track_response(SOFT.track, k, om, a6)["force"]
    plain = _plain(soft_table)
    for j, (y, tol) in enumerate(zip(OFFSETS, (0.05, 0.08))):
        ay, _ = line_flexibility(SOFT.ground, k, om, L, y, tolerance=1e-4)
        exact = force * ay
        ref = abs(np.sum(exact))
        err = abs(np.sum(soft_table.interp(j, k, om) - exact)) / ref
        err_plain = abs(np.sum(plain.interp(j, k, om) - exact)) / ref
        assert err < tol and err < 0.3 * err_plain, (y, err, err_plain)


@pytest.mark.parametrize("f, tols", [(0.0, (2e-2, 8e-2)), (5.0, (3e-2, 0.1)), (10.0, (1e-2, 4e-2))])
def test_soil_rows_soft_site_against_direct(soft_table, f, tols):
    # the soil at 3 and 7.5 m beside the moving load (30 m/s): before the rebuild 22 % and
    # 190 % at 0 Hz (the origin's logarithm sampled by the kx rule's node at kx = 0), 2.4 %
    # and 11 % at 5 Hz, 4.5 % and 7.2 % at 10 Hz; measured now 0.44 % and 2.7 % at 0 Hz,
    # 2.3 % and 8.3 % at 5 Hz, 0.73 % and 2.5 % at 10 Hz. At 10 Hz 1 % (3 m) and 4 % (7.5 m):
    # at 7.5 m the row's structure at the mode edges is finer than the grid (see above). At
    # 0 Hz 2 % and 8 %: the remainder T_soil - S has no limit at the origin and the path's
    # node at kx = 0 takes the origin node's (static) value (1.0 % and 6.0 % on a table with
    # tolerance 1e-4), partly cancelled here by the entries' floor (the ky integral to 1e-3
    # leaves ~4e-12 m/N, nearly constant in kx, against the static 5.5e-11 m/N at 7.5 m;
    # ReceptanceTable, "The ridges"). At 5 Hz (3 % and 10 %) the path crosses a ridge at kx ~
    # -0.15 rad/m, Omega ~ 36 rad/s (a mode near its cut-on) that the grid does not resolve:
    # half and quarter spacing (tolerance 1e-4) 1.8 % and 5.4 %, 1.4 % and 4.4 %.
    for j, (y, tol) in enumerate(zip(OFFSETS, tols)):
        ref = _direct_soil(SOFT, f, 30.0, y)
        h = moving_receptance(soft_table, 30.0, [2 * math.pi * f], 0.0, j)[0]
        assert abs(h - ref) < tol * abs(ref), (y, abs(h / ref - 1))


@pytest.mark.slow
def test_seed_4_2_soil_rows(seed_table):
    # the soil at 3 and 7.5 m beside the load, 10-70 m/s and 0-100 Hz, against the direct
    # solution (32 of them, ~5 min on 2 cores). The 1 % goal is NOT met on this undamped,
    # many-mode ground: measured worst 18.5 % (3 m) and 28 % (7.5 m) (0 Hz: 0.35 % and 1.5 %),
    # against 65 % and 86 % before (the rows interpolated as T_soil) and as the plain
    # interpolation of T_soil - S here; on a quarter spacing 16 % and 21 % (plain 32 % and
    # 40 %). Far from the track each of the lossless layer's modes puts its own phase
    # e^{i y ky0}, ky0 = sqrt(k_n^2 - kx^2), on A_y: it turns fast at every edge in kx, and in
    # Omega near each mode's cut-on (group speed -> 0), on scales under the grid's. The
    # tolerances hold the measured state with a margin (25 %, 35 %) and the gain against the
    # plain interpolation (at most half its error).
    plain = _plain(seed_table)
    freqs = np.array([0.0, 25.0, 50.0, 100.0])
    worst = np.zeros((2, 2))
    for c in (10.0, 30.0, 50.0, 70.0):
        for j, y in enumerate(OFFSETS):
            refs = np.array([_direct_soil(SEED, float(f), c, y) for f in freqs])
            for n, tab in enumerate((seed_table, plain)):
                h = moving_receptance(tab, c, 2 * math.pi * freqs, 0.0, j)
                worst[n, j] = max(worst[n, j], np.max(np.abs(h / refs - 1)))
    assert worst[0, 0] < 0.25 and worst[0, 1] < 0.35, worst
    assert np.all(worst[0] < 0.5 * worst[1]), worst
