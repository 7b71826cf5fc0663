"""The modified Bessel function K0 of real argument, by the trapezoidal rule (numpy only).

The table's static singular part S = (C/pi) K0(r) needs K0 at every node; scipy.special's
import (~0.2 s, its array-API layer) was a tenth of a small table's time. The integral

    K0(r) = int_0^inf exp(-r cosh t) dt = e^-r int_0^inf exp(-r (cosh t - 1)) dt,  r > 0

(DLMF 10.32.9) has an even integrand analytic in the strip |Im t| < pi/2, so the trapezoidal
rule converges geometrically in 1/h (the error of the rule on the line, for an integrand
analytic in |Im t| < d: 2 M_d / (e^(2 pi d / h) - 1), M_d = int |f(x + i d)| dx). On
Im t = d, |exp(-r cosh t)| = exp(-r cos d cosh x), so M_d = 2 K0(r cos d), which exceeds
K0(r) by at most sqrt(1/cos d) e^(r (1 - cos d)). With d = 0.45 pi (cos d = 0.156) the step

    h = 2 pi d / (40 + 0.844 r_max)

holds the relative error below ~1e-16 for r <= r_max, and the sum ends at
r (cosh T - 1) = 40 (the rest below e^-40 of the first term). The arguments go in bands of r
(each its own h and T): 24-126 nodes for r >= 1e-6, up to ~3300 for the denormal r.

References
----------
NIST Digital Library of Mathematical Functions, eqs. 10.31.2 and 10.32.9.
L. N. Trefethen, J. A. C. Weideman (2014). The exponentially convergent trapezoidal rule.
*SIAM Review* 56(3), 385-458.
"""

import math

import numpy as np

_STRIP = 0.45 * math.pi                 # d: the strip half-width used in the error bound
_DIGITS = 40.0                          # -ln of the relative error aimed at (before the margin)
_SERIES = 1e-6                          # the series below
_EULER = 0.5772156649015329
_LN2 = math.log(2.0)
_BANDS = (_SERIES, 1.0, 10.0, 100.0, math.inf)
_BLOCK = 1 << 20                        # exponentials per block (16 MiB of float64)
_UNDERFLOW = 745.0                      # e^-r is 0 in float64 beyond


def k0(r) -> np.ndarray:
    """K0(r) for real r (array-like): inf at 0, nan below 0 or at nan, 0 beyond r = 745."""
    r = np.asarray(r, dtype=float)
    flat = r.ravel()
    out = np.full(flat.shape, np.nan)
    out[flat == 0] = np.inf
    out[flat >= _UNDERFLOW] = 0.0
    small = np.flatnonzero((flat > 0) & (flat <= _SERIES))
    if small.size:
        x = flat[small]
        q = 0.25 * x * x
        out[small] = -(np.log(x) - _LN2 + _EULER) * (1.0 + q) + q      # ln(x/2): x/2 may underflow
    for lo, hi in zip(_BANDS[:-1], _BANDS[1:]):
        sel = np.flatnonzero((flat > lo) & (flat <= hi) & (flat < _UNDERFLOW))
        if sel.size:
            out[sel] = _trapezoid(flat[sel])
    return out.reshape(r.shape)


def _trapezoid(r) -> np.ndarray:
    """e^-r h (f(0)/2 + sum_j f(j h)), f = exp(-r (cosh t - 1)), for r > 0 of one band."""
    h = 2.0 * math.pi * _STRIP / (_DIGITS + (1.0 - math.cos(_STRIP)) * float(r.max()))
    t_end = math.acosh(1.0 + _DIGITS / float(r.min()))
    c = np.cosh(np.arange(0.0, t_end + h, h)) - 1.0         # (n,)
    w = np.full(c.shape, h)
    w[0] = 0.5 * h
    out = np.empty(r.shape)
    step = max(1, _BLOCK // c.size)
    for s in range(0, r.size, step):
        rb = r[s:s + step]
        out[s:s + step] = np.exp(-np.outer(rb, c)) @ w * np.exp(-rb)
    return out
