"""The 41-speed sweep of the seed's 4.1 case against a converged reference: time, G
evaluations, error.

Case: examples/cases/seed_4_1_K1e-9.toml (18 m Biot layer, K = 1e-9, on a stiff half-space,
0.3 m x 0.3 m load), 64 Hz, 41 speeds 0 .. 0.9 v_S (v_S = 259.1 m/s, the layer's shear speed).

* The sweep: ``poro_model.response.sweep`` as a user runs it (line path per speed, default
  tolerance 1e-4, the convergence check near nearly real poles where it applies, ``--workers``
  processes). Prints wall and CPU seconds, G evaluations, and u_max / u_max(c = 0) with its
  error against the reference at the reference's speeds.
* The reference (``--make-reference``, stored in benchmarks/data/sweep_4_1_reference.json):
  u_max at every other speed of the grid (21 speeds) by the line path at tolerance 1e-5, with
  the check (down to 1e-6 near c_R); and, independently of the line path, u(0) at c = 0 by an
  adaptive Hankel integral (``fast_vs_fft2.hankel_u0``). Its accuracy is shown by the change
  from tolerance 1e-4 (the sweep) to 1e-5 at every reference speed (printed by this script)
  and by the Hankel value.

* ``--baseline``: the same sweep, side by side in this run, on the engine as it was when the
  issue was filed (b11870a, ``benchmarks/baseline.py``; a subprocess with the same workers),
  and the ratios of time, CPU time and G evaluations. Its error against the reference is
  printed too (that engine had no convergence check near nearly real poles).

The issue's target is a sweep <= 0.1x that engine's time within 0.5 % of the reference. The
fast path of the moving load is the ky arc (``poro_model.transforms.KY_CONTOUR``: each kx
line's dynamic ky range integrated along an arc into the complex ky plane, away from the nearly
real mode poles, in t = kcore u^2 against the pinch at ky = 0), the smooth ky range's part of J
taken at the kx panels' Gauss nodes only (``SMOOTH_FROM_GAUSS``), kx panels mapped at sharp
singular points, and a cheaper G (reflection recursion) and mode scan; ``"fast_path"`` in the
JSON line names it. A G store in (kr, Omega) shared across speeds (the poles subtracted) is not
built. The machine's speed drifts between runs (the baseline took 61-135 s on one day), so only
the ratio of one run, side by side, is meaningful.

Usage: python benchmarks/sweep.py [--speeds N] [--workers W] [--tolerance T] [--baseline] [--make-reference]
Ends with one JSON line.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from baseline import cpu_seconds

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from poro_model.case import load_case  # noqa: E402
from poro_model.parallel import ordered, parallel_map  # noqa: E402
from poro_model.response import moving_load_response, sweep  # noqa: E402

CASE = HERE.parent / "examples" / "cases" / "seed_4_1_K1e-9.toml"
REFERENCE = HERE / "data" / "sweep_4_1_reference.json"
FREQUENCY = 64.0
TOP_SPEED = 0.9      # x v_S
REF_TOLERANCE = 1e-5
FAST_PATH = ("ky arc (transforms.KY_CONTOUR) in t = kcore u^2 (ARC_MAP), smooth ky part from the kx panels' Gauss "
             "nodes (SMOOTH_FROM_GAUSS), smooth ky panels of ratio 3, kx panels mapped at sharp singular points "
             "(SINGULAR_MAP, TWO_SIDED_MAP), chirp z-transform kx sums")


def setup(n_speeds: int):
    case = load_case(CASE)
    top = case.ground.layers[0].medium
    v_s = math.sqrt(top.mu / top.rho)
    load = replace(case.load, frequency=FREQUENCY)
    return case.ground, load, v_s, np.linspace(0.0, TOP_SPEED * v_s, n_speeds)


def _ref_one(args):
    ground, load, c = args
    res = moving_load_response(ground, replace(load, speed=float(c)), numerics={"tolerance": REF_TOLERANCE})
    return (res.u_max, int(res.grid.get("evaluations", 0)), float(res.grid.get("tolerance_used", REF_TOLERANCE)),
            res.grid.get("error_estimate"))


def make_reference(workers: int) -> None:
    from fast_vs_fft2 import hankel_u0

    ground, load, v_s, speeds = setup(41)
    ref_speeds = speeds[::2]
    t0 = time.perf_counter()
    out = ordered(parallel_map(_ref_one, [(ground, load, c) for c in ref_speeds], workers), ref_speeds.size)
    t_line = time.perf_counter() - t0
    t0 = time.perf_counter()
    u0_hankel = abs(hankel_u0(ground, replace(load, speed=0.0)))
    t_hankel = time.perf_counter() - t0
    commit = subprocess.run(["git", "-C", str(HERE), "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True).stdout.strip()
    data = {"case": "examples/cases/seed_4_1_K1e-9.toml", "frequency_hz": FREQUENCY, "v_s": v_s,
            "speeds": ref_speeds.tolist(), "u_max": [o[0] for o in out],
            "evaluations": [o[1] for o in out], "tolerance": REF_TOLERANCE,
            "tolerance_used": [o[2] for o in out], "error_estimate": [o[3] for o in out],
            "u0_hankel": u0_hankel, "seconds_line": round(t_line, 1), "seconds_hankel": round(t_hankel, 1),
            "produced_by": "python benchmarks/sweep.py --make-reference", "commit": commit}
    REFERENCE.parent.mkdir(exist_ok=True)
    REFERENCE.write_text(json.dumps(data, indent=1) + "\n")
    print(f"reference: {ref_speeds.size} speeds at tolerance {REF_TOLERANCE:g} in {t_line:.0f} s, "
          f"{sum(data['evaluations']):.3g} G evaluations; u(0) Hankel {u0_hankel:.6e} m "
          f"(line path {data['u_max'][0]:.6e} m, {100 * (data['u_max'][0] / u0_hankel - 1):+.3f} %)")


OLD = """
import json, math, time
from dataclasses import replace
import numpy as np
from poro_model.case import load_case
from poro_model.response import sweep
case = load_case({case!r})
top = case.ground.layers[0].medium
v_s = math.sqrt(top.mu / top.rho)
load = replace(case.load, frequency={frequency!r})
speeds = np.linspace(0.0, {top!r} * v_s, {n!r})
t = time.perf_counter()
res = sweep(case.ground, load, speeds, numerics={{"tolerance": {tol!r}}}, workers={workers!r})
print(json.dumps({{"seconds": time.perf_counter() - t, "evaluations": int(res.evaluations),
                  "u_max": [float(u) for u in res.u_max]}}))
