"""Parameter validation shared by the dataclasses: one error type, one range check.

The messages name the parameter and its allowed range in one line, e.g.
``porosity = 1.3 is outside the allowed range (0, 1)``; the case reader prefixes the key's path.
"""

from __future__ import annotations

import math

__all__ = ["ParameterError"]


class ParameterError(ValueError):
    """A parameter is outside its allowed range. The message names it and the range."""


def _check(name: str, value: float, lo: float | None = None, hi: float | None = None,
           lo_open: bool = False, hi_open: bool = False) -> None:
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        raise ParameterError(f"{name} must be a finite number, got {value!r}")
    bad = False
    if lo is not None:
        bad |= value <= lo if lo_open else value < lo
    if hi is not None:
        bad |= value >= hi if hi_open else value > hi
    if bad:
        lo_s = "-inf" if lo is None else f"{lo:g}"
        hi_s = "inf" if hi is None else f"{hi:g}"
        lb = "(" if (lo_open or lo is None) else "["
        rb = ")" if (hi_open or hi is None) else "]"
        raise ParameterError(f"{name} = {value!r} is outside the allowed range {lb}{lo_s}, {hi_s}{rb}")
