"""Ground-engine cost: flexibility evaluations per second, and time against the number of layers.

Runs in one process, side by side:
1. evaluations per second of G(kr, Omega) for the seed section 4.1 ground (Biot layer over an
   elastic half-space), a bare elastic half-space and a 4-layer mixed ground;
2. time of N = 1, 2, 4, 8, 16, 32 Biot layers over the half-space at a fixed number of points,
   and the log-log slope of time against N (goal <= 1.2: the condensation is linear in N);
3. the cost of the batched 3x3 algebra: numpy.linalg.solve vs the explicit formulas.

Usage: python benchmarks/flexibility.py [--points N]
Ends with one line holding a JSON object of the figures.
"""

import argparse
import json
import time

import numpy as np

from poro_model.ground._smallmat import invf, mmf
from poro_model.ground.layers import Ground, Layer
from poro_model.ground.materials import BiotMedium, ElasticMedium
from poro_model.ground.stiffness import surface_flexibility

SOIL = BiotMedium(2.33e8, 1e8, 1816.0, 1000.0, 0.4, 1.0, 5.56e9, 1.0, 1e-9)
BASE = ElasticMedium(2.33e11, 1e11, 2000.0)


def timed(fun, repeat=3):
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        fun()
        best = min(best, time.perf_counter() - t)
    return best


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=200_000)
    args = ap.parse_args()
    n = args.points
    rng = np.random.default_rng(0)
    kr = rng.uniform(0, 120, n)
    om = 2 * np.pi * 64 - rng.uniform(0, 1, n) * 800.0  # Omega = omega - kx c over the sweeps
    figures = {}
    grounds = {
        "seed_4_1": Ground((Layer(SOIL, 18.0),), BASE),
        "elastic_halfspace": Ground((), ElasticMedium(2.33e8, 1e8, 1816.0, 0.05)),
        "mixed_4_layers": Ground((Layer(SOIL, 2.0), Layer(ElasticMedium(3e8, 1.2e8, 1900, 0.03), 3.0),
                                  Layer(SOIL, 5.0), Layer(SOIL, 8.0)), BASE),
    }
    for name, g in grounds.items():
        t = timed(lambda g=g: surface_flexibility(g, kr, om))
        figures[f"evals_per_s_{name}"] = n / t
        print(f"{name:>20}: {n / t:12.0f} evaluations/s")

    m = max(n // 10, 2000)
    ns = [1, 2, 4, 8, 16, 32]
    times = []
    for N in ns:
        g = Ground(tuple(Layer(SOIL, 18.0 / N) for _ in range(N)), BASE)
        times.append(timed(lambda g=g: surface_flexibility(g, kr[:m], om[:m]), repeat=2))
        print(f"  N = {N:2d} layers: {times[-1] * 1e3:8.1f} ms for {m} points")
    slope = np.polyfit(np.log(ns), np.log(times), 1)[0]
    slope_tail = np.polyfit(np.log(ns[2:]), np.log(times[2:]), 1)[0]
    print(f"log-log slope of time vs N: {slope:.3f} (all), {slope_tail:.3f} (N >= 4); goal <= 1.2")
    figures.update(layer_slope=slope, layer_slope_N_ge_4=slope_tail,
                   layer_times_s=dict(zip(map(str, ns), times)))

    a = rng.standard_normal((4096, 3, 3)) + 1j * rng.standard_normal((4096, 3, 3))
    af = np.ascontiguousarray(np.moveaxis(a, 0, -1))
    t_np = timed(lambda: np.linalg.solve(a, a), 5) / 4096 * 1e9
    t_mmf = timed(lambda: mmf(af, af), 5) / 4096 * 1e9
    t_inv = timed(lambda: invf(af), 5) / 4096 * 1e9
    print(f"3x3 complex, ns per matrix: numpy.linalg.solve {t_np:.0f}, mmf (3,3,N) {t_mmf:.0f}, invf {t_inv:.0f}")
    figures.update(ns_linalg_solve_3x3=t_np, ns_mm_first=t_mmf, ns_inv_first=t_inv)
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
