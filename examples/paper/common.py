"""Shared helpers of the seed-paper figure scripts (examples/paper/).

What is here: loading the example cases and deriving the paper's variants from them (porosity,
frequency, loss factor, rail stiffness); evaluating u_max(c) for many curves at once on all
cores, with a memo so that a curve two figures share is computed once per process; building
the speed grids (a fixed base grid in c/v_S, refined by bisection around every peak and minimum
that the peak finder reports); the peak finder itself (scipy.signal.find_peaks on the
normalised curve); and the CSV / JSON / PNG writers.

Numerics used by every script: the package's adaptive line path (method 'line') with
``tolerance = 1e-3``, i.e. u_max converged to about 0.1 % (poro_model.transforms).

Why not poro_model.response.sweep: a sweep recomputes c = 0 on every call and parallelises
within one curve; here the speeds of all the curves of a figure (and of every refinement
pass) go to one process pool, and c = 0 is computed once per curve.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent.parent
if str(REPO) not in sys.path:  # run from a checkout without installing the package
    sys.path.insert(0, str(REPO))

from poro_model.case import load_case  # noqa: E402
from poro_model.ground.waves import media_waves  # noqa: E402
from poro_model.parallel import ordered  # noqa: E402
from poro_model.parallel import parallel_map as pool_map  # noqa: E402
from poro_model.response import moving_load_response  # noqa: E402

CASES = REPO / "examples" / "cases"
DEFAULT_OUT = HERE / "output"

#: numerics of every figure run: u_max converged to ~0.1 %
NUMERICS = {"tolerance": 1e-3}
#: loss factor given to the paper's undamped viscoelastic soils (near c_R at 64 Hz their curves
#: need the convergence check's tighter solves; see README.md)
VISCOELASTIC_LOSS = 1e-3
#: a peak or minimum must stand out of the normalised curve by this much (1 % of u_max(0))
PROMINENCE = 0.01

#: base speed grid in c/v_S: coarse far from the shear speed, denser around c_R/v_S ~ 0.9-1
BASE_RATIOS = (0.0, 0.2, 0.4, 0.6, 0.7, 0.8, 0.85, 0.9, 0.925, 0.95, 0.975, 1.0, 1.05, 1.1,
               1.2, 1.4, 1.6, 1.8, 2.0)
#: bisection passes around each extremum (each halves the local spacing)
REFINE_LEVELS = 2
QUICK_RATIOS = (0.0, 0.6, 0.95, 1.3, 1.8)


# ----------------------------------------------------------------------------------------
# cases and variants
# ----------------------------------------------------------------------------------------
def case(name: str):
    """The example case examples/cases/NAME.toml as a poro_model Case."""
    return load_case(CASES / f"{name}.toml")


def with_top_medium(ground, **changes):
    """The ground with its top layer's medium changed (dataclasses.replace keywords)."""
    top = ground.layers[0]
    return replace(ground, layers=(replace(top, medium=replace(top.medium, **changes)),)
                   + tuple(ground.layers[1:]))


def top_medium(ground):
    return ground.layers[0].medium


def shear_speed(ground) -> float:
    """v_S = sqrt(mu / rho) of the top layer [m/s] (the paper's normalising speed)."""
    return float(top_medium(ground).shear_speed)


def rayleigh_speed(ground, frequency: float) -> float:
    """Rayleigh speed of the top layer's medium at the frequency (poro_model.ground.waves) [m/s]."""
    return float(media_waves(ground, frequency)[0]["rayleigh"]["speed"])


# ----------------------------------------------------------------------------------------
# parallel evaluation with a memo
# ----------------------------------------------------------------------------------------
_MEMO: dict = {}


def _key(ground, load, track, c):
    return (repr(ground), repr(replace(load, speed=float(c))), repr(track), repr(NUMERICS))


def _u_max_job(args):
    ground, load, track, c = args
    res = moving_load_response(ground, replace(load, speed=float(c)), numerics=NUMERICS,
                               track=track)
    return res.u_max


