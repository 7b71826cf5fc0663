"""Receptance table with the FlexibilityStore against the engine as it was (b11870a), one run.

The damped case of the issue (the default case: soil loss 0.03, viscous track), envelope
150 Hz, 60 m/s, spacings to 10 m, no offsets. The baseline runs in a subprocess on
``poro_model`` of b11870a (benchmarks/baseline.py), then this checkout's table with the store.
The baseline's answers (its node values, and its own moving receptances) come back from the
subprocess: its table file is format 1, which this checkout no longer reads.
Prints wall and CPU seconds, G evaluations, their ratios, the machine's load, and the rail's
difference: max |T_store - T_old| / max |T_old| over the table nodes (T = T - T_rigid as
stored) and of the moving receptance at 0, 30 and 60 m/s, d = 0 and 10 m, 0-150 Hz.

Usage: python benchmarks/table_store.py [--quick] [--workers N]
(--quick: 60 Hz, 30 m/s.) Ends with one JSON line.
"""

import argparse
import json
import math
import os
import tempfile
import time
from pathlib import Path

import numpy as np
from baseline import BASELINE, cpu_seconds, run_baseline

from poro_model.case import load_case
from poro_model.fmu.build import DEFAULT_CASE
from poro_model.receptance import Envelope, ReceptanceTable, moving_receptance

OLD = """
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
                  "moving": {{k: [v.real.tolist(), v.imag.tolist()] for k, v in h.items()}}}}))
"""


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    band, speed = (60.0, 30.0) if args.quick else (150.0, 60.0)
    case = load_case(DEFAULT_CASE)
    env = Envelope(band, speed, 10.0, ())
    load0 = os.getloadavg()
    path = str(Path(tempfile.gettempdir()) / "poro-table-baseline-rail.npy")
    old = run_baseline(OLD.format(case=str(DEFAULT_CASE), band=band, speed=speed,
                                  workers=args.workers, path=path))
    c0, t = cpu_seconds(), time.perf_counter()
    new = ReceptanceTable.compute(case.ground, case.track, env, workers=args.workers, store=True)
    t_new, cpu_new = time.perf_counter() - t, cpu_seconds() - c0
    ref_rail = np.load(path)
    node_err = float(np.max(np.abs(new.delta["rail"] - ref_rail)) / np.max(np.abs(ref_rail)))
    w = 2 * math.pi * np.linspace(0, band, 31)
    h_old = {k: np.array(v[0]) + 1j * np.array(v[1]) for k, v in old["moving"].items()}
    worst = {}
    for c in (0.0, speed / 2, speed):
        for d in (0.0, 10.0):
            h_new = moving_receptance(new, c, w, d, "rail")
            scale = np.max(np.abs(h_old[f"{c:g},0"]))
            worst[f"c={c:g},d={d:g}"] = float(np.max(np.abs(h_new - h_old[f"{c:g},{d:g}"])) / scale)
    r_t, r_e = t_new / old["seconds"], new.meta["evaluations"] / old["evaluations"]
    print(f"table {band:g} Hz, {speed:g} m/s, default case (soil loss 0.03, viscous track), "
          f"{new.meta['grid']['n_kx']} x {new.meta['grid']['n_omega']} nodes, {args.workers} workers")
    print(f"  engine {BASELINE}: {old['seconds']:8.1f} s wall, {old['cpu_seconds_process_tree']:8.1f} CPU-s, "
          f"{old['evaluations']:.3g} G evaluations")
    print(f"  store:          {t_new:8.1f} s wall, {cpu_new:8.1f} CPU-s, {new.meta['evaluations']:.3g} G evaluations")
    print(f"  ratios new/old: time {r_t:.3f}, CPU {cpu_new / old['cpu_seconds_process_tree']:.3f}, "
          f"evaluations {r_e:.4f} (goal <= 0.1 each)")
    print(f"  rail T - T_rigid at the nodes: max |new - old| / max |old| = {node_err:.2e}; moving receptance "
          f"worst {max(worst.values()):.2e} (goal <= 5e-3)")
    print(f"  load average before/after: {load0[0]:.1f} / {os.getloadavg()[0]:.1f} (2 cores)")
    print(json.dumps({"band_hz": band, "max_speed": speed, "workers": args.workers,
                      "seconds_old": old["seconds"], "seconds_new": t_new, "cpu_old": old["cpu_seconds_process_tree"],
                      "cpu_new": cpu_new, "evaluations_old": old["evaluations"],
                      "evaluations_new": new.meta["evaluations"], "time_ratio": r_t, "evaluation_ratio": r_e,
                      "rail_node_error": node_err, "rail_receptance_error": worst,
                      "load_before": load0[0], "load_after": os.getloadavg()[0]}))


if __name__ == "__main__":
    main()
