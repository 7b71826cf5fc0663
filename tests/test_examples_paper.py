"""The seed-paper figure scripts of examples/paper/ run and write finite results.

The fast test runs one script on a 3-speed grid; the slow one regenerates the whole figure
set with --quick (coarse grids) through run_all.py.
"""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parent.parent
PAPER = REPO / "examples" / "paper"


def _run(script, *args, timeout=1800):
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env["MPLBACKEND"] = "Agg"
    proc = subprocess.run([sys.executable, str(PAPER / script), *map(str, args)], cwd=str(REPO),
                          env=env, capture_output=True, text=True, timeout=timeout,
                          stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc.stdout


def _check_curves(out: Path, stem: str, n_curves: int):
    assert (out / f"{stem}.png").stat().st_size > 1000
    with open(out / f"{stem}.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len({r["curve"] + r["panel"] for r in rows}) == n_curves
    for r in rows:
        for k in ("speed_m_s", "c_over_vS", "u_max_m", "u_max_normalized"):
            assert math.isfinite(float(r[k]))
        assert float(r["u_max_m"]) > 0
    summary = json.loads((out / f"{stem}.json").read_text())
    assert len(summary["curves"]) == n_curves
    for cv in summary["curves"]:
        assert math.isfinite(cv["u_max_at_zero_speed"]) and cv["u_max_at_zero_speed"] > 0
        for ext in cv["peaks"] + cv["minima"]:
            assert math.isfinite(ext["speed"]) and math.isfinite(ext["u_normalized"])
    zero = [r for r in rows if float(r["speed_m_s"]) == 0.0]
    assert len(zero) == n_curves and all(float(r["u_max_normalized"]) == 1.0 for r in zero)


def test_paper_script_smoke(tmp_path):
    """fig2_3_porosity.py on a 3-speed grid, one frequency, one porosity (about 15 s)."""
    stdout = _run("fig2_3_porosity.py", "--ratios", "0,0.5,0.9", "--frequencies", "1",
                  "--porosities", "0.4", "--out", tmp_path)
    assert "u_max(c=0)" in stdout
    for stem in ("fig2", "fig3"):
        _check_curves(tmp_path, stem, 1)
        rows = list(csv.DictReader(open(tmp_path / f"{stem}.csv")))
        assert sorted(round(float(r["c_over_vS"]), 3) for r in rows) == [0.0, 0.5, 0.9]


def test_find_extrema_and_bisection():
    sys.path.insert(0, str(PAPER))
    try:
        import common
    finally:
        sys.path.remove(str(PAPER))
    c = np.linspace(0.0, 2.0, 41)
    u = 1 + np.exp(-((c - 0.9) / 0.05) ** 2) - 0.5 * np.exp(-((c - 1.4) / 0.1) ** 2)
    pk, mn = common.find_extrema(c, u)
    assert c[pk].tolist() == pytest.approx([0.9]) and c[mn].tolist() == pytest.approx([1.4])
    assert common._bisection_points(c, pk) == pytest.approx([0.875, 0.925])


@pytest.mark.slow
def test_run_all_quick(tmp_path):
    """Every figure script with --quick, through run_all.py (several minutes on 2 cores)."""
    stdout = _run("run_all.py", "--quick", "--out", tmp_path)
    assert "run_all: total" in stdout
    _check_curves(tmp_path, "fig2", 4)
    _check_curves(tmp_path, "fig3", 4)
    _check_curves(tmp_path, "fig4", 8)
    _check_curves(tmp_path, "fig5", 4)
    assert (tmp_path / "fig6.png").stat().st_size > 1000
    with open(tmp_path / "fig6.csv") as fh:
        rows = list(csv.reader(fh))
    assert len(rows[0]) == 1 + 6 and len(rows) == 1 + 81
    assert all(math.isfinite(float(v)) for r in rows[1:] for v in r)
    fig6 = json.loads((tmp_path / "fig6.json").read_text())
    assert len(fig6["curves"]) == 6 and all(cv["u_max"] > 0 for cv in fig6["curves"])
    assert json.loads((tmp_path / "run_all.json").read_text())["seconds"] > 0
