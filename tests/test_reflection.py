"""The reflection recursion of surface_flexibility('auto') against the stiffness assembly.

Both evaluate the same exact plane-wave solution (ground/reflection.py, ground/stiffness.py);
they differ in round-off only, so they must agree to near machine precision wherever 'auto'
takes the recursion, and 'auto' must route the points where it would lose accuracy (the
near-static drained regime of a Biot layer) to the assembly.
"""

import numpy as np
import pytest

from poro_model.ground import stiffness as S
from poro_model.ground.layers import Ground, Layer, Rigid
from poro_model.ground.materials import BiotMedium, ElasticMedium

SOIL = dict(lambda0=2.33e8, mu=1e8, rho_s=1816.0, rho_f=1000.0, porosity=0.4, beta=1.0,
            m=5.56e9, tortuosity=1.0)
EL = ElasticMedium(2.33e8, 1e8, 1816.0, 0.0)
EL_LOSSY = ElasticMedium(2.33e8, 1e8, 1816.0, 0.05)
B9 = BiotMedium(**SOIL, permeability=1e-9, loss_factor=0.03)
B7 = BiotMedium(**SOIL, permeability=1e-7, loss_factor=0.02)
ROCK = ElasticMedium(2.33e11, 1e11, 2000.0)
GROUNDS = {
    "biot/rock": Ground((Layer(B9, 18.0),), ROCK),
    "biot/biot": Ground((Layer(B7, 3.0),), B9),
    "elastic/biot/rock": Ground((Layer(EL_LOSSY, 2.0), Layer(B9, 6.0)), ROCK),
    "biot/elastic/rigid": Ground((Layer(B9, 2.0), Layer(EL, 6.0)), Rigid()),
    "biot/rigid": Ground((Layer(B7, 4.0),), Rigid()),
    "elastic/rigid": Ground((Layer(EL_LOSSY, 4.0),), Rigid()),
    "elastic/elastic": Ground((Layer(EL, 3.0),), ElasticMedium(5e8, 3e8, 2000.0)),
    "thin biot/biot/rock": Ground((Layer(B7, 0.3), Layer(B9, 0.5)), ROCK),
    "biot half-space": Ground((), B9),
    "elastic half-space": Ground((), EL_LOSSY),
}


def _assembled(ground, kr, om):
    kr_b, om_b = np.broadcast_arrays(kr, om)
    return S._assembled_flexibility(ground, kr_b.ravel(), om_b.ravel(), "auto").reshape(kr_b.shape)


@pytest.mark.parametrize("name", list(GROUNDS))
def test_recursion_equals_assembly(name):
    # Rows of one Omega (the store's layout: Omega broadcast along kr), 0.1 <= |Omega| <= 1e3
    # rad/s, kr up to 120 rad/m, with kr = 0 and a few Omega = 0. Observed <= 6e-11 (the
    # worst near the undamped elastic ground's poles, where both round-offs are amplified);
    # 1e-9 leaves room for other BLAS/libm, and a wrong entry or sign fails by O(1).
    g = GROUNDS[name]
    rng = np.random.default_rng(3)
    om = rng.choice([-1, 1], 200) * 10 ** rng.uniform(-1, 3, 200)
    om[:3] = 0.0
    kr = 120 * rng.uniform(0, 1, (200, 17)) ** 2
    kr[:6, 0] = 0.0
    omb = np.broadcast_to(om[:, None], kr.shape)
    new = S.surface_flexibility(g, kr, omb)
    old = _assembled(g, kr, omb)
    fin = np.isfinite(old)
    assert np.array_equal(fin, np.isfinite(new))
    err = np.abs(new[fin] - old[fin]) / np.abs(old[fin])
    assert err.max() < 1e-9, err.max()


@pytest.mark.parametrize("name", ["biot/rock", "biot/biot", "biot/elastic/rigid", "biot/rigid",
                                  "thin biot/biot/rock"])
def test_near_static_drained_layers_are_routed(name):
    # A log grid down to Omega = 1e-8 rad/s: the Biot layers' slow wave barely decays across
    # the layer (|k_slow| h -> 0) and the recursion's round-off would grow to 1e-5..1e-2 here
    # (observed with SLOW_LAYER = 0); with the routing the two evaluations stay within 1e-9
    # (observed <= 9e-10, at points where both differ more from the transfer evaluation).
    g = GROUNDS[name]
    kr, om = np.meshgrid(np.logspace(-3, 2.2, 60),
                         np.concatenate([np.logspace(-8, 3.2, 90), -np.logspace(-8, 3.2, 15)]),
                         indexing="ij")
    new = S.surface_flexibility(g, kr, om)
    old = _assembled(g, kr, om)
    err = np.abs(new - old) / np.abs(old)
    assert err.max() < 5e-9, err.max()


def test_layouts_agree():
    # The same points as rows of one Omega, as flat arrays, and as one long row (a scalar
    # Omega against many kr, split into points): the same arithmetic per point.
    g = GROUNDS["elastic/biot/rock"]
    rng = np.random.default_rng(4)
    om = rng.uniform(1, 900, 50)
    kr = rng.uniform(0, 30, (50, 17))
    rows = S.surface_flexibility(g, kr, om[:, None])
    flat = S.surface_flexibility(g, kr.ravel(), np.repeat(om, 17)).reshape(kr.shape)
    np.testing.assert_allclose(rows, flat, rtol=1e-13, atol=0)
    k_long = rng.uniform(0, 30, 5000)
    one = S.surface_flexibility(g, k_long, 123.0)
    ref = _assembled(g, k_long, np.full(k_long.shape, 123.0))
    np.testing.assert_allclose(one, ref, rtol=1e-9, atol=0)


def test_static_and_trivial_points():
    g = GROUNDS["biot/rock"]
    assert S.surface_flexibility(g, 0.0, 0.0) == np.inf           # static half-space base
    assert np.isfinite(S.surface_flexibility(GROUNDS["biot/rigid"], 0.0, 0.0))
    assert S.surface_flexibility(Ground((), Rigid()), [1.0, 2.0], 3.0).tolist() == [0j, 0j]
    with pytest.raises(ValueError, match="kr"):
        S.surface_flexibility(g, -1.0, 3.0)
