"""The seed-paper figure scripts of examples/paper/ run and write finite results.

The fast test runs one script on a 3-speed grid; the slow one regenerates the whole figure
set with --quick (coarse grids) through run_all.py.
"""

from __future__ import annotations

import csv
import importlib
import json
import math
import os
import subprocess
import sys
import time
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


def _paper_module(name):
    sys.path.insert(0, str(PAPER))
    try:
        return importlib.import_module(name)
    finally:
        sys.path.remove(str(PAPER))


def _check_accuracy(out: Path, stem: str):
    """The per-point accuracy record: in the CSV and the JSON, the same; a checked point ends at a
    tolerance below the asked 1e-3 with an error estimate within the check's acceptance
    (CHECK_FACTOR x tol) unless it raised a ResolutionWarning; an unchecked one has no
    tolerance_used / error_estimate. Returns the JSON points."""
    from poro_model.transforms import CHECK_FACTOR, CHECK_TOL_MIN

    rows = list(csv.DictReader(open(out / f"{stem}.csv")))
    summary = json.loads((out / f"{stem}.json").read_text())
    points = [pt for cv in summary["curves"] for pt in cv["points"]]
    assert len(points) == len(rows)
    tol = summary["numerics"]["tolerance"]
    for r, pt in zip(rows, points):
        assert float(r["speed_m_s"]) == pytest.approx(pt["speed"], abs=1e-3)
        assert int(r["evaluations"]) == pt["evaluations"] > 0
        assert bool(int(r["checked"])) == pt["checked"]
        assert pt["cpu_s"] > 0 and pt["pass"] == 0
        if pt["checked"]:
            assert CHECK_TOL_MIN * 0.99 <= pt["tolerance_used"] <= tol / 10 * 1.01
            assert float(r["tolerance_used"]) == pytest.approx(pt["tolerance_used"])
            assert pt["error_estimate"] >= 0 and float(r["error_estimate"]) == pytest.approx(
                pt["error_estimate"], rel=1e-2)
            assert pt["resolution_warning"] or pt["error_estimate"] <= CHECK_FACTOR * tol
        else:
            assert pt["tolerance_used"] is None and pt["error_estimate"] is None
            assert r["tolerance_used"] == r["error_estimate"] == ""
            assert not pt["resolution_warning"]
    acc = summary["accuracy"]
    assert acc["points"] == len(points)
    assert acc["evaluations"] == sum(pt["evaluations"] for pt in points)
    assert acc["checked_points"] == sum(pt["checked"] for pt in points)
    return summary, points


def test_paper_script_smoke(tmp_path):
    """fig2_3_porosity.py on a 3-speed grid, one frequency, one porosity (about 30 s): the
    curves, and the accuracy record of each point (0.9 v_S at 1 Hz, K = 1e-9 is checked)."""
    from dataclasses import replace

    from poro_model.transforms import near_real_pole

    stdout = _run("fig2_3_porosity.py", "--ratios", "0,0.5,0.9", "--frequencies", "1",
                  "--porosities", "0.4", "--out", tmp_path)
    assert "u_max(c=0)" in stdout
    fig = _paper_module("fig2_3_porosity")
    checked = 0
    for stem in ("fig2", "fig3"):
        _check_curves(tmp_path, stem, 1)
        rows = list(csv.DictReader(open(tmp_path / f"{stem}.csv")))
        assert sorted(round(float(r["c_over_vS"]), 3) for r in rows) == [0.0, 0.5, 0.9]
        summary, points = _check_accuracy(tmp_path, stem)
        cv, = fig.curves_for(fig.PERMEABILITIES[stem][0], (1.0,), (0.4,))
        for pt in points:
            # the check's a-priori trigger (a singular point on the axis or beyond kx_max) always
            # checks; the line path may also check after its solve (|J| decaying slower than
            # kx^-0.9: transforms.check_mode), so a checked point need not be flagged a priori
            # (its record is checked by _check_accuracy)
            if near_real_pole(cv.ground, replace(cv.load, speed=pt["speed"]), tolerance=1e-3):
                assert pt["checked"]
        checked += sum(pt["checked"] for pt in points)
    assert checked >= 1   # the grid reaches a checked point (else the test shows nothing)


def test_scheduler_priority_memo_and_chaining():
    """schedule.Scheduler: highest priority first, a key asked twice runs once (also a
    queued one asked again with a higher priority), callbacks queue more work, memo kept."""
    S = _paper_module("schedule")
    ran = []

    def job(x):
        ran.append(x)
        return {"x": x}

    s = S.Scheduler(1)
    got = []
    s.submit("a", job, 1, 1.0, then=lambda r: s.submit("c", job, 3, 0.0,
                                                        then=lambda r: got.append(r["x"])))
    s.submit("b", job, 2, 5.0, then=lambda r: got.append(r["x"]))
    s.submit("a", job, 1, 9.0, then=lambda r: got.append(r["x"]))   # raises a's priority
    s.run()
    assert ran == [1, 2, 3] and got == [1, 2, 3]
    assert set(s.memo) == {"a", "b", "c"} and all("cpu_s" in v for v in s.memo.values())
    s.submit("b", job, 2, 1.0, then=lambda r: got.append(-r["x"]))   # memo hit: at once
    assert got[-1] == -2 and ran == [1, 2, 3]
    st = s.stats()
    assert st["jobs"] == 3 and st["idle_core_seconds"] >= 0


