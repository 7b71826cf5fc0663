"""Benchmark: the line path against the seed paper's 2-D FFT (seed sections 4.1 and 4.2.1).

Case 1, seed section 4.1 (examples/cases/seed_4_1_K1e-9.toml): an 18 m Biot layer
(K = 1e-9) on a stiff elastic half-space, a 0.3 m x 0.3 m load, Q0 = 1 N, f = 64 Hz, speeds
0 ... 1.5 c_S. Case 2, seed section 4.2.1 (examples/cases/seed_4_2_track_K1e-9.toml): the
Sheng track on the same soil (rail load over |x| < 0.15 m, ballast width 1.6 m); fft2 then
takes A6 from the adaptive ky quadrature (``response.fft2_response(..., track=...)``).

fft2 uses the paper's grid (2048^2 points, |k| < 120 rad/m); the line path its automatic
numerics. Per speed: the time of each path, their ratio, u_max of each (and the rail's with a
track). At c = 0 an independent reference, u(0) by an adaptive Hankel integral (scipy quad
over kr of G(kr) kr Q(kr), Q the angular integral of the load spectrum; seed case only, the
track has no radial symmetry), shows which path is accurate. Ends with one line holding a
JSON object of the figures.

    python benchmarks/fast_vs_fft2.py            # 40 + 8 speeds (fft2 takes ~1 min per speed)
    python benchmarks/fast_vs_fft2.py --speeds 4 --track-speeds 3
    python benchmarks/fast_vs_fft2.py --quick    # 4 + 2 speeds, fft2 512^2 at |k| < 30
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import warnings
from dataclasses import replace

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from poro_model import transforms as T  # noqa: E402
from poro_model.case import load_case  # noqa: E402
from poro_model.ground.stiffness import surface_flexibility  # noqa: E402
from poro_model.response import ResolutionWarning, moving_load_response  # noqa: E402

CASES = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "examples", "cases")


def hankel_u0(ground, load, kmax=None, nth=600, epsrel=1e-9):
    """u(0) [m] at c = 0 by an independent adaptive Hankel-type integral (scipy quad).

    u(0) = int_0^kmax G(kr, omega) kr Q(kr) dkr, Q(kr) = 4 int_0^{pi/2} q^(kr cos t, kr sin t) dt
    (G is radially symmetric at c = 0): quad on 40 pieces of [0, 2 k_f,max] (and at the
    feature wavenumbers), then on pieces of width pi/a up to kmax (default 300/a, where the
    sinc^2 tail leaves ~1e-5). Shares only G and the load spectrum with the line path.
    """
    from scipy import integrate

    a = load.half_length
    kmax = kmax or 300.0 / a
    th, wt = np.polynomial.legendre.leggauss(nth)
    th, wt = (th + 1) * np.pi / 4, wt * np.pi / 4
    ct, st = np.cos(th), np.sin(th)

    def f(k):
        Q = 4.0 * np.dot(wt, load.spectrum(k * ct, k * st))
        return complex(surface_flexibility(ground, np.array([k]), np.array([load.omega]))[0]) * k * Q

    feats = T.feature_wavenumbers(ground, load.omega)[:, 0]
    feats = np.sort(feats[np.isfinite(feats)])
    k1 = 2.0 * feats.max()
    edges = np.unique(np.concatenate([np.linspace(0, k1, 41), feats[feats < k1]]))
    step = math.pi / a
    edges = np.concatenate([edges, np.arange(math.ceil(k1 / step) * step, kmax, step), [kmax]])
    total = 0j
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for lo, hi in zip(edges[:-1], edges[1:]):
            if hi > lo:
                total += integrate.quad(f, lo, hi, complex_func=True, limit=400, epsrel=epsrel, epsabs=0)[0]
    return total


def run_case(name, speeds, nk, kmax, tol, track_case):
    case = load_case(os.path.join(CASES, name + ".toml"))
    ground, load0, track = case.ground, case.load, case.track
    rows = []
    for c in speeds:
        load = replace(load0, speed=float(c))
        t0 = time.perf_counter()
        rl = moving_load_response(ground, load, method="line", numerics={"tolerance": tol}, track=track)
        t1 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ResolutionWarning)
            rf = moving_load_response(ground, load, method="fft2", numerics={"nk": nk, "kmax": kmax}, track=track)
        t2 = time.perf_counter()
        row = {"speed": float(c), "t_line": t1 - t0, "t_fft2": t2 - t1, "ratio": (t2 - t1) / (t1 - t0),
               "u_max_line": rl.u_max, "u_max_fft2": rf.u_max, "rel_diff": rl.u_max / rf.u_max - 1,
               "u0_line": abs(rl.u_origin), "u0_fft2": abs(rf.u_origin),
               "evals_line": int(rl.grid["evaluations"]), "evals_fft2": int(rf.grid["evaluations"])}
        extra = ""
        if track is not None:
            row.update(rail_max_line=rl.rail_max, rail_max_fft2=rf.rail_max)
            extra = f"  rail {rl.rail_max:.5e} / {rf.rail_max:.5e}"
        rows.append(row)
        print(f"  c = {c:7.2f} m/s  t_line {row['t_line']:6.2f} s  t_fft2 {row['t_fft2']:6.2f} s  "
              f"ratio {row['ratio']:6.1f}"
              f"  u_max line {rl.u_max:.5e}  fft2 {rf.u_max:.5e}  diff {100 * row['rel_diff']:+7.3f} %{extra}"
              f"  G evals line {row['evals_line']}", flush=True)
    return case, rows


def summary(rows):
    t_l = sum(r["t_line"] for r in rows)
    t_f = sum(r["t_fft2"] for r in rows)
    u_l = np.array([r["u_max_line"] for r in rows])
    u_f = np.array([r["u_max_fft2"] for r in rows])
    return {"time_line_s": round(t_l, 3), "time_fft2_s": round(t_f, 3), "speedup": round(t_f / t_l, 2),
            "evaluations_line": int(sum(r["evals_line"] for r in rows)),
            "evaluations_fft2": int(sum(r["evals_fft2"] for r in rows)),
            "max_rel_diff_u_max": float(np.abs(u_l / u_f - 1).max()),
            "max_rel_diff_u_max_normalized": float(np.abs((u_l / u_l[0]) / (u_f / u_f[0]) - 1).max()),
            "per_speed": [{k: (round(v, 4) if k.startswith("t_") or k == "ratio" else v) for k, v in r.items()}
                          for r in rows]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="4 + 2 speeds, fft2 512^2 at |k| < 30 (smoke run)")
    ap.add_argument("--speeds", type=int, default=None, help="seed 4.1 speeds (default 40; quick 4)")
    ap.add_argument("--track-speeds", type=int, default=None, help="track speeds 0..200 m/s (default 8; quick 2)")
    ap.add_argument("--nk", type=int, default=None, help="fft2 grid (default 2048; quick 512)")
    ap.add_argument("--kmax", type=float, default=None, help="fft2 |k| range (default 120; quick 30)")
    ap.add_argument("--tolerance", type=float, default=1e-3, help="line path tolerance (default 1e-3)")
    args = ap.parse_args(argv)
    nsp = args.speeds or (4 if args.quick else 40)
    ntr = args.track_speeds or (2 if args.quick else 8)
    nk = args.nk or (512 if args.quick else 2048)
    kmax = args.kmax or (30.0 if args.quick else 120.0)
    case = load_case(os.path.join(CASES, "seed_4_1_K1e-9.toml"))
    ground, load0 = case.ground, case.load
    cs = ground.layers[0].medium.shear_speed if ground.layers else ground.base.shear_speed
    print(f"fft2: {nk}^2 points, |k| < {kmax:g} rad/m; line: tolerance {args.tolerance:g}")

    # flexibility evaluation rate (one large batch)
    kr = np.linspace(0.0, kmax, 200_000) + 1e-3
    t = time.perf_counter()
    surface_flexibility(ground, kr, load0.omega - 0.5 * kr * cs)
    rate = kr.size / (time.perf_counter() - t)
    print(f"flexibility evaluations per second: {rate:.3g}")

    # independent c = 0 reference of the seed case
    t = time.perf_counter()
    ref = hankel_u0(ground, replace(load0, speed=0.0), kmax=(100.0 / load0.half_length) if args.quick else None)
    t_ref = time.perf_counter() - t
    print(f"c = 0 reference (adaptive Hankel integral, {t_ref:.0f} s): |u(0)| = {abs(ref):.6e} m")

    speeds = np.linspace(0.0, 1.5 * cs, nsp)
    print(f"seed 4.1 case: f = {load0.frequency:g} Hz, c_S = {cs:.1f} m/s, {nsp} speeds 0..{1.5 * cs:.1f} m/s")
    _, rows = run_case("seed_4_1_K1e-9", speeds, nk, kmax, args.tolerance, False)
    r0 = rows[0]
    err_l, err_f = r0["u0_line"] / abs(ref) - 1, r0["u0_fft2"] / abs(ref) - 1
    print(f"  at c = 0 against the reference: line {100 * err_l:+.4f} %, fft2 {100 * err_f:+.4f} %")

    tspeeds = np.linspace(0.0, 200.0, ntr)
    print(f"seed 4.2.1 track case: {ntr} speeds 0..200 m/s")
    _, trows = run_case("seed_4_2_track_K1e-9", tspeeds, nk, kmax, args.tolerance, True)

    s1, s2 = summary(rows), summary(trows)
    for label, s in (("seed 4.1", s1), ("track", s2)):
        print(f"{label}: time line {s['time_line_s']:.2f} s, fft2 {s['time_fft2_s']:.2f} s, ratio {s['speedup']:.1f}x;"
              f" G evaluations line {s['evaluations_line']}, fft2 {s['evaluations_fft2']};"
              f" max |u_max line / fft2 - 1| {100 * s['max_rel_diff_u_max']:.3f} %"
              f" (normalised curve {100 * s['max_rel_diff_u_max_normalized']:.3f} %)")
    fig = {"fft2_nk": nk, "fft2_kmax": kmax, "line_tolerance": args.tolerance,
           "flexibility_evaluations_per_s": float(rate),
           "reference_c0_u0": abs(ref), "reference_method": "adaptive Hankel integral (scipy quad)",
           "c0_rel_err_line": float(err_l), "c0_rel_err_fft2": float(err_f),
           "seed_4_1_K1e-9": {"speeds": nsp, **s1}, "seed_4_2_track_K1e-9": {"speeds": ntr, **s2},
           "goal_speedup": 100, "goal_diff": 0.005}
    print(json.dumps(fig))
    return 0


if __name__ == "__main__":
    sys.exit(main())
