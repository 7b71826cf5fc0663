"""What a table pays at start: no scipy.signal (poro_model.peaks finds the peaks), no
scipy.fft (imported at the first chirp sum of a line path) and no scipy.special (K0 of the
static singular part by poro_model.receptance.bessel) -- each was 0.2-1.7 s of a process's
start, a tenth of a table's compute or more."""

import subprocess
import sys

import numpy as np

from poro_model.direct_sum import _chirp_sum, fft_module

TABLE = """
import sys
from poro_model.case import load_case
from poro_model.fmu.build import DEFAULT_CASE
from poro_model.receptance import Envelope, ReceptanceTable
case = load_case(DEFAULT_CASE)
tab = ReceptanceTable.compute(case.ground, case.track, Envelope(20.0, 10.0, 5.0, ()), workers=1)
assert tab.meta["evaluations"] > 0
# the premise: the table does load the modules that use scipy.fft and the peak finder
assert {"poro_model.direct_sum", "poro_model.peaks", "poro_model.receptance.bessel"} <= set(sys.modules)
assert tab.static_singular != 0.0   # S = (C/pi) K0(r) was evaluated at the nodes
print(sorted(m for m in ("scipy.fft", "scipy.signal", "scipy.special") if m in sys.modules))
"""


def test_table_imports_no_scipy_fft_signal_or_special():
    out = subprocess.run([sys.executable, "-c", TABLE], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[]", out.stdout


def test_fft_module_is_scipy_fft_and_chirp_sum_uses_it():
    """The lazy import hands back scipy.fft, and the chirp sum built on it still equals the
    plain double sum over the nodes at every point."""
    import scipy.fft

    assert fft_module() is scipy.fft
    rng = np.random.default_rng(3)
    c = rng.normal(size=(2, 3, 4)) + 1j * rng.normal(size=(2, 3, 4))
    k0 = np.array([0.1, 0.7, 1.3])
    dk, x0, h, m = 0.05, -2.0, 0.25, 40
    got = _chirp_sum(c, k0, dk, x0, h, m)
    x = x0 + h * np.arange(m)
    k = k0[:, None] + dk * np.arange(4)[None, :]                        # (J, Q)
    ref = np.einsum("ojq,jqm->om", c, np.exp(1j * k[..., None] * x))
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-11 * np.max(np.abs(ref)))
