"""The line path's final kx sum (poro_model.direct_sum): factorised phases on uniform runs of
points against the pairwise sum exp(i k x) for every pair.

Bound: each phase k x is rounded in either method, by up to ~ eps |k x| (a few ulp of the
largest argument), so the two sums differ by at most sum_j |w_j| * C eps max |k| max |x|;
C = 8 allows the two roundings of the factorised phase plus those of the pairwise one.
"""

import numpy as np
import pytest

from poro_model.direct_sum import MIN_RUN, _pairwise, _uniform_runs, direct_sum

EPS = np.finfo(float).eps
RNG = np.random.default_rng(7)
K = np.sort(RNG.uniform(-534.0, 534.0, 5000))
W = RNG.normal(size=(2, K.size)) + 1j * RNG.normal(size=(2, K.size))


def _bound(xs):
    return 8 * EPS * np.max(np.abs(K)) * np.max(np.abs(xs)) * np.abs(W).sum(axis=1)


@pytest.mark.parametrize("xs", [
    np.linspace(-60.0, 60.0, 801),                                        # the line's samples
    np.concatenate([np.linspace(-3, 3, 81), np.linspace(0.1, 0.2, 81)]),   # the check's dense runs
    np.linspace(5.0, -5.0, 101),                                          # descending
    RNG.uniform(-10, 10, 37),                                             # no runs: pairwise
    np.concatenate([np.linspace(0, 1, 40), RNG.uniform(-1, 1, 5), np.linspace(2, 3, 17)]),
    np.array([0.25]),
])
def test_equals_the_pairwise_sum(xs):
    a, b = direct_sum(K, W, xs), _pairwise(K, W, xs)
    assert a.shape == (2, xs.size)
    assert np.all(np.max(np.abs(a - b), axis=1) <= _bound(xs))


def test_runs_found_and_a_drifting_grid_summed_pairwise(monkeypatch):
    xs = np.concatenate([np.linspace(0, 1, 40), [1.7, 1.9], np.linspace(2, 3, 17)])
    runs = _uniform_runs(xs)
    assert (0, 40) in runs and (runs[-1][1] - runs[-1][0]) >= 16 and runs[-1][1] == xs.size
    # a grid whose steps grow by a factor 1 + 1e-13 each passes the step-by-step test but leaves
    # its chord x_0 + m h by ~1.2e-9 m over 800 points (phase error up to 534 x 1.2e-9 = 6e-7
    # rad, far above round-off): it must be summed pairwise (a spy on the factorised path)
    drift = np.cumsum(0.15 * (1 + 1e-13) ** np.arange(800)) - 60.0
    called = []
    import poro_model.direct_sum as D
    monkeypatch.setattr(D, "_run_sum", lambda *a: called.append(a) or np.zeros((2, a[-1]), complex))
    a = direct_sum(K, W, drift)
    assert not called
    assert np.all(np.max(np.abs(a - _pairwise(K, W, drift)), axis=1) <= _bound(drift))


def test_uniform_samples_take_the_factorised_path(monkeypatch):
    import poro_model.direct_sum as D

    used, real = [], D._run_sum
    monkeypatch.setattr(D, "_run_sum", lambda *a: used.append(a[-1]) or real(*a))
    direct_sum(K, W, np.concatenate([np.linspace(-6, 6, 801), np.linspace(0, 1, MIN_RUN - 1)]))
    assert used == [801]        # the short run is summed pairwise


# ---- uniform runs of nodes: the chirp z-transform (uniform points) and running powers ----
def _with_node_runs(J=8, Q=2000, dk=0.37):
    """K plus two mirrored families of J uniform node runs k0_j + q dk (the layout of the line
    path's smooth range), their weights random."""
    from poro_model.direct_sum import NodeRun

    k0 = RNG.uniform(534.0, 540.0, J)
    kr = (k0[:, None] + dk * np.arange(Q)[None, :]).ravel()
    k = np.concatenate([K, kr, -kr])
    w = RNG.normal(size=(2, k.size)) + 1j * RNG.normal(size=(2, k.size))
    idx = (K.size + np.arange(J * Q)).reshape(J, Q)
    return k, w, [NodeRun(idx, k0, dk), NodeRun(idx + J * Q, -k0, -dk)]


@pytest.mark.parametrize("xs", [
    np.linspace(-6.0, 6.0, 801),                      # the line's samples: Bluestein
    np.linspace(-0.3, 0.0, 9),                        # a maximum's zoom (short run): powers
    RNG.uniform(-6, 6, 13),                           # scattered: powers
])
def test_node_runs_equal_the_plain_sum(xs, monkeypatch):
    import poro_model.direct_sum as D

    k, w, runs = _with_node_runs()
    used = {"chirp": 0, "powers": 0}
    for name, key in (("_chirp_sum", "chirp"), ("_powers_sum", "powers")):
        f = getattr(D, name)
        monkeypatch.setattr(D, name, lambda *a, f=f, key=key: used.__setitem__(key, used[key] + 1) or f(*a))
    a, b = direct_sum(k, w, xs, runs), direct_sum(k, w, xs)
    assert used["chirp" if xs.size >= MIN_RUN else "powers"] == len(runs)
    # the FFT's round-off ~ eps log2(L) sum |c| per run, the running powers' drift ~ Q eps:
    # both far below this bound of the phases' own rounding (max |k| max |x| eps sum |w|)
    bound = 8 * EPS * np.max(np.abs(k)) * np.max(np.abs(xs)) * np.abs(w).sum(axis=1)
    assert np.all(np.max(np.abs(a - b), axis=1) <= bound)


def test_line_path_sums_its_smooth_range_by_runs():
    # a 1 Hz point at 1.1 v_S with kx_max = 5644 1/m (a truncation check's step): the smooth
    # range's fine nodes are uniform runs, and the result's sum equals the plain one
    import math
    from dataclasses import replace

    from poro_model import transforms as T
    from poro_model.case import load_case

    case = load_case("examples/cases/seed_4_1_viscoelastic1.toml")
    top = case.ground.layers[0]
    g = replace(case.ground, layers=(replace(top, medium=replace(top.medium, loss_factor=1e-3)),))
    load = replace(case.load, frequency=1.0, speed=1.1 * math.sqrt(top.medium.mu / top.medium.rho))
    r = T.line_response(g, load, tolerance=1e-3, kmax=5644.4, ky_max=178.0, check=False)
    assert sum(u.idx.size for u in r.runs) > 0.9 * r.nodes.size
    for u in r.runs:
        pred = u.k0[:, None] + u.dk * np.arange(u.idx.shape[1])[None, :]
        assert np.max(np.abs(r.nodes[u.idx] - pred)) <= 1e-12 * np.max(np.abs(r.nodes))
    plain = direct_sum(r.nodes, r.weights, r.x)
    assert np.max(np.abs(r.evaluate(r.x) - plain)) <= 1e-12 * np.max(np.abs(plain))