def _line_job(args):
    ground, load, track, c, x = args
    res = moving_load_response(ground, replace(load, speed=float(c)), numerics=NUMERICS,
                               track=track, x=x)
    return np.asarray(res.u_z)


def cpu_seconds() -> float:
    """CPU time [s] of this process and of its finished (reaped) children."""
    import resource

    return sum(r.ru_utime + r.ru_stime for r in (resource.getrusage(resource.RUSAGE_SELF),
                                                 resource.getrusage(resource.RUSAGE_CHILDREN)))


def parallel_map(func, jobs):
    """[func(job) for job in jobs] on all cores (in this process on a single core)."""
    return ordered(pool_map(func, jobs), len(jobs))


def evaluate(jobs):
    """u_max [m] for each (ground, load, track, c); memoised, the new ones on all cores.

    The jobs are sent fastest-last (descending speed: the high speeds cost the most), so the
    two cores finish together.
    """
    todo = {}
    for g, ld, tr, c in jobs:
        k = _key(g, ld, tr, c)
        if k not in _MEMO and k not in todo:
            todo[k] = (g, ld, tr, float(c))
    items = sorted(todo.items(), key=lambda kv: -kv[1][3])
    for (k, _), u in zip(items, parallel_map(_u_max_job, [v for _, v in items])):
        _MEMO[k] = u
    return [_MEMO[_key(g, ld, tr, c)] for g, ld, tr, c in jobs]


# ----------------------------------------------------------------------------------------
# curves u_max(c) with refinement around the extrema
# ----------------------------------------------------------------------------------------
@dataclass
class Curve:
    """One curve u_max(c) of a figure panel.

    label: legend text; panel: panel key (e.g. 'a'); ground, load, track: the model; v_s: the
    normalising shear speed [m/s]; c_r: the Rayleigh speed of the top medium at the load
    frequency [m/s] (poro_model.ground.waves); info: extra JSON-ready parameters.
    """

    label: str
    panel: str
    ground: object
    load: object
    track: object = None
    v_s: float = 0.0
    c_r: float = 0.0
    info: dict = field(default_factory=dict)
    speeds: np.ndarray = field(default_factory=lambda: np.zeros(0))
    u_max: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self):
        if not self.v_s:
            self.v_s = shear_speed(self.ground)
        if not self.c_r:
            self.c_r = rayleigh_speed(self.ground, self.load.frequency)

    @property
    def u0(self) -> float:
        return float(self.u_max[self.speeds == 0.0][0])

    @property
    def u_norm(self) -> np.ndarray:
        return self.u_max / self.u0

    @property
    def ratio(self) -> np.ndarray:
        return self.speeds / self.v_s

    def jobs(self, speeds):
        return [(self.ground, self.load, self.track, c) for c in speeds]


def find_extrema(speeds, values, prominence=PROMINENCE):
    """Indices of the interior peaks and minima of values(speeds) (scipy.signal.find_peaks).

    Peaks and minima must stand out by ``prominence`` (in the units of ``values``, here the
    normalised u_max). Returns (peaks, minima) as index arrays into the sorted arrays.
    """
    from scipy.signal import find_peaks

    v = np.asarray(values, float)
    pk, _ = find_peaks(v, prominence=prominence)
    mn, _ = find_peaks(-v, prominence=prominence)
    return pk, mn


def _bisection_points(speeds, idx):
    """Midpoints on either side of the points idx of the sorted speeds."""
    new = set()
    for i in idx:
        if i > 0:
            new.add(0.5 * (speeds[i - 1] + speeds[i]))
        if i < len(speeds) - 1:
            new.add(0.5 * (speeds[i] + speeds[i + 1]))
    return sorted(new)


