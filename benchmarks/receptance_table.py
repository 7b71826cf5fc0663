"""Receptance table cost and accuracy (issues: stationary receptance tables; 12 and 16, ridges).

Builds, in one run, the table of a case (default: the default case, soil loss 0.03 and the
causal track law; --case for others, e.g. the seed's 4.2 case) for an envelope on

* the full spacing (dk = 0.1 rad/m, dW = 2 pi 1.5 Hz), evaluated both ways: interpolating dT
  itself (the previous method: the same nodes without the ground entries; note the kernels'
  kx rule is now dk/8 for both) and with the ridge treatment;
* the default rule's spacing, if it differs (a lightly damped ground: half of it);
* (unless --no-halved) half of the rule's spacing,

and reports each table's wall time (all cores), node count and G evaluations; the change of
the moving-frame rail receptance between today's default and the halved grid at speeds 0,
c_max/2, c_max, 0-band, d = 0 and d_max; and the rail error against the direct moving-load
solution (the adaptive line path, point-like load a = 1 cm) at a few (speed, frequency) points.

Usage: python benchmarks/receptance_table.py [--case PATH] [--quick] [--no-halved]
(--quick: band 60 Hz, speeds to 30 m/s, spacings to 10 m.) Ends with one JSON line.
"""

import argparse
import json
import math
import os
import time
from dataclasses import replace

import numpy as np

from poro_model.case import load_case
from poro_model.fmu.build import DEFAULT_CASE
from poro_model.receptance import Envelope, ReceptanceTable, moving_receptance
from poro_model.receptance.table import DEFAULT_DK, DEFAULT_DW, table_grid
from poro_model.response import moving_load_response


def _build(case, env, dk, dw, label):
    t = time.perf_counter()
    tab = ReceptanceTable.compute(case.ground, case.track, env, dk=dk, dw=dw)
    sec = time.perf_counter() - t
    g = tab.meta["grid"]
    print(f"{label:24s} dk = {dk:.4g} rad/m, dW = {dw / (2 * math.pi):.4g} Hz: {g['n_kx']} x "
          f"{g['n_omega']} = {g['n_kx'] * g['n_omega']} nodes, {tab.meta['evaluations']:.3g} G "
          f"evaluations, {sec:.1f} s wall", flush=True)
    return tab, {"seconds": sec, "nodes": g["n_kx"] * g["n_omega"], "evaluations": tab.meta["evaluations"]}


def _plain(tab):
    """The same nodes without the ground entries: dT itself interpolated (the previous method)."""
    return ReceptanceTable(tab.meta, tab.kx, tab.omega, tab.delta, tab.soil, tab.offsets)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--case", default=str(DEFAULT_CASE))
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--no-halved", action="store_true")
    args = ap.parse_args()
    case = load_case(args.case)
    env = Envelope(60.0, 30.0, 10.0, ()) if args.quick else Envelope(250.0, 100.0, 20.0, ())
    print(f"case {args.case}, envelope {env.as_dict()}, load {os.getloadavg()[0]:.1f} on "
          f"{os.cpu_count()} cores", flush=True)
    old, cost_old = _build(case, env, DEFAULT_DK, DEFAULT_DW, "full spacing")
    dk, dw = table_grid(case.ground, case.track, env)[2]
    if (dk, dw) == (DEFAULT_DK, DEFAULT_DW):
        new, cost_new = old, cost_old
    else:
        new, cost_new = _build(case, env, dk, dw, "the rule's (light damping)")
    costs = {"full": cost_old, "default": cost_new}
    worst = {}
    if not args.no_halved:
        fine, costs["halved"] = _build(case, env, dk / 2, dw / 2, "halved spacing")
        w = 2 * math.pi * np.linspace(0, env.band_hz, 26)
        for c in (0.0, 0.5 * env.max_speed, env.max_speed):
            for d in (0.0, env.max_spacing):
                hc = moving_receptance(new, c, w, d, "rail")
                hf = moving_receptance(fine, c, w, d, "rail")
                ref = np.max(np.abs(moving_receptance(fine, c, w, 0.0, "rail")))
                worst[f"c={c:g},d={d:g}"] = float(np.max(np.abs(hc - hf)) / ref)
                print(f"  c = {c:5.1f} m/s, d = {d:4.1f} m: max |H_default - H_halved| / max|H(d=0)| "
                      f"= {worst[f'c={c:g},d={d:g}']:.2e}", flush=True)
    errors = {"full_plain": {}, "full_ridges": {}, "default": {}}
    tables = {"full_plain": _plain(old), "full_ridges": old, "default": new}
    points = [(0.5 * env.max_speed, 0.04 * env.band_hz), (env.max_speed, 0.04 * env.band_hz),
              (0.5 * env.max_speed, 0.2 * env.band_hz), (env.max_speed, 0.5 * env.band_hz)]
    print("rail error against the direct solution, |H_table / H_direct - 1|:")
    for c, f in points:
        t = time.perf_counter()
        load = replace(case.load, frequency=f, speed=c, half_length=0.01)
        ref = complex(moving_load_response(case.ground, load, track=case.track, x=[0.0]).rail[0])
        key = f"c={c:g},f={f:g}"
        for name, tab in tables.items():
            errors[name][key] = float(abs(moving_receptance(tab, c, [2 * math.pi * f], 0.0, "rail")[0] / ref - 1))
        print(f"  c = {c:5.1f} m/s, f = {f:5.1f} Hz: full spacing {errors['full_plain'][key]:.2e} "
              f"(dT interpolated), {errors['full_ridges'][key]:.2e} (ridge treatment); the rule's "
              f"{errors['default'][key]:.2e}   [direct {time.perf_counter() - t:.1f} s]", flush=True)
    ratio = cost_new["seconds"] / cost_old["seconds"]
    print(f"the rule's / full spacing: {ratio:.2f}x wall time, "
          f"{cost_new['nodes'] / cost_old['nodes']:.2f}x nodes")
    out = {"case": args.case, "envelope": env.as_dict(), "load_average": os.getloadavg()[0], "costs": costs,
           "time_ratio_default_full": ratio, "rail_error_vs_direct": errors,
           "max_rail_change_default_halved": max(worst.values()) if worst else None, "rail_change": worst}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
