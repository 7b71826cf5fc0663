"""Shared helpers of the seed-paper figure scripts (examples/paper/).

What is here: loading the example cases and deriving the paper's variants from them (porosity,
frequency, loss factor, rail stiffness); the jobs (u_max(c) or a line, each with the line path's
accuracy record: G evaluations, the convergence check's tolerance_used / error_estimate,
ResolutionWarnings); running the curves of all figures at once on one scheduler
(schedule.py: dearest jobs first, each curve's next refinement pass queued as soon as its
previous one is done, a memo so that a curve two figures share is computed once per process);
the speed grids (a fixed base grid in c/v_S, refined by bisection around every peak and
minimum that the peak finder reports); the peak finder itself (scipy.signal.find_peaks on the
normalised curve); and the CSV / JSON / PNG writers.

Numerics used by every script: the package's adaptive line path (method 'line') with
``tolerance = 1e-3``, i.e. u_max converged to about 0.1 % (poro_model.transforms).

Why not poro_model.response.sweep: a sweep recomputes c = 0 on every call and parallelises
within one curve; here the speeds of all the curves of all the figures (and their refinement
passes) go to one process pool, and c = 0 is computed once per curve.
"""

from __future__ import annotations

import argparse
import csv
import functools
import json
import sys
import time
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent.parent
if str(REPO) not in sys.path:  # run from a checkout without installing the package
    sys.path.insert(0, str(REPO))
if str(HERE) not in sys.path:  # schedule.py beside this file, however common is imported
    sys.path.insert(0, str(HERE))

from poro_model.case import load_case  # noqa: E402
from poro_model.ground.waves import media_waves  # noqa: E402
from poro_model.response import moving_load_response  # noqa: E402
from poro_model.transforms import ResolutionWarning, near_real_pole  # noqa: E402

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
# the jobs: one u_max(c) or one line, with the accuracy record of the line path
# ----------------------------------------------------------------------------------------
_MEMO: dict = {}


def _key(ground, load, track, c):
    return (repr(ground), repr(replace(load, speed=float(c))), repr(track), repr(NUMERICS))


def _accuracy(grid: dict, caught) -> dict:
    """The record of one solve: G evaluations, whether the convergence check ran
    (transforms._checked), the tolerance it ended at and its error estimate (None without a
    check), and the ResolutionWarnings raised (their messages)."""
    checked = "check" in grid
    return {"evaluations": int(grid.get("evaluations", 0)), "checked": checked,
            "tolerance_used": float(grid["tolerance_used"]) if checked else None,
            "error_estimate": float(grid["error_estimate"]) if checked else None,
            "check": [[float(t), float(u)] for t, u in grid["check"]] if checked else None,
            "resolution_warnings": [str(w.message) for w in caught
                                    if issubclass(w.category, ResolutionWarning)]}


