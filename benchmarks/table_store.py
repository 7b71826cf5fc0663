"""Receptance table with the FlexibilityStore against the engine as it was (b11870a), side by side.

The damped case of the issue (the default case: soil loss 0.03, viscous track), envelope
150 Hz, 60 m/s, spacings to 10 m, no offsets. Both engines run the same script in fresh
subprocesses (benchmarks/baseline.py: the baseline on ``poro_model`` of b11870a, the new one on
this checkout), alternating old, new, old, new, ... ``--repeat`` times, so that a pair sees the
same machine and the same cold caches; the time ratio printed is the median of the pairs'.
The answers (node values, moving receptances) come back from the subprocesses: the baseline's
table file is format 1, which this checkout no longer reads.
Prints wall and CPU seconds, G evaluations, their ratios, the machine's load, and the rail's
difference: max |T_new - T_old| / max |T_old| over the table nodes (T = T - T_rigid as
stored) and of the moving receptance at 0, 30 and 60 m/s, d = 0 and 10 m, 0-150 Hz; and the
issue's accuracy goal: each table's moving rail receptance against the direct moving-load
solution (``moving_load_response`` with the track, a 1 cm long load as in
tests/test_receptance.py, default tolerance) at 0, 10, ..., 150 Hz, d = 0, max over the
frequencies relative to max |direct| per speed (``--no-direct`` skips it: ~50 line solves).

Usage: python benchmarks/table_store.py [--quick] [--workers N] [--repeat N] [--no-direct]
(--quick: 60 Hz, 30 m/s.) Ends with one JSON line.
"""

import argparse
import json
import os
import statistics
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np
from baseline import BASELINE, run_baseline, run_checkout

from poro_model.case import load_case
from poro_model.fmu.build import DEFAULT_CASE
from poro_model.response import moving_load_response

SCRIPT = """
import json, math, time
import numpy as np
from poro_model.case import load_case
from poro_model.receptance import Envelope, ReceptanceTable, moving_receptance
case = load_case({case!r})
env = Envelope({band}, {speed}, 10.0, ())
t = time.perf_counter()
tab = ReceptanceTable.compute(case.ground, case.track, env, workers={workers})
dt = time.perf_counter() - t
np.save({path!r}, tab.delta["rail"])
w = 2 * math.pi * np.linspace(0, {band}, 31)
h = {{f"{{c:g}},{{d:g}}": moving_receptance(tab, c, w, d, "rail") for c in (0.0, {speed} / 2, {speed})
     for d in (0.0, 10.0)}}
print(json.dumps({{"seconds": dt, "evaluations": tab.meta["evaluations"],
                  "nodes": [tab.meta["grid"]["n_kx"], tab.meta["grid"]["n_omega"]],
                  "moving": {{k: [v.real.tolist(), v.imag.tolist()] for k, v in h.items()}}}}))
"""


def _moving(res) -> dict:
    return {k: np.array(v[0]) + 1j * np.array(v[1]) for k, v in res["moving"].items()}