def compute_curves(curves, ratios=BASE_RATIOS, refine=REFINE_LEVELS, log=print, tag=""):
    """Fill curve.speeds and curve.u_max: the base grid ratios * v_S (and c = 0), then
    ``refine`` bisection passes around each extremum the peak finder reports. All the curves'
    speeds of a pass are evaluated together on all cores."""
    pts = {id(cv): sorted({0.0} | {float(r) * cv.v_s for r in ratios}) for cv in curves}
    for level in range(refine + 1):
        t0 = time.perf_counter()
        jobs, owners = [], []
        for cv in curves:
            new = [c for c in pts[id(cv)] if c not in set(cv.speeds.tolist())]
            jobs += cv.jobs(new)
            owners += [(cv, c) for c in new]
        fresh = len({_key(*j) for j in jobs} - set(_MEMO))
        vals = evaluate(jobs)
        for cv in curves:
            got = {c: u for (o, c), u in zip(owners, vals) if o is cv}
            s = np.array(sorted(set(cv.speeds.tolist()) | set(got)))
            old = dict(zip(cv.speeds.tolist(), cv.u_max.tolist()))
            old.update(got)
            cv.speeds, cv.u_max = s, np.array([old[c] for c in s])
        log(f"{tag}pass {level}: {len(jobs)} speeds over {len(curves)} curves ({fresh} computed, "
            f"the others shared with an earlier figure) in {time.perf_counter() - t0:.1f} s")
        if level == refine:
            break
        for cv in curves:
            pk, mn = find_extrema(cv.speeds, cv.u_norm)
            pts[id(cv)] = _bisection_points(cv.speeds, np.concatenate([pk, mn]))
    return curves


def extrema_summary(cv: Curve, prominence=PROMINENCE):
    """JSON-ready peaks and minima of a computed curve: speed [m/s], c/v_S, c/c_R, u/u0,
    and the grid resolution (half the spacing to the neighbouring speeds) [m/s]."""
    pk, mn = find_extrema(cv.speeds, cv.u_norm, prominence)

    def row(i):
        s = cv.speeds
        lo = s[i] - s[i - 1] if i > 0 else s[i + 1] - s[i]
        hi = s[i + 1] - s[i] if i < len(s) - 1 else lo
        return {"speed": round(float(s[i]), 3), "c_over_vS": round(float(s[i] / cv.v_s), 4),
                "c_over_cR": round(float(s[i] / cv.c_r), 4),
                "u_normalized": round(float(cv.u_norm[i]), 4),
                "resolution": round(0.5 * max(lo, hi), 3)}
    return [row(i) for i in pk], [row(i) for i in mn]


# ----------------------------------------------------------------------------------------
# output
# ----------------------------------------------------------------------------------------
def write_curves_csv(path: Path, curves):
    """Long-format CSV: one row per (curve, speed)."""
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["panel", "curve", "frequency_Hz", "v_S_m_s", "speed_m_s", "c_over_vS",
                    "u_max_m", "u_max_normalized"])
        for cv in curves:
            for c, u, un in zip(cv.speeds, cv.u_max, cv.u_norm):
                w.writerow([cv.panel, cv.label, f"{cv.load.frequency:g}", f"{cv.v_s:.4f}",
                            f"{c:.4f}", f"{c / cv.v_s:.5f}", f"{u:.6e}", f"{un:.6f}"])


def curves_summary(curves):
    out = []
    for cv in curves:
        peaks, minima = extrema_summary(cv)
        out.append({"panel": cv.panel, "curve": cv.label, "frequency": cv.load.frequency,
                    "v_S": round(cv.v_s, 3), "c_R": round(cv.c_r, 3),
                    "u_max_at_zero_speed": float(f"{cv.u0:.5e}"),
                    "n_speeds": int(cv.speeds.size), "peaks": peaks, "minima": minima,
                    **cv.info})
    return out


def write_json(path: Path, obj):
    with open(path, "w") as fh:
        json.dump(obj, fh, indent=1)
        fh.write("\n")


