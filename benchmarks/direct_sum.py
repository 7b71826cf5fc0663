"""The line path's final kx sum: factorised phases (poro_model.direct_sum) against the pairwise sum.

Solves two moving-load points of the seed's 4.1 case (K = 1e-9, tolerance 1e-3, no check): a
1 Hz load at 0.6 v_S (60 m window, ~29,000 kx nodes) and a 64 Hz load at 0.5 v_S (6 m window,
~10,000 nodes). On each point's nodes and weights it then times, alternately in this process,
the sum at the line's 801 samples and at the convergence check's dense points (three runs of
81) by ``direct_sum`` and by the pairwise sum exp(i k x) for every pair (the code before:
``direct_sum._pairwise``, the same function with its cos + i sin phases; the plain
``np.exp(1j ...)`` is timed too). Prints CPU seconds (best of the repeats), their ratios, the
largest relative difference, and the whole point's CPU seconds for scale. Everything runs on
one BLAS thread, as the package's sweep, study and figure jobs do (poro_model.parallel): on a
loaded machine OpenBLAS's threads make the small phase-table product wait for a descheduled
thread (measured 0.17 s instead of 0.009 s for the 64 Hz samples at load 4.7).

Usage: PYTHONPATH=. python benchmarks/direct_sum.py [--repeat 3]. Ends with one JSON line.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from poro_model import transforms as T  # noqa: E402
from poro_model.case import load_case  # noqa: E402
from poro_model.direct_sum import _pairwise, direct_sum  # noqa: E402

CASE = HERE.parent / "examples" / "cases" / "seed_4_1_K1e-9.toml"
POINTS = ((1.0, 0.6), (64.0, 0.5))    # (frequency [Hz], speed / v_S)


def _plain(k, w, xs):
    """The sum as it was: np.exp(1j * outer) in blocks of <= 2e6 phases."""
    out = np.zeros((w.shape[0], xs.size), complex)
    step = max(1, min(256, int(2e6 // max(k.size, 1))))
    for s in range(0, xs.size, step):
        out[:, s:s + step] = (np.exp(1j * np.outer(xs[s:s + step], k)) @ w.T).T
    return out


def _best(f, res, xs, repeat):
    """(best CPU seconds, value) of f(nodes, weights, xs) over the repeats."""
    best = math.inf
    for _ in range(repeat):
        t = time.process_time()
        v = f(res.nodes, res.weights, xs)
        best = min(best, time.process_time() - t)
    return best, v


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=3)
    args = p.parse_args(argv)
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        rows = _run(args.repeat)
    print(json.dumps({"rows": rows, "load_average": os.getloadavg()}))


def _run(repeat):
    case = load_case(CASE)
    top = case.ground.layers[0].medium
    v_s = math.sqrt(top.mu / top.rho)
    rows = []
    for f_hz, frac in POINTS:
        load = replace(case.load, frequency=f_hz, speed=frac * v_s)
        t = time.process_time()
        res = T.line_response(case.ground, load, tolerance=1e-3, check=False)
        solve = time.process_time() - t
        X = res.info["window"]
        sets = {"samples": np.linspace(-X, X, 801),
                "dense": np.concatenate([np.linspace(-0.5, 0.5, 81), np.linspace(-0.3, 0.0, 81),
                                         np.linspace(0.0, 0.3, 81)])}
        for name, xs in sets.items():
            t_new, a = _best(direct_sum, res, xs, repeat)
            t_pair, b = _best(_pairwise, res, xs, repeat)
            t_plain, c = _best(_plain, res, xs, repeat)
            diff = float(np.max(np.abs(a - c)) / np.max(np.abs(c)))
            rows.append({"frequency_hz": f_hz, "speed_over_vs": frac, "points": name, "n_x": int(xs.size),
                         "kx_nodes": int(res.nodes.size), "cpu_direct_sum": t_new, "cpu_pairwise": t_pair,
                         "cpu_plain_exp": t_plain, "ratio_vs_plain": t_new / t_plain, "max_rel_diff": diff,
                         "cpu_solve": solve})
            print(f"{f_hz:g} Hz, {frac:g} v_S, {name} ({xs.size} x, {res.nodes.size} nodes): direct_sum "
                  f"{t_new:.3f} s, pairwise cos/sin {t_pair:.3f} s, plain exp {t_plain:.3f} s "
                  f"(ratio {t_new / t_plain:.3f}); max rel. difference {diff:.1e}; the solve {solve:.2f} s",
                  file=sys.stderr)
    return rows


if __name__ == "__main__":
    main()