"""


def run_old(n_speeds, tolerance, workers):
    from baseline import run_baseline

    return run_baseline(OLD.format(case=str(CASE), frequency=FREQUENCY, top=TOP_SPEED, n=n_speeds,
                                   tol=tolerance, workers=workers))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speeds", type=int, default=41, help="speeds of the sweep (default 41; odd keeps "
                                                           "every reference speed on the grid when 41)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--tolerance", type=float, default=1e-4, help="the sweep's tolerance (default 1e-4, "
                                                                 "the package default)")
    ap.add_argument("--make-reference", action="store_true")
    ap.add_argument("--baseline", action="store_true", help="run the b11870a engine's sweep side by side")
    args = ap.parse_args()
    if args.make_reference:
        make_reference(args.workers)
        return
    ref = json.loads(REFERENCE.read_text())
    ground, load, v_s, speeds = setup(args.speeds)
    load0 = os.getloadavg()
    c0, t = cpu_seconds(), time.perf_counter()
    res = sweep(ground, load, speeds, numerics={"tolerance": args.tolerance},
                workers=args.workers)
    wall, cpu = time.perf_counter() - t, cpu_seconds() - c0
    rs, ru = np.array(ref["speeds"]), np.array(ref["u_max"])
    idx = [int(np.argmin(np.abs(speeds - c))) for c in rs]
    on_grid = np.abs(speeds[idx] - rs) <= 1e-9 * v_s
    err = np.abs(res.u_max[idx] / ru - 1.0)[on_grid]
    err_norm = np.abs(res.u_max_normalized[idx] / (ru / ru[0]) - 1.0)[on_grid]
    print(f"sweep: seed 4.1 case, K = 1e-9, {FREQUENCY:g} Hz, {speeds.size} speeds 0 .. {TOP_SPEED:g} v_S "
          f"(v_S = {v_s:.1f} m/s), tolerance {args.tolerance:g}, {args.workers} workers")
    print(f"  {wall:.1f} s wall, {cpu:.1f} CPU-s, {res.evaluations:.3g} G evaluations")
    print(f"  against the reference (tolerance {ref['tolerance']:g}, {int(on_grid.sum())} speeds): "
          f"u_max max error {100 * err.max():.3f} %, normalised {100 * err_norm.max():.3f} % (target 0.5 %)")
    print(f"  reference at c = 0 against the Hankel integral: "
          f"{100 * (ru[0] / ref['u0_hankel'] - 1):+.4f} %")
    for c, u, e in zip(rs[on_grid], ru[on_grid], err):
        print(f"    c = {c:6.1f} m/s ({c / v_s:.3f} v_S): reference u_max {u:.6e} m, sweep {100 * e:.3f} % off")
    old = None
    if args.baseline:
        from baseline import BASELINE

        old = run_old(args.speeds, args.tolerance, args.workers)
        u_old = np.array(old["u_max"])
        err_old = np.abs(u_old[idx] / ru - 1.0)[on_grid]
        print(f"  engine {BASELINE}: {old['seconds']:.1f} s wall, {old['cpu_seconds_process_tree']:.1f} CPU-s, "
              f"{old['evaluations']:.3g} G evaluations, u_max max error {100 * err_old.max():.3f} %")
        print(f"  ratios this/{BASELINE}: time {wall / old['seconds']:.3f}, CPU "
              f"{cpu / old['cpu_seconds_process_tree']:.3f}, evaluations {res.evaluations / old['evaluations']:.3f} "
              f"(goal <= 0.1)")
        old.update(max_error=float(err_old.max()), u_max=None)
    print(f"  fast path for the moving load: {FAST_PATH}")
    print(f"  load average before/after: {load0[0]:.1f} / {os.getloadavg()[0]:.1f} (2 cores)")
    print(json.dumps({"speeds": int(speeds.size), "workers": args.workers, "tolerance": args.tolerance,
                      "seconds": wall, "cpu_seconds": cpu,
                      "evaluations": int(res.evaluations), "max_error": float(err.max()),
                      "max_error_normalized": float(err_norm.max()),
                      "reference_vs_hankel_c0": float(ru[0] / ref["u0_hankel"] - 1), "fast_path": FAST_PATH,
                      "baseline": old,
                      "load_before": load0[0], "load_after": os.getloadavg()[0]}))


if __name__ == "__main__":
    main()
