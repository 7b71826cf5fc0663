"""Regenerate every seed-paper figure (2-6) into --out and print the total time.

All scripts run in this one process, so the curves that figures share (the K = 1e-9 and
1e-7, phi = 0.4 curves of figures 2/3 and 4) are computed once. Options --quick and --out
are passed on to each script.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import common as C
import fig2_3_porosity
import fig4_permeability
import fig5_track
import fig6_beam_stiffness

SCRIPTS = (fig2_3_porosity, fig4_permeability, fig5_track, fig6_beam_stiffness)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="coarse grids (tests)")
    p.add_argument("--out", type=Path, default=C.DEFAULT_OUT, help="output directory")
    args = p.parse_args(argv)
    extra = ["--out", str(args.out)] + (["--quick"] if args.quick else [])
    t0 = time.perf_counter()
    times = {}
    for mod in SCRIPTS:
        t = time.perf_counter()
        mod.main(extra)
        times[mod.__name__] = round(time.perf_counter() - t, 1)
    total = time.perf_counter() - t0
    cpu = C.cpu_seconds()
    C.write_json(args.out / "run_all.json", {"seconds": round(total, 1), "cpu_seconds": round(cpu, 1),
                                             "cores": os.cpu_count(), "scripts": times,
                                             "quick": args.quick, "numerics": C.NUMERICS})
    print(f"run_all: {', '.join(f'{k} {v:.0f} s' for k, v in times.items())}")
    print(f"run_all: total {total:.1f} s ({total / 60:.1f} min) wall, {cpu:.0f} s CPU "
          f"(this process and its workers) on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