def print_summary(curves, out=sys.stdout):
    """The printed table: u_max(c = 0), then the peaks and minima of each curve."""
    for s in curves_summary(curves):
        pk = ", ".join(f"{p['c_over_vS']:.3f} ({p['speed']:.1f} m/s, {p['u_normalized']:.3f})"
                       for p in s["peaks"]) or "-"
        mn = ", ".join(f"{p['c_over_vS']:.3f} ({p['speed']:.1f} m/s, {p['u_normalized']:.3f})"
                       for p in s["minima"]) or "-"
        print(f"  ({s['panel']}) {s['curve']:<28s} u_max(c=0) = {s['u_max_at_zero_speed']:.4e} m"
              f"  peaks c/v_S: {pk}  minima c/v_S: {mn}", file=out)


def plot_curves(path: Path, curves, panel_titles: dict, title: str):
    """One PNG, one subplot per panel, u_max/u_max(0) against c/v_S; markers at the extrema."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [p for p in panel_titles if any(cv.panel == p for cv in curves)]
    fig, axes = plt.subplots(1, len(panels), figsize=(6.2 * len(panels), 4.6), squeeze=False)
    for ax, p in zip(axes[0], panels):
        mine = [cv for cv in curves if cv.panel == p]
        for i, cv in enumerate(mine):
            line, = ax.plot(cv.ratio, cv.u_norm, "-", lw=1.4, marker=".", ms=3,
                            label=cv.label, zorder=3 + i)
            pk, mn = find_extrema(cv.speeds, cv.u_norm)
            ax.plot(cv.ratio[pk], cv.u_norm[pk], "^", color=line.get_color(), ms=6, mfc="none")
            ax.plot(cv.ratio[mn], cv.u_norm[mn], "v", color=line.get_color(), ms=6, mfc="none")
        cr = sorted({round(cv.c_r / cv.v_s, 3) for cv in mine})
        for r in cr:
            ax.axvline(r, color="0.6", ls=":", lw=1)
        ax.set_title(panel_titles[p] + f"   (dotted: c_R/v_S = {', '.join(map(str, cr))})",
                     fontsize=9)
        ax.set_xlabel("c / v_S")
        ax.set_ylabel("u_max(c) / u_max(c = 0)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ----------------------------------------------------------------------------------------
# command line
# ----------------------------------------------------------------------------------------
def parser(description: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=description)
    p.add_argument("--quick", action="store_true",
                   help=f"coarse speed grid c/v_S = {QUICK_RATIOS}, no refinement (tests)")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT,
                   help="output directory (default examples/paper/output/)")
    p.add_argument("--ratios", type=lambda s: tuple(float(v) for v in s.split(",")),
                   help="base speed grid as comma-separated c/v_S values (overrides --quick)")
    p.add_argument("--refine", type=int, default=None,
                   help=f"bisection passes around the extrema (default {REFINE_LEVELS}, "
                        "0 with --quick)")
    return p


def grid_options(args):
    """(ratios, refine) from the parsed options."""
    ratios = args.ratios or (QUICK_RATIOS if args.quick else BASE_RATIOS)
    refine = args.refine if args.refine is not None else (0 if args.quick or args.ratios
                                                          else REFINE_LEVELS)
    return ratios, refine


def finish(out: Path, stem: str, curves, panel_titles, title, t0, extra=None):
    """Write STEM.csv, STEM.json and STEM.png for a set of curves and print the summary."""
    out.mkdir(parents=True, exist_ok=True)
    write_curves_csv(out / f"{stem}.csv", curves)
    summary = {"figure": stem, "numerics": NUMERICS, "method": "line",
               "seconds": round(time.perf_counter() - t0, 1), "curves": curves_summary(curves)}
    if extra:
        summary.update(extra)
    write_json(out / f"{stem}.json", summary)
    plot_curves(out / f"{stem}.png", curves, panel_titles, title)
    print(f"{stem}: wrote {out / stem}.png/.csv/.json")
    print_summary(curves)
