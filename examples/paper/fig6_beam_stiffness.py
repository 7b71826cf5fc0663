"""Seed paper figure 6: effect of the rail bending stiffness (section 4.2.2).

|u_z(x, y = 0)| of the soil surface along the track centre line in the moving frame (x > 0
ahead of the load), f = 64 Hz, the section 4.2 track on the K = 1e-9 m^3 s/kg soil, for the
rail bending stiffness EI times 0.1, 1 and 10 (EI = 2.11e11 Pa x 3.055e-5 m^4 = 6.45e6 N m^2),
at the load speeds c = M_R c_R with M_R = 0.5 (a) and 1.5 (b). c_R is the Rayleigh speed of
the Biot soil at 64 Hz from poro_model.ground.waves (247.0 m/s; the paper quotes 243 m/s, the
drained frame's value). Peaks of |u_z| along x are found with scipy.signal.find_peaks.

Writes fig6.png/.csv/.json into --out.
"""

from __future__ import annotations

import csv
import time

import common as C
import numpy as np

CASE = "seed_4_2_track_K1e-9"
EI_FACTORS = (0.1, 1.0, 10.0)
MACH = (0.5, 1.5)
X_RANGE = 20.0


def setup(argv=None) -> C.FigureRun:
    """The figure's six line jobs and its output step (common.run_figures runs them)."""
    p = C.parser(__doc__.splitlines()[0])
    p.add_argument("--ei-factors", type=lambda s: tuple(float(v) for v in s.split(",")),
                   default=EI_FACTORS, help="multipliers of the rail EI (default 0.1,1,10)")
    p.add_argument("--nx", type=int, default=None, help="points along x (default 401, quick 81)")
    args = p.parse_args(argv)
    nx = args.nx or (81 if args.quick else 401)
    cs = C.case(CASE)
    load = C.replace(cs.load, frequency=64.0)
    c_r = C.rayleigh_speed(cs.ground, load.frequency)
    v_s = C.shear_speed(cs.ground)
    x = np.linspace(-X_RANGE, X_RANGE, nx)
    runs = [(m, fac) for m in MACH for fac in args.ei_factors]
    jobs = [(cs.ground, load, C.replace(cs.track, I=cs.track.I * fac), m * c_r, x)
            for m, fac in runs]
    costs = [C.job_cost(g, ld, tr, c, v_s) for g, ld, tr, c, _ in jobs]
    return C.FigureRun("fig6_beam_stiffness", line_jobs=jobs, line_costs=costs,
                       write=lambda run: write(args, cs, c_r, x, runs, run), tag="fig6 ")


def main(argv=None):
    t0 = time.perf_counter()
    C.run_figures([setup(argv)])
    print(f"fig6_beam_stiffness: {time.perf_counter() - t0:.1f} s")


def write(args, cs, c_r, x, runs, run):
    """fig6.csv/.json/.png from the finished run (run.lines: the line jobs' records)."""
    lines = [r["u_z"] for r in run.lines]
    print(f"fig6: {len(lines)} responses, the last done at {run.done_s:.1f} s")

    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "fig6.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["x_m"] + [f"abs_uz_MR{m:g}_EIx{fac:g}_m" for m, fac in runs])
        for i, xi in enumerate(x):
            w.writerow([f"{xi:.4f}"] + [f"{abs(u[i]):.6e}" for u in lines])
    from scipy.signal import find_peaks

    summary = []
    for (m, fac), u, rec in zip(runs, lines, run.lines):
        a = np.abs(u)
        pk, _ = find_peaks(a, prominence=0.05 * a.max())
        summary.append({"M_R": m, "speed": round(m * c_r, 3), "EI_factor": fac,
                        "EI": cs.track.EI * fac, "u_max": float(f"{a.max():.5e}"),
                        "x_at_max": round(float(x[np.argmax(a)]), 3),
                        "u_at_x0": float(f"{a[np.argmin(np.abs(x))]:.5e}"),
                        "peaks": [{"x": round(float(x[i]), 3), "u": float(f"{a[i]:.5e}")}
                                  for i in pk], **C.point_accuracy(rec)})
    C.write_json(out / "fig6.json", {"figure": "fig6", "numerics": C.NUMERICS, "case": CASE,
                                     "frequency": 64.0, "c_R": round(c_r, 3),
                                     "seconds": run.done_s, "curves": summary,
                                     "accuracy": C.accuracy_totals(run.lines)})

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(MACH), figsize=(6.2 * len(MACH), 4.6), squeeze=False)
    for ax, m in zip(axes[0], MACH):
        for (mm, fac), u in zip(runs, lines):
            if mm == m:
                ax.plot(x, np.abs(u), lw=1.3, label=f"EI x {fac:g} ({cs.track.EI * fac:.3g} N m^2)")
        ax.set_title(f"({'ab'[MACH.index(m)]}) M_R = c/c_R = {m:g}  (c = {m * c_r:.1f} m/s)",
                     fontsize=9)
        ax.set_xlabel("x [m] (moving frame, > 0 ahead of the load)")
        ax.set_ylabel("|u_z(x, 0)| of the soil [m per N]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"Seed paper fig. 6: rail bending stiffness, f = 64 Hz, track on K = 1e-9 soil "
                 f"(c_R = {c_r:.1f} m/s, tolerance {C.NUMERICS['tolerance']:g})", fontsize=10)
    fig.tight_layout()
    fig.savefig(out / "fig6.png", dpi=110)
    plt.close(fig)
    print(f"fig6: wrote {out / 'fig6'}.png/.csv/.json")
    for s in summary:
        pk = ", ".join(f"{q['x']:.2f}" for q in s["peaks"]) or "-"
        print(f"  M_R = {s['M_R']:g}, EI x {s['EI_factor']:<4g} u_max = {s['u_max']:.4e} m at "
              f"x = {s['x_at_max']:.2f} m; peaks at x = {pk}")


if __name__ == "__main__":
    main()