def direct_rail(band: float, speeds) -> tuple[np.ndarray, dict]:
    """The direct moving-load rail receptance at every other frequency of the scripts' 31
    (0, band/15, ..., band), d = 0, for each speed: (frequencies [Hz], {speed: (n,) complex})."""
    case = load_case(DEFAULT_CASE)
    fs = np.linspace(0.0, band, 31)[::2]
    out = {}
    for c in speeds:
        out[c] = np.array([moving_load_response(case.ground, replace(case.load, half_length=0.01, frequency=float(f),
                                                                     speed=float(c)),
                                                x=np.array([0.0]), track=case.track).rail[0] for f in fs])
    return fs, out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=1, help="old/new pairs, alternating (median ratio)")
    ap.add_argument("--no-direct", action="store_true", help="skip the comparison with the direct solution")
    args = ap.parse_args()
    band, speed = (60.0, 30.0) if args.quick else (150.0, 60.0)
    tmp = Path(tempfile.gettempdir())
    paths = {k: str(tmp / f"poro-table-{k}-rail.npy") for k in ("old", "new")}
    code = {k: SCRIPT.format(case=str(DEFAULT_CASE), band=band, speed=speed, workers=args.workers,
                             path=paths[k]) for k in paths}
    load0 = os.getloadavg()
    pairs = [(run_baseline(code["old"]), run_checkout(code["new"])) for _ in range(max(1, args.repeat))]
    old, new = pairs[-1]
    ref_rail, new_rail = np.load(paths["old"]), np.load(paths["new"])
    node_err = float(np.max(np.abs(new_rail - ref_rail)) / np.max(np.abs(ref_rail)))
    h_old, h_new = _moving(old), _moving(new)
    worst = {}
    for c in (0.0, speed / 2, speed):
        for d in (0.0, 10.0):
            key = f"{c:g},{d:g}"
            scale = np.max(np.abs(h_old[f"{c:g},0"]))
            worst[f"c={c:g},d={d:g}"] = float(np.max(np.abs(h_new[key] - h_old[key])) / scale)
    direct = {}
    if not args.no_direct:
        _, h_dir = direct_rail(band, (0.0, speed / 2, speed))
        for c, hd in h_dir.items():
            scale = np.max(np.abs(hd))
            direct[f"c={c:g}"] = {k: float(np.max(np.abs(h[f"{c:g},0"][::2] - hd)) / scale)
                                  for k, h in (("new", h_new), ("old", h_old))}
    r_times = [n["seconds"] / o["seconds"] for o, n in pairs]
    r_cpu = [n["cpu_seconds_process_tree"] / o["cpu_seconds_process_tree"] for o, n in pairs]
    r_t, r_c = statistics.median(r_times), statistics.median(r_cpu)
    r_e = new["evaluations"] / old["evaluations"]
    print(f"table {band:g} Hz, {speed:g} m/s, default case (soil loss 0.03, viscous track), "
          f"{new['nodes'][0]} x {new['nodes'][1]} nodes, {args.workers} workers, {len(pairs)} pair(s)")
    for i, (o, n) in enumerate(pairs, 1):
        print(f"  pair {i}: engine {BASELINE} {o['seconds']:7.2f} s wall ({o['cpu_seconds_process_tree']:6.1f} CPU-s "
              f"of the process), this checkout {n['seconds']:6.2f} s ({n['cpu_seconds_process_tree']:5.1f} CPU-s): "
              f"time ratio {r_times[i - 1]:.3f}")
    print(f"  G evaluations: {old['evaluations']:.3g} old, {new['evaluations']:.3g} new")
    print(f"  ratios new/old: time {r_t:.3f} (median; range {min(r_times):.3f}-{max(r_times):.3f}), "
          f"CPU {r_c:.3f} (whole process, imports included), evaluations {r_e:.4f} (goal <= 0.1 each)")
    print(f"  rail T - T_rigid at the nodes: max |new - old| / max |old| = {node_err:.2e}; moving receptance "
          f"worst {max(worst.values()):.2e}")
    for c, e in direct.items():
        print(f"  rail moving receptance against the direct solution, {c} m/s, 0-{band:g} Hz: "
              f"this checkout {e['new']:.2e}, {BASELINE} {e['old']:.2e} (goal <= 5e-3)")
    print(f"  load average before/after: {load0[0]:.1f} / {os.getloadavg()[0]:.1f} (2 cores)")
    print(json.dumps({"band_hz": band, "max_speed": speed, "workers": args.workers, "pairs": len(pairs),
                      "seconds_old": [o["seconds"] for o, _ in pairs], "seconds_new": [n["seconds"] for _, n in pairs],
                      "cpu_old": [o["cpu_seconds_process_tree"] for o, _ in pairs],
                      "cpu_new": [n["cpu_seconds_process_tree"] for _, n in pairs],
                      "evaluations_old": old["evaluations"], "evaluations_new": new["evaluations"],
                      "time_ratio": r_t, "time_ratios": r_times, "cpu_ratio": r_c, "evaluation_ratio": r_e,
                      "rail_node_error": node_err, "rail_receptance_error": worst, "rail_vs_direct": direct,
                      "load_before": load0[0], "load_after": os.getloadavg()[0]}))


if __name__ == "__main__":
    main()