def test_scheduler_pool_keeps_workers_busy():
    """Two workers: two independent sleeps of 0.3 s overlap (wall < 0.5 s) and the idle-core
    time is what the pool start-up and hand-over cost (< 0.4 s of 2 x wall)."""
    S = _paper_module("schedule")
    s = S.Scheduler(2)
    for i in range(2):
        s.submit(i, time.sleep, 0.3, 1.0)
    s.run()
    st = s.stats()
    assert st["jobs"] == 2 and st["job_wall_seconds"] >= 0.59
    assert st["seconds"] < 0.5 and st["idle_core_seconds"] < 0.4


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
    fig6 = json.loads((tmp_path / "fig6.json").read_text())
    assert all(cv["evaluations"] > 0 for cv in fig6["curves"])
    n_points = n_checked = 0
    for stem in ("fig2", "fig3", "fig4", "fig5"):
        _, points = _check_accuracy(tmp_path, stem)
        n_points += len(points)
        n_checked += sum(pt["checked"] for pt in points)
    run = json.loads((tmp_path / "run_all.json").read_text())
    assert run["seconds"] > 0
    # the shared curves (figs. 2/3 and 4: 4 curves x 5 speeds) are one set of jobs
    assert run["jobs"] == n_points - 20 + 6
    assert 0 < run["checked_points"] <= n_checked and run["evaluations"] > 0
    assert run["resolution_warnings"] >= 0
    assert run["scheduler"]["jobs"] == run["jobs"] and run["scheduler"]["idle_core_seconds"] >= 0


def _fake_u_max_job(args):
    """A stand-in for common._u_max_job: a peaked u_max(c) (one peak at 0.93 v_S = 241 m/s,
    so the refinement has work), no solve."""
    _, _, _, c = args
    return {"u_max": 1.0 + np.exp(-((c - 241.0) / 20.0) ** 2), "evaluations": 1,
            "checked": False, "tolerance_used": None, "error_estimate": None, "check": None,
            "resolution_warnings": []}


def test_refinement_pass_starts_before_other_curves_finish(monkeypatch):
    """Per-curve pipelining: a curve whose jobs unlock refinement (Biot K = 1e-9 at 1 Hz: the
    check's a-priori trigger flags 0.6, 0.9, 1.0 and 1.3 v_S, so its jobs rank first) runs its
    bisection passes before an unflagged curve (K = 1e-9 at 64 Hz) has done its base grid;
    both curves end with the same grid as a pass-by-pass run would give."""
    C = _paper_module("common")
    fig = _paper_module("fig2_3_porosity")
    monkeypatch.setattr(C, "_u_max_job", _fake_u_max_job)
    monkeypatch.setattr(C, "_MEMO", {})
    a, = fig.curves_for("seed_4_1_K1e-9", (1.0,), (0.4,))
    b, = fig.curves_for("seed_4_1_K1e-9", (64.0,), (0.4,))
    ratios = (0.0, 0.6, 0.9, 0.95, 1.0, 1.3)
    sched = C.run_figures([C.FigureRun("t", [a, b], ratios, 2)], log=lambda *_: None, workers=1)
    order = [r["key"] for r in sorted(sched.records, key=lambda r: r["start"])]
    keys_b0 = {C._key(b.ground, b.load, b.track, r * b.v_s) for r in ratios}
    keys_a2 = {C._key(a.ground, a.load, a.track, c) for c, rec in a.records.items()
               if rec["pass"] == 2}
    assert keys_a2, "the peak should give curve a a second bisection pass"
    last_b0 = max(order.index(k) for k in keys_b0)
    assert max(order.index(k) for k in keys_a2) < last_b0
    # the grid of a pass-by-pass run (the scripts' former loop): base, then 2 bisections
    for cv in (a, b):
        c = np.array(sorted({0.0} | {r * cv.v_s for r in ratios}))
        for _ in range(2):
            u = np.array([_fake_u_max_job((None, None, None, v))["u_max"] for v in c])
            pk, mn = C.find_extrema(c, u / u[0])
            c = np.array(sorted(set(c.tolist()) | set(C._bisection_points(c, np.r_[pk, mn]))))
        assert cv.speeds.tolist() == c.tolist()
        assert cv.speeds.size > len(ratios) + 2 and [p["level"] for p in cv.passes] == [0, 1, 2]
