"""``dispersion``, ``critical-speed``, ``study``: what practitioners reach for first.

Also the option type ``frequencies_option`` (F1,... or START:STOP:N) and the soil-surface map
of ``response --map``, shared with the solver and table commands.
"""

from __future__ import annotations

import os

from .common import (
    UsageError,
    add_case_options,
    check_output_file,
    dumps,
    fmt,
    key_values,
    load_case_with_overrides,
    number_list,
    progress,
    real,
    speeds_option,
    text_table,
    workers_option,
)


def frequencies_option(text: str) -> list[float]:
    """F1,F2,... or START:STOP:N [Hz]."""
    if ":" in text:
        return speeds_option(text)
    return number_list(text)


def check_output(path: str, option: str) -> None:
    """Refuse an output path before any work starts (the one rule: common.check_output_file)."""
    check_output_file(path, option)


def surface_map(case, path: str) -> str:
    """Write the map of u_z(x, y) of the soil surface (2-D FFT of the case) to ``path``."""
    from .. import transforms as T
    from ..plots import plot_map
    from ..response import fft2_response

    tol = float(case.numerics.get("tolerance", T.DEFAULT_TOLERANCE))
    n, kmax = T.auto_fft2_grid(case.ground, case.load, tol)
    if "nk" in case.numerics:
        n = int(case.numerics["nk"])
    if "kmax" in case.numerics:
        kmax = float(case.numerics["kmax"])
    two = case.track is not None and case.track.rails == 2
    if two and case.load_rails != "both":
        raise UsageError(f"--map takes a two-rail track's load on both rails only (load.rails = "
                         f"{case.load_rails!r}): the map is the 2-D FFT's")
    gx, gy, u2, _ = fft2_response(case.ground, case.load, n, kmax, track=case.track, tolerance=tol)
    window = T.default_window(case.ground, case.load)
    ix = abs(gx) <= window
    iy = abs(gy) <= window
    return plot_map(path, gx[ix], gy[iy], u2[ix][:, iy],
                    title=f"u_z(x, y), c = {case.load.speed:g} m/s, f = {case.load.frequency:g} Hz")


def check_plot_paths(args) -> None:
    if getattr(args, "plot", None) and hasattr(args, "x") and args.x is None:
        raise UsageError("--plot needs --x (the profile's points)")
    for opt in ("plot", "map"):
        if getattr(args, opt, None):
            check_output(getattr(args, opt), f"--{opt}")


def receptance_plot(args, table, omega, out) -> None:
    """--plot of ``receptance``: rail, sleeper, ballast (from ``out``) and the soil at the
    table's offsets, magnitude and phase against frequency."""
    from ..plots import plot_receptance
    from ..receptance import moving_receptance

    curves = {q: [complex(*v) for v in out[q]] for q in out
              if q.startswith(("rail", "sleeper", "ballast"))}
    for j, y in enumerate(table.envelope.offsets):
        h = moving_receptance(table, args.speed, omega, args.offset, j)
        if table.track.rails == 2:   # a force on the left rail: (heave +- roll)/2 at y = +-offset
            r = moving_receptance(table, args.speed, omega, args.offset, table.soil_row(j, roll=True))
            curves[f"soil, y = {y:g} m (loaded side)"] = 0.5 * (h + r)
            curves[f"soil, y = {-y:g} m"] = 0.5 * (h - r)
        else:
            curves[f"soil, y = {y:g} m"] = h
    plot_receptance(args.plot, out["frequency"], curves,
                    title=f"moving receptance, c = {args.speed:g} m/s, d = {args.offset:g} m")


def response_plots(args, case, res) -> None:
    """--plot (the --x profile) and --map (the soil-surface map) of ``response``."""
    if args.plot:
        from ..plots import plot_profile
        lines = {"u_z (soil)": res.u_z}
        if res.sides is not None:
            lines.update(res.sides)
        elif case.track is not None:
            lines.update({k: getattr(res, k) for k in ("rail", "sleeper", "ballast")})
        plot_profile(args.plot, res.x, lines, title=f"c = {res.speed:g} m/s, f = {res.frequency:g} Hz")
    if args.map:
        surface_map(case, args.map)



# --- dispersion -------------------------------------------------------------------------------

def cmd_dispersion(args) -> str:
    case = load_case_with_overrides(args)
    freqs = list(args.frequencies)
    if any(f <= 0 for f in freqs):
        raise UsageError(f"--frequencies must be > 0 [Hz], got {freqs}")
    if args.plot:
        check_output(args.plot, "--plot")
    if args.track and case.track is None:
        raise UsageError(f"--track: case '{case.source}' has no [track]")
    from ..ground.dispersion import ground_dispersion
    from ..track import track_dispersion

    out = {"case": case.source, "frequency": freqs}
    track_c = None
    if case.ground.layers or case.ground.base.model != "rigid":
        d = ground_dispersion(case.ground, freqs, modes=args.modes)
        out["phase_velocity"] = [[real(v) for v in row] for row in d.phase_velocity]
    else:
        out["phase_velocity"] = [[None] * args.modes for _ in freqs]
    if args.track:
        track_c = track_dispersion(case.track, freqs).phase_velocity[:, 0]
        out["track_phase_velocity"] = [real(v) for v in track_c]
    if args.plot:
        import numpy as np

        from ..plots import plot_dispersion
        pv = np.array([[np.nan if v is None else v for v in row] for row in out["phase_velocity"]])
        plot_dispersion(args.plot, freqs, pv, track_c, title=f"dispersion: {os.path.basename(case.source)}")
        out["plot"] = args.plot
    if args.json:
        return dumps(out)
    header = ["f [Hz]"] + [f"mode {m} [m/s]" for m in range(args.modes)] + (["track [m/s]"] if args.track else [])
    rows = []
    for i, f in enumerate(freqs):
        row = [f"{f:g}"] + [fmt(v, "10.2f") for v in out["phase_velocity"][i]]
        if args.track:
            row.append(fmt(out["track_phase_velocity"][i], "10.2f"))
        rows.append(row)
    return text_table(header, rows)


