"""The seed's 4.1 sweep (K = 1e-9, 64 Hz) against its stored converged reference.

benchmarks/data/sweep_4_1_reference.json (``python benchmarks/sweep.py --make-reference``):
u_max at 21 speeds 0 .. 0.9 v_S by the line path at tolerance 1e-5 (with the convergence
check near c_R), and u(0) at c = 0 by an adaptive Hankel integral that shares only G and the
load spectrum with the line path. The issue's accuracy goal for a sweep is 0.5 % of the
reference; the line path at its default tolerance 1e-4 must meet it (and any faster sweep
path will be held to the same file).
"""

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from poro_model import transforms as T
from poro_model.case import load_case
from poro_model.response import moving_load_response

ROOT = Path(__file__).resolve().parent.parent
REF = json.loads((ROOT / "benchmarks" / "data" / "sweep_4_1_reference.json").read_text())
CASE = load_case(ROOT / REF["case"])
LOAD = replace(CASE.load, frequency=REF["frequency_hz"])


def test_line_path_at_c0_matches_the_independent_hankel_integral():
    # u(0) at c = 0: the line path (tolerance 1e-4, its G store at c = 0) against the stored
    # Hankel value (scipy quad, epsrel 1e-9): within 1e-3 (10 tol; the line path's criterion
    # keeps u to ~tol, the tail of the Hankel integral beyond 300/a to ~1e-5)
    u0 = T.line_response(CASE.ground, replace(LOAD, speed=0.0), x=[0.0], tolerance=1e-4).u[0]
    assert abs(abs(u0) / REF["u0_hankel"] - 1) < 1e-3


@pytest.mark.parametrize("ratio", [0.45, 0.9])
def test_default_tolerance_is_within_half_a_percent_of_the_reference(ratio):
    # 0.45 v_S and 0.9 v_S (the worst speed of the sweep, 0.050 %), tolerance 1e-4; no longer
    # slow (0.8 s each with the ky arc), so the sweep's accuracy goal runs in CI
    speeds = np.array(REF["speeds"])
    i = int(np.argmin(np.abs(speeds - ratio * REF["v_s"])))
    assert math.isclose(speeds[i], ratio * REF["v_s"], rel_tol=1e-9)
    res = moving_load_response(CASE.ground, replace(LOAD, speed=float(speeds[i])), numerics={"tolerance": 1e-4})
    assert abs(res.u_max / REF["u_max"][i] - 1) < 5e-3