def _solve(ground, load, track, c, x=None):
    """moving_load_response at speed c, its ResolutionWarnings caught (others re-issued)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = moving_load_response(ground, replace(load, speed=float(c)), numerics=NUMERICS,
                                   track=track, x=x)
    for w in caught:
        if not issubclass(w.category, ResolutionWarning):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return res, _accuracy(res.grid, caught)


def _u_max_job(args):
    """Worker: {'u_max' [m], and the accuracy record (:func:`_accuracy`)} at one speed."""
    res, acc = _solve(*args)
    return {"u_max": float(res.u_max), **acc}


def _line_job(args):
    """Worker: {'u_z' (complex [m] at the given x), and the accuracy record}."""
    ground, load, track, c, x = args
    res, acc = _solve(ground, load, track, c, x)
    return {"u_z": np.asarray(res.u_z), **acc}


def cpu_seconds() -> float:
    """CPU time [s] of this process and of its finished (reaped) children."""
    import resource

    return sum(r.ru_utime + r.ru_stime for r in (resource.getrusage(resource.RUSAGE_SELF),
                                                 resource.getrusage(resource.RUSAGE_CHILDREN)))


#: cost model of one u_max job, in units of an unchecked point at c = 0 (see README.md,
#: scheduling): the convergence check solves at least twice, at 1e-3 and 1e-4, and the
#: tighter solve costs several times the first
CHECKED_COST = 12.0


def job_cost(ground, load, track, c, v_s) -> float:
    """Estimated relative cost of u_max at speed c [m/s]: grows with c / v_S (the moving
    load's kx range widens), CHECKED_COST times more where the convergence check runs
    (poro_model.transforms.near_real_pole)."""
    return (1.0 + c / v_s) * (CHECKED_COST if _checked_prior(ground, load, float(c)) else 1.0)


@functools.lru_cache(maxsize=4096)
def _checked_prior(ground, load, c) -> bool:
    """near_real_pole at speed c, once per (ground, load, c): its singular-point scan (~0.1 s)
    runs in the main process before the jobs are queued, and a curve asks twice (its first
    pass's costs, and the work that pass unlocks)."""
    return near_real_pole(ground, replace(load, speed=c))


# ----------------------------------------------------------------------------------------
# curves u_max(c) with refinement around the extrema
# ----------------------------------------------------------------------------------------
@dataclass
class Curve:
    """One curve u_max(c) of a figure panel.

    label: legend text; panel: panel key (e.g. 'a'); ground, load, track: the model; v_s: the
    normalising shear speed [m/s]; c_r: the Rayleigh speed of the top medium at the load
    frequency [m/s] (poro_model.ground.waves); info: extra JSON-ready parameters. Filled by
    the run: speeds [m/s], u_max [m], records (speed -> the job's accuracy record and cpu_s),
    passes (one dict per refinement pass: level, speeds, computed, cpu_s, done_s).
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
    records: dict = field(default_factory=dict)
    passes: list = field(default_factory=list)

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

    @property
    def name(self) -> str:
        """The curve in a log line: label, panel, frequency, and the case or permeability
        (figures 2 and 3 share labels)."""
        what = self.info.get("case") or (f"K = {self.info['permeability']:g}"
                                         if "permeability" in self.info else "")
        return f"{self.label} ({self.panel}, {self.load.frequency:g} Hz{', ' + what if what else ''})"

    def point_records(self) -> list:
        """The accuracy record of each speed, in the order of ``speeds``."""
        return [self.records[c] for c in self.speeds.tolist()]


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


class _CurveRun:
    """Drives one curve through its passes on a Scheduler: queues a pass's speeds, and when
    the last of them is back merges them into the curve, finds the extrema and queues the next
    pass (so one curve's refinement never waits for another curve)."""

    def __init__(self, sched, cv: Curve, ratios, refine, log, tag):
        self.sched, self.cv, self.refine, self.log, self.tag = sched, cv, refine, log, tag
        self.level = 0
        self.base = sorted({0.0} | {float(r) * cv.v_s for r in ratios})
        # the work a pass unlocks: each later pass costs about the curve's dearest point
        self.unlock = max(job_cost(*j, cv.v_s) for j in cv.jobs(self.base))
        self._queue(self.base)

    def _queue(self, speeds):
        cv = self.cv
        self.pending = {c: None for c in speeds}
        self.fresh = 0
        tail = (self.refine - self.level) * self.unlock
        for job in cv.jobs(speeds):
            key = _key(*job)
            self.fresh += not self.sched.known(key)
            self.sched.submit(key, _u_max_job, job, job_cost(*job, cv.v_s) + tail,
                              then=lambda r, c=job[3]: self._got(c, r))

    def _got(self, c, rec):
        if rec["resolution_warnings"]:
            self.log(f"{self.tag}ResolutionWarning: {self.cv.name} at "
                     f"c = {c:.3f} m/s: {rec['resolution_warnings'][0]}")
        self.pending[c] = rec
        if any(v is None for v in self.pending.values()):
            return
        self._merge()
        if self.level == self.refine:
            return
        pk, mn = find_extrema(self.cv.speeds, self.cv.u_norm)
        new = [c for c in _bisection_points(self.cv.speeds, np.concatenate([pk, mn]))
               if c not in self.cv.records]
        if new:
            self.level += 1
            self._queue(new)

    def _merge(self):
        cv, sched = self.cv, self.sched
        for c, rec in self.pending.items():
            cv.records[c] = {**rec, "pass": self.level}
        s = sorted(cv.records)
        cv.speeds = np.array(s)
        cv.u_max = np.array([cv.records[c]["u_max"] for c in s])
        done = time.monotonic() - sched.t_start
        p = {"level": self.level, "speeds": len(self.pending), "computed": self.fresh,
             "checked": sum(r["checked"] for r in self.pending.values()),
             "cpu_s": round(sum(cv.records[c]["cpu_s"] for c in self.pending), 2),
             "max_cpu_s": round(max(cv.records[c]["cpu_s"] for c in self.pending), 2),
             "done_s": round(done, 1)}
        cv.passes.append(p)
        self.log(f"{self.tag}{cv.name} pass {self.level}: {p['speeds']} speeds "
                 f"({p['computed']} computed, {p['checked']} checked), {p['cpu_s']:.1f} CPU-s "
                 f"(dearest {p['max_cpu_s']:.1f}), done at {done:.1f} s")


@dataclass
class FigureRun:
    """The work of one figure script: its curves (on the grid ``ratios`` with ``refine``
    passes) and line jobs (args of :func:`_line_job`, cost estimates), and ``write(run)``, the
    script's output step, called when all of it is done. Filled by the run: lines (the line
    jobs' results), done_s (when its last job finished, s from the start)."""

    name: str
    curves: list = field(default_factory=list)
    ratios: tuple = BASE_RATIOS
    refine: int = REFINE_LEVELS
    line_jobs: list = field(default_factory=list)
    line_costs: list = field(default_factory=list)
    write: object = None
    tag: str = ""
    lines: list = field(default_factory=list)
    done_s: float = 0.0


def run_figures(runs, log=print, workers=None):
    """Compute every curve and line of the figure runs together on one Scheduler (memo
    _MEMO), then call each run's write. Returns the Scheduler (its stats() and records)."""
    from schedule import Scheduler

    sched = Scheduler(workers, memo=_MEMO)
    sched.t_start = time.monotonic()
    for run in runs:
        for cv in run.curves:
            _CurveRun(sched, cv, run.ratios, run.refine, log, run.tag)
        run.lines = [None] * len(run.line_jobs)
        for i, (job, cost) in enumerate(zip(run.line_jobs, run.line_costs)):
            g, ld, tr, c, x = job
            key = ("line",) + _key(g, ld, tr, c) + (repr(np.asarray(x).tolist()),)
            sched.submit(key, _line_job, job, cost,
                         then=lambda r, i=i, run=run: run.lines.__setitem__(i, r))
    sched.run()
    for run in runs:
        ends = [p["done_s"] for cv in run.curves for p in cv.passes]
        line_keys = {("line",) + _key(*j[:4]) + (repr(np.asarray(j[4]).tolist()),)
                     for j in run.line_jobs}
        ends += [r["end"] - sched.t_start for r in sched.records if r["key"] in line_keys]
        run.done_s = round(max(ends, default=0.0), 1)
        if run.write is not None:
            run.write(run)
    log(f"scheduler: {sched.stats()}")
    return sched


def compute_curves(curves, ratios=BASE_RATIOS, refine=REFINE_LEVELS, log=print, tag=""):
    """Fill curve.speeds, .u_max, .records and .passes: the base grid ratios * v_S (and
    c = 0), then ``refine`` bisection passes around each extremum the peak finder reports,
    each curve's next pass queued as soon as its previous one is done (:func:`run_figures`)."""
    run_figures([FigureRun("curves", curves, ratios, refine, tag=tag)], log=log)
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
#: the per-point accuracy columns of the CSV and the "points" of the JSON (README.md)
ACCURACY_FIELDS = ("evaluations", "checked", "tolerance_used", "error_estimate", "resolution_warning",
                   "cpu_s", "pass")


def _fmt(v):
    """CSV text of an accuracy value: '' for None (no check ran), 0/1 for bools."""
    if v is None:
        return ""
    if isinstance(v, bool):
        return str(int(v))
    return f"{v:.3g}" if isinstance(v, float) else str(v)


def point_accuracy(rec: dict) -> dict:
    """The JSON-ready accuracy of one point (ACCURACY_FIELDS; None where no check ran)."""
    tol = rec["tolerance_used"]   # 1e-3 / 10**k: keep the decade, not the division's last bit
    return {"evaluations": rec["evaluations"], "checked": rec["checked"],
            "tolerance_used": None if tol is None else float(f"{tol:.3g}"),
            "error_estimate": None if rec["error_estimate"] is None
            else float(f"{rec['error_estimate']:.3g}"),
            "resolution_warning": bool(rec["resolution_warnings"]),
            "cpu_s": rec.get("cpu_s"), "pass": rec.get("pass")}


def write_curves_csv(path: Path, curves):
    """Long-format CSV: one row per (curve, speed), with the point's accuracy record."""
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["panel", "curve", "frequency_Hz", "v_S_m_s", "speed_m_s", "c_over_vS",
                    "u_max_m", "u_max_normalized", *ACCURACY_FIELDS])
        for cv in curves:
            for c, u, un, rec in zip(cv.speeds, cv.u_max, cv.u_norm, cv.point_records()):
                acc = point_accuracy(rec)
                w.writerow([cv.panel, cv.label, f"{cv.load.frequency:g}", f"{cv.v_s:.4f}",
                            f"{c:.4f}", f"{c / cv.v_s:.5f}", f"{u:.6e}", f"{un:.6f}",
                            *(_fmt(acc[k]) for k in ACCURACY_FIELDS)])


def accuracy_totals(recs) -> dict:
    """G evaluations, checked points and ResolutionWarnings summed over accuracy records."""
    recs = list(recs)
    return {"points": len(recs), "evaluations": int(sum(r["evaluations"] for r in recs)),
            "checked_points": int(sum(r["checked"] for r in recs)),
            "resolution_warnings": int(sum(len(r["resolution_warnings"]) for r in recs)),
            "cpu_s": round(sum(r.get("cpu_s") or 0.0 for r in recs), 1)}


def curves_summary(curves):
    out = []
    for cv in curves:
        peaks, minima = extrema_summary(cv)
        recs = cv.point_records()
        out.append({"panel": cv.panel, "curve": cv.label, "frequency": cv.load.frequency,
                    "v_S": round(cv.v_s, 3), "c_R": round(cv.c_r, 3),
                    "u_max_at_zero_speed": float(f"{cv.u0:.5e}"),
                    "n_speeds": int(cv.speeds.size), "peaks": peaks, "minima": minima,
                    **cv.info, "accuracy": accuracy_totals(recs), "passes": cv.passes,
                    "points": [{"speed": round(float(c), 4), "u_max": float(f"{u:.6e}"),
                                **point_accuracy(r)}
                               for c, u, r in zip(cv.speeds, cv.u_max, recs)]})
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


def finish(out: Path, stem: str, curves, panel_titles, title, run, extra=None):
    """Write STEM.csv, STEM.json and STEM.png for a set of curves and print the summary
    (``run``: the FigureRun, for the time its last job finished)."""
    out.mkdir(parents=True, exist_ok=True)
    write_curves_csv(out / f"{stem}.csv", curves)
    summary = {"figure": stem, "numerics": NUMERICS, "method": "line",
               "seconds": run.done_s, "curves": curves_summary(curves)}
    summary["accuracy"] = accuracy_totals(r for cv in curves for r in cv.point_records())
    if extra:
        summary.update(extra)
    write_json(out / f"{stem}.json", summary)
    plot_curves(out / f"{stem}.png", curves, panel_titles, title)
    print(f"{stem}: wrote {out / stem}.png/.csv/.json")
    print_summary(curves)