# --- critical speed ---------------------------------------------------------------------------

def cmd_critical_speed(args) -> str:
    case = load_case_with_overrides(args)
    if case.track is None:
        raise UsageError(f"case '{case.source}' has no [track]: the critical speed is of a track")
    if args.plot:
        check_output(args.plot, "--plot")
    from ..critical_speed import critical_speed

    out, inter, peak = critical_speed(case, workers=args.workers, progress=progress("critical-speed: speeds"))
    out = {"case": case.source, **out}
    if args.plot:
        from ..plots import plot_critical_speed
        plot_critical_speed(args.plot, inter, peak, title=os.path.basename(case.source))
        out["plot"] = args.plot
    if args.json:
        return dumps(out)
    di, mp = out["dispersion_intersection"], out["moving_load_peak"]
    pairs = [("case", str(case.source)),
             ("dispersion intersection", "none (the curves do not cross)" if di["speed"] is None else
              f"{di['speed']:.2f} m/s at {di['frequency']:.2f} Hz"),
             ("moving-load peak", f"{mp['speed']:.2f} m/s, rail deflection x{mp['amplification']:.4g} "
                                  f"of the static {out['rail_static']:.4e} m")]
    return key_values(pairs)


# --- study ------------------------------------------------------------------------------------

def cmd_study(args) -> str:
    from ..study import StudyError, load_study, run_study

    try:
        study = load_study(args.study)
    except StudyError as exc:
        raise UsageError(str(exc)) from None
    check_output(args.output, "-o")
    if args.scheduler is not None and args.workers is not None:
        raise UsageError("--workers applies to local runs; a --scheduler cluster has its own workers")
    try:
        summary = run_study(study, args.output, scheduler=args.scheduler, workers=args.workers,
                            log=_stderr)
    except StudyError as exc:
        raise UsageError(str(exc)) from None
    if args.json:
        return dumps(summary)
    return key_values([(k, str(v)) for k, v in summary.items()])


def _stderr(message: str) -> None:
    import sys

    print(message, file=sys.stderr, flush=True)


def add_parsers(sub) -> None:
    """Add this module's subcommands to the subparsers ``sub``."""
    p = sub.add_parser("dispersion", help="phase velocities of the ground's surface-wave modes",
                       description="Phase velocity of the surface-wave modes of the ground (mode 0 the "
                                   "fundamental Rayleigh mode) at each frequency; with --track also the "
                                   "free wave of the track on rigid ground. Undamped elastic grounds: the "
                                   "real roots; damped and Biot grounds: the peaks of |G| on real kr "
                                   "(see poro_model.ground.dispersion).")
    add_case_options(p, frequency=False)
    p.add_argument("--frequencies", type=frequencies_option, required=True, metavar="F1,...|START:STOP:N",
                   help="frequencies [Hz], > 0")
    p.add_argument("--modes", type=workers_option, default=1, metavar="N", help="modes to report (default 1)")
    p.add_argument("--track", action="store_true", help="also the track's dispersion on rigid ground")
    p.add_argument("--plot", metavar="PNG", help="write the curves to this PNG")
    p.set_defaults(func=cmd_dispersion)

    p = sub.add_parser("critical-speed", help="critical speed of the track on the ground",
                       description="Critical speed by the intersection of the track's (rigid ground) and "
                                   "the ground's fundamental dispersion curves, and by the coupled model: "
                                   "the speed of the peak rail deflection under a constant moving load.")
    add_case_options(p, frequency=False)
    p.add_argument("--workers", type=workers_option, default=None, metavar="N",
                   help="processes for the speed scan (default: all cores)")
    p.add_argument("--plot", metavar="PNG", help="write both curves to this PNG")
    p.set_defaults(func=cmd_critical_speed)

    p = sub.add_parser("study", help="a parameter study over a grid of case values",
                       description="Run one command at every point of the [grid] of a study file and "
                                   "write one CSV row per point (README 'Studies').")
    p.add_argument("study", metavar="STUDY", help="study file (TOML)")
    p.add_argument("-o", "--output", required=True, metavar="CSV", help="results file (resumed if it exists)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="Dask distributed scheduler (e.g. tcp://host:8786)")
    p.add_argument("--workers", type=workers_option, default=None, metavar="N",
                   help="local processes (default: all cores)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=cmd_study)


