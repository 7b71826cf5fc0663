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
