"""Regenerate every seed-paper figure (2-6) into --out and print the total time.

All the scripts' work goes to one scheduler (common.run_figures, schedule.py): one process
pool for every figure, the dearest jobs first (and those that unlock a refinement pass), each
curve's next refinement pass queued as soon as that curve's previous pass is done, and the
curves that figures share (the K = 1e-9 and 1e-7, phi = 0.4 curves of figures 2/3 and 4)
computed once. Each figure is written when everything is done. Options --quick, --out,
--ratios and --refine are passed on to each script (fig6 takes --quick and --out only).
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


def _passes(runs) -> list:
    """Per figure and pass: speeds, computed, checked, CPU-s and the time the last curve's
    pass was done."""
    out = []
    for run in runs:
        levels = sorted({p["level"] for cv in run.curves for p in cv.passes})
        for lv in levels:
            ps = [p for cv in run.curves for p in cv.passes if p["level"] == lv]
            out.append({"figure": run.name, "level": lv,
                        **{k: sum(p[k] for p in ps) for k in ("speeds", "computed", "checked")},
                        "cpu_s": round(sum(p["cpu_s"] for p in ps), 1),
                        "max_cpu_s": max(p["max_cpu_s"] for p in ps),
                        "done_s": max(p["done_s"] for p in ps)})
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="coarse grids (tests)")
    p.add_argument("--out", type=Path, default=C.DEFAULT_OUT, help="output directory")
    p.add_argument("--ratios", help="base speed grid c/v_S, comma-separated (figs. 2-5)")
    p.add_argument("--refine", type=int, help="bisection passes (figs. 2-5)")
    p.add_argument("--workers", type=int, default=None, help="worker processes (default: cores)")
    args = p.parse_args(argv)
    extra = ["--out", str(args.out)] + (["--quick"] if args.quick else [])
    grid = (["--ratios", args.ratios] if args.ratios else []) + \
        (["--refine", str(args.refine)] if args.refine is not None else [])
    t0 = time.perf_counter()
    runs = [mod.setup(extra + (grid if mod is not fig6_beam_stiffness else []))
            for mod in SCRIPTS]
    sched = C.run_figures(runs, workers=args.workers)
    total = time.perf_counter() - t0
    cpu = C.cpu_seconds()
    # every distinct job once (a curve two figures share is one set of jobs)
    recs = [v for v in sched.memo.values() if isinstance(v, dict)]
    acc = C.accuracy_totals(recs)
    times = {run.name: run.done_s for run in runs}
    C.write_json(args.out / "run_all.json", {
        "seconds": round(total, 1), "cpu_seconds": round(cpu, 1), "cores": os.cpu_count(),
        "scripts": times, "quick": args.quick, "numerics": C.NUMERICS,
        "evaluations": acc["evaluations"], "jobs": acc["points"],
        "checked_points": acc["checked_points"],
        "resolution_warnings": acc["resolution_warnings"],
        "scheduler": sched.stats(), "passes": _passes(runs),
        "load_average": [round(v, 2) for v in os.getloadavg()]})
    print(f"run_all: last results at {', '.join(f'{k} {v:.0f} s' for k, v in times.items())}")
    print(f"run_all: {acc['points']} jobs, {acc['evaluations']} G evaluations, "
          f"{acc['checked_points']} checked, {acc['resolution_warnings']} ResolutionWarnings; "
          f"idle cores {sched.stats()['idle_core_seconds']:.0f} s")
    print(f"run_all: total {total:.1f} s ({total / 60:.1f} min) wall, {cpu:.0f} s CPU "
          f"(this process and its workers) on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
