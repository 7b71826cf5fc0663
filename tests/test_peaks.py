"""poro_model.peaks against scipy.signal.find_peaks (the definitions it reproduces)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.signal import find_peaks as scipy_find_peaks

from poro_model.peaks import find_peaks, local_maxima


def _scipy(x, prominence):
    return scipy_find_peaks(x, prominence=prominence)[0]


@pytest.mark.parametrize("prominence", [0.0, 0.02, 0.5])
def test_smooth_scan_with_dips(prominence):
    """A scan like the mode scans': ln|h| with sharp and broad dips over a slow trend."""
    k = np.linspace(0.0, 10.0, 4001)
    la = 0.3 * k + np.log(np.abs((k - 2.0) ** 2 + 1e-6) * np.abs((k - 6.5) ** 2 + 0.3) + 1e-3)
    la += 0.01 * np.sin(40 * k)
    got, ref = find_peaks(-la, prominence), _scipy(-la, prominence)
    assert ref.size >= 2
    np.testing.assert_array_equal(got, ref)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.integers(-3, 3), min_size=0, max_size=60), st.sampled_from([0.0, 0.5, 1.0, 2.5]))
def test_integer_samples_with_plateaus(values, prominence):
    """Small integer samples: many equal neighbours (plateaus at peaks, at the ends, between
    bases), ties of the bases; the peaks and the prominence filter are scipy's."""
    x = np.asarray(values, float)
    np.testing.assert_array_equal(find_peaks(x, prominence), _scipy(x, prominence))


def test_random_noise():
    rng = np.random.default_rng(7)
    x = np.cumsum(rng.normal(size=20000))
    for p in (0.0, 1.0, 10.0):
        np.testing.assert_array_equal(find_peaks(x, p), _scipy(x, p))


def test_no_peaks():
    assert local_maxima(np.array([1.0, 2.0])).size == 0
    assert find_peaks(np.arange(10.0), 0.0).size == 0
    assert find_peaks(np.ones(5), 0.0).size == 0
