"""Peaks of a sampled curve and their prominences (the dip tests of the mode scans).

The scans of :func:`poro_model.ground.dispersion.ground_dispersion` and
:func:`poro_model.line_singularities.line_singularities` look for the dips of ln|1/G| (or of
the secular determinant) with a prominence test. ``find_peaks(x, prominence)`` returns the
same peaks as ``scipy.signal.find_peaks(x, prominence=prominence)[0]``, without importing
scipy.signal: that import takes 1.4-1.7 s (it pulls in scipy.stats, scipy.optimize and
scipy.interpolate), which every worker process of a sweep paid before its first speed.

Definitions (those of scipy.signal):

* a peak is a sample, or the middle sample (rounded down) of a flat run of samples, whose
  neighbours on either side are strictly lower; the end samples are never peaks;
* its prominence is x[peak] - max(left base, right base), where a side's base is the lowest
  sample between the peak and the nearest strictly higher sample on that side (or the end).
"""

from __future__ import annotations

import numpy as np

__all__ = ["find_peaks"]


def local_maxima(x: np.ndarray) -> np.ndarray:
    """Indices of the local maxima of x (plateaus: their middle sample), ascending."""
    x = np.asarray(x, float)
    if x.size < 3:
        return np.zeros(0, int)
    # runs of equal samples: start indices and their values
    start = np.flatnonzero(np.r_[True, x[1:] != x[:-1]])
    end = np.r_[start[1:], x.size] - 1
    v = x[start]
    inner = np.arange(1, start.size - 1)
    peak = inner[(v[inner] > v[inner - 1]) & (v[inner] > v[inner + 1])]
    return (start[peak] + end[peak]) // 2


def prominences(x: np.ndarray, peaks: np.ndarray) -> np.ndarray:
    """Prominence of each peak of x (module doc). A loop over the peaks, each side found by
    one vectorised search: O(n) per peak, for the few dozen dips of a scan."""
    x = np.asarray(x, float)
    out = np.empty(peaks.size)
    for j, p in enumerate(peaks):
        higher = np.flatnonzero(x > x[p])
        i_left = np.searchsorted(higher, p)          # higher[i_left - 1] < p < higher[i_left]
        a = higher[i_left - 1] + 1 if i_left > 0 else 0
        b = higher[i_left] if i_left < higher.size else x.size
        out[j] = x[p] - max(x[a:p + 1].min(), x[p:b].min())
    return out


def find_peaks(x, prominence: float) -> np.ndarray:
    """Indices of the peaks of x whose prominence is >= ``prominence``, ascending."""
    x = np.asarray(x, float)
    peaks = local_maxima(x)
    if peaks.size == 0:
        return peaks
    return peaks[prominences(x, peaks) >= prominence]
