"""Benchmark: the line path against the seed paper's 2-D FFT on the section 4.1 case.

Seed section 4.1: an 18 m Biot layer (K = 1e-9) on a stiff elastic half-space, a 0.3 m x 0.3 m
load, Q0 = 1 N, f = 64 Hz, speeds 0 ... 1.5 c_S. fft2 uses the paper's grid (2048^2 points,
|k| < 120 rad/m); the line path its automatic numerics. Prints the time of each, the ratio,
the largest relative difference in u_max, G evaluations per second, and ends with one line
holding a JSON object of the figures.

    python benchmarks/fast_vs_fft2.py            # 40 speeds (fft2 takes ~1 min per speed)
    python benchmarks/fast_vs_fft2.py --quick    # 4 speeds, fft2 512^2 at |k| < 30
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from poro_model.layers import Ground, Layer  # noqa: E402
from poro_model.loads import RectangularLoad  # noqa: E402
from poro_model.materials import BiotMedium, ElasticMedium  # noqa: E402
from poro_model import transforms as T  # noqa: E402
from poro_model.response import ResolutionWarning, moving_load_response  # noqa: E402
from poro_model.stiffness import surface_flexibility  # noqa: E402


def seed_case():
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "examples", "cases",
                        "seed_4_1_K1e-9.toml")
    try:
        from poro_model.case import load_case
        c = load_case(path)
        return c.ground, c.load
    except Exception:  # build it in code
        soil = BiotMedium(2.33e8, 1e8, 1816.0, 1000.0, 0.4, 1.0, 5.56e9, 1.0, 1e-9)
        g = Ground((Layer(soil, 18.0),), ElasticMedium(2.33e11, 1e11, 2000.0))
        return g, RectangularLoad(1.0, 0.15, 0.15, 64.0, 0.0)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="4 speeds, fft2 512^2 at |k| < 30 (smoke run)")
    ap.add_argument("--speeds", type=int, default=None, help="number of speeds (default 40; quick 4)")
    ap.add_argument("--nk", type=int, default=None, help="fft2 grid (default 2048; quick 512)")
    ap.add_argument("--kmax", type=float, default=None, help="fft2 |k| range (default 120; quick 30)")
    ap.add_argument("--tolerance", type=float, default=1e-3, help="line path tolerance (default 1e-3)")
    args = ap.parse_args(argv)
    nsp = args.speeds or (4 if args.quick else 40)
    nk = args.nk or (512 if args.quick else 2048)
    kmax = args.kmax or (30.0 if args.quick else 120.0)
    ground, load0 = seed_case()
    cs = ground.layers[0].medium.shear_speed if ground.layers else ground.base.shear_speed
    speeds = np.linspace(0.0, 1.5 * cs, nsp)
    print(f"seed 4.1 case: f = {load0.frequency:g} Hz, c_S = {cs:.1f} m/s, {nsp} speeds 0..{1.5 * cs:.1f} m/s")
    print(f"fft2: {nk}^2 points, |k| < {kmax:g} rad/m; line: tolerance {args.tolerance:g}")

    # flexibility evaluation rate (one large batch)
    kr = np.linspace(0.0, kmax, 200_000) + 1e-3
    t = time.perf_counter()
    surface_flexibility(ground, kr, load0.omega - 0.5 * kr * cs)
    rate = kr.size / (time.perf_counter() - t)
    print(f"flexibility evaluations per second: {rate:.3g}")

    rows = []
    t_line = t_fft = 0.0
    n_line = n_fft = 0
    for c in speeds:
        load = RectangularLoad(load0.amplitude, load0.half_length, load0.half_width, load0.frequency, float(c))
        t0 = time.perf_counter()
        rl = moving_load_response(ground, load, method="line", numerics={"tolerance": args.tolerance})
        t1 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ResolutionWarning)
            rf = moving_load_response(ground, load, method="fft2", numerics={"nk": nk, "kmax": kmax})
        t2 = time.perf_counter()
        t_line += t1 - t0
        t_fft += t2 - t1
        n_line += rl.grid["evaluations"]
        n_fft += rf.grid["evaluations"]
        d = rl.u_max / rf.u_max - 1
        rows.append((float(c), rl.u_max, rf.u_max, d, t1 - t0, t2 - t1, rl.grid["evaluations"]))
        print(f"c = {c:7.2f} m/s  u_max line {rl.u_max:.5e}  fft2 {rf.u_max:.5e}  diff {100 * d:+7.3f} %"
              f"  t_line {t1 - t0:6.2f} s  t_fft2 {t2 - t1:6.2f} s  G evals line {rl.grid['evaluations']}",
              flush=True)
    u_l = np.array([r[1] for r in rows])
    u_f = np.array([r[2] for r in rows])
    diff = np.abs(u_l / u_f - 1)
    norm_diff = np.abs((u_l / u_l[0]) / (u_f / u_f[0]) - 1)
    fig = {
        "case": "seed_4_1_K1e-9", "speeds": nsp, "fft2_nk": nk, "fft2_kmax": kmax,
        "line_tolerance": args.tolerance,
        "time_line_s": round(t_line, 3), "time_fft2_s": round(t_fft, 3),
        "speedup": round(t_fft / t_line, 2),
        "evaluations_line": int(n_line), "evaluations_fft2": int(n_fft),
        "evaluation_ratio": round(n_fft / n_line, 2),
        "max_rel_diff_u_max": float(diff.max()),
        "max_rel_diff_u_max_normalized": float(norm_diff.max()),
        "flexibility_evaluations_per_s": float(rate),
        "goal_speedup": 100, "goal_diff": 0.005,
    }
    print(f"time line {t_line:.2f} s, fft2 {t_fft:.2f} s, ratio {t_fft / t_line:.1f}x (goal >= 100x)")
    print(f"G evaluations: line {n_line}, fft2 {n_fft}, ratio {n_fft / n_line:.1f}")
    print(f"max relative difference in u_max: {100 * diff.max():.3f} % (goal <= 0.5 %);"
          f" normalised curve: {100 * norm_diff.max():.3f} %")
    print(json.dumps(fig))
    return 0


if __name__ == "__main__":
    sys.exit(main())
