"""Receptance table cost and accuracy (issue: stationary receptance tables).

Builds the table of the seed's section 4.2 track case (K = 1e-9, the seed's hysteretic track
law and undamped soil as printed, and the default case with soil loss 0.03 and the causal
track law) for the envelope band 0-250 Hz, speeds to 100 m/s, wheel spacings to 20 m, on the
default grid rule and on a grid with both spacings halved, in one run; reports the wall time
on all cores and the change of the moving-frame rail receptance between the two grids at
speeds 0, 50, 100 m/s and 0-250 Hz, d = 0 and 20 m.

Usage: python benchmarks/receptance_table.py [--case PATH] [--quick]
(--quick: band 60 Hz, speeds to 30 m/s, spacings to 10 m.) Ends with one JSON line.
"""

import argparse
import json
import math
import time

import numpy as np

from poro_model.case import load_case
from poro_model.fmu.build import DEFAULT_CASE
from poro_model.receptance import Envelope, ReceptanceTable, moving_receptance


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--case", default=str(DEFAULT_CASE))
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    case = load_case(args.case)
    env = Envelope(60.0, 30.0, 10.0, ()) if args.quick else Envelope(250.0, 100.0, 20.0, ())
    t = time.perf_counter()
    coarse = ReceptanceTable.compute(case.ground, case.track, env)
    t_coarse = time.perf_counter() - t
    g = coarse.meta["grid"]
    print(f"default grid: {g['n_kx']} x {g['n_omega']} nodes, {coarse['meta']['evaluations']:.3g} "
          f"G evaluations, {t_coarse:.1f} s wall (goal <= 60 s on 2 cores)")
    t = time.perf_counter()
    fine = ReceptanceTable.compute(case.ground, case.track, env, dk=g["dk"] / 2, dw=g["domega"] / 2)
    t_fine = time.perf_counter() - t
    gf = fine.meta["grid"]
    print(f"halved grid:  {gf['n_kx']} x {gf['n_omega']} nodes, {t_fine:.1f} s wall")
    tc, tf = coarse, fine
    freqs = np.linspace(0, env.band_hz, 26)
    w = 2 * math.pi * freqs
    worst = {}
    for c in (0.0, 0.5 * env.max_speed, env.max_speed):
        for d in (0.0, env.max_spacing):
            hc = moving_receptance(tc, c, w, d, "rail")
            hf = moving_receptance(tf, c, w, d, "rail")
            ref = np.max(np.abs(moving_receptance(tf, c, w, 0.0, "rail")))
            err = float(np.max(np.abs(hc - hf)) / ref)
            worst[f"c={c:g},d={d:g}"] = err
            print(f"  c = {c:5.1f} m/s, d = {d:4.1f} m: max |H_default - H_halved| / max|H(d=0)| = {err:.2e}")
    out = {"case": args.case, "envelope": env.as_dict(), "seconds_default": t_coarse, "seconds_halved": t_fine,
           "nodes_default": g["n_kx"] * g["n_omega"], "nodes_halved": gf["n_kx"] * gf["n_omega"],
           "evaluations_default": coarse.meta["evaluations"], "max_rail_change": max(worst.values()),
           "rail_change": worst}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
