"""``response``, ``sweep``, ``waves``: the moving-load solver and the waves of the media."""

from __future__ import annotations

import math

from ..case import NUMERICS_METHODS
from .common import (
    UsageError,
    add_case_options,
    add_run_options,
    cplx,
    dumps,
    fmt,
    jsonable,
    key_values,
    load_case_with_overrides,
    method_of,
    nonnegative,
    number_list,
    progress,
    real,
    speeds_option,
    text_table,
    warn,
    workers_option,
)
from .practice import check_plot_paths, response_plots

_TRACK_MAXIMA = ("rail_max", "sleeper_max", "ballast_max")
_TRACK_LINES = ("rail", "sleeper", "ballast")



def _check_size(args, case, x=None, method=None) -> None:
    from ..case import check_solve_size

    if not args.allow_large:
        check_solve_size(case, method or method_of(args, case), x)


def cmd_response(args) -> str:
    case = load_case_with_overrides(args)
    _check_size(args, case, args.x)
    if getattr(args, "map", None):
        _check_size(args, case, method="fft2")     # the map is a 2-D FFT of the surface
    check_plot_paths(args)
    from ..response import moving_load_response

    two = case.track is not None and case.track.rails == 2
    if two and case.load_rails != "both" and method_of(args, case) == "fft2":
        raise UsageError(f"method 'fft2' takes a two-rail track's load on both rails only "
                         f"(load.rails = {case.load_rails!r}); use --method line")
    side = {"rails": case.load_rails} if two else {}   # the single-rail call is as it was
    res = moving_load_response(case.ground, case.load, method=method_of(args, case), x=args.x,
                               numerics=case.numerics, track=case.track, **side)
    out = {
        "case": case.source,
        "speed": real(res.speed),
        "frequency": real(res.frequency),
        "method": res.method,
        "u_max": real(res.u_max),
        "x_at_max": real(res.x_at_max),
        "u_origin": cplx(res.u_origin),
    }
    if case.track is not None:
        for key in _TRACK_MAXIMA:
            out[key] = real(getattr(res, key))
    if two:
        out["rails"] = case.load_rails
        for key in res.sides:
            out[key + "_max"] = real(res.side_max(key))
    if args.x is not None:
        line = {"x": [real(v) for v in res.x], "u_z": [cplx(v) for v in res.u_z]}
        if two:
            for key, v in res.sides.items():
                line[key] = [cplx(z) for z in v]
        elif case.track is not None:
            for key in _TRACK_LINES:
                line[key] = [cplx(v) for v in getattr(res, key)]
        out["line"] = line
    out["grid"] = jsonable(res.grid)
    out["warnings"] = []
    xs = [float(v) for v in res.x]
    if len(xs) > 2 and float(res.x_at_max) in (min(xs), max(xs)):
        warn(out, f"the maximum |u_z| is at x_at_max = {float(res.x_at_max):g} m, the edge of the evaluation "
                  f"window [{min(xs):g}, {max(xs):g}] m: the true maximum may lie outside it (u_max is a lower "
                  "bound); widen the window with --x or check the speed")
    response_plots(args, case, res)
    if args.json:
        return dumps(out)

    uo = complex(res.u_origin)
    pairs = [("case", str(case.source)),
             ("speed", f"{float(res.speed):g} m/s"),
             ("frequency", f"{float(res.frequency):g} Hz"),
             ("method", str(out["method"])),
             ("u_max", f"{float(res.u_max):.6e} m"),
             ("x_at_max", f"{float(res.x_at_max):.4g} m"),
             ("u_origin", f"{uo.real:.6e} {uo.imag:+.6e}i m  (|u| = {abs(uo):.6e} m)")]
    if two:
        pairs.append(("rails loaded", case.load_rails))
    for key in _TRACK_MAXIMA + tuple(f"{k}_max" for k in (res.sides or {})):
        if key in out:
            pairs.append((key, f"{out[key]:.6e} m"))
    text = key_values(pairs)
    if args.x is not None:
        header = ["x [m]", "Re u_z [m]", "Im u_z [m]", "|u_z| [m]"]
        columns = [("u_z", res.u_z)]
        if case.track is not None:
            columns += [(key, getattr(res, key)) for key in _TRACK_LINES]
            header = ["x [m]"] + [f"{h} {key} [m]" for key, _ in columns for h in ("Re", "Im", "|.|")]
        rows = []
        for i, x in enumerate(res.x):
            row = [f"{float(x):.4g}"]
            for _, values in columns:
                u = complex(values[i])
                row += [fmt(u.real), fmt(u.imag), fmt(abs(u))]
            rows.append(row)
        text += "\n\n" + text_table(header, rows)
    return text



def cmd_sweep(args) -> str:
    case = load_case_with_overrides(args)
    for c in (min(args.speeds), max(args.speeds)):
        _check_size(args, case.with_load(speed=c))
    from ..response import sweep

    speeds = list(args.speeds)
    check_plot_paths(args)
    res = sweep(case.ground, case.load, speeds, method=method_of(args, case), numerics=case.numerics,
                track=case.track, workers=args.workers, progress=progress("sweep: speeds", args),
                normalize=args.normalize,
                **({"rails": case.load_rails} if case.track is not None and case.track.rails == 2 else {}))
    u0 = float(res.u_max_at_zero_speed)
    uref = float(res.u_max_reference)
    u_max = [float(u) for u in res.u_max]
    norm = [u / uref if uref and math.isfinite(uref) else None for u in u_max]
    label = "c->0+" if res.normalize == "limit" and res.u_max_at_zero_speed_limit is not None else "c=0"
    out = {
        "case": case.source,
        "frequency": real(case.load.frequency),
        "method": res.method,
        "speed": [real(c) for c in speeds],
        "u_max": [real(u) for u in u_max],
        "u_max_normalized": [real(v) for v in norm],
        "normalized_by": label,
        "u_max_at_zero_speed": real(u0),
        "u_max_at_zero_speed_limit": (real(res.u_max_at_zero_speed_limit)
                                      if res.u_max_at_zero_speed_limit is not None else None),
        "note": res.note,
    }
    if args.plot:
        from ..plots import plot_sweep
        plot_sweep(args.plot, speeds, u_max, title=f"sweep: {case.source}, f = {case.load.frequency:g} Hz")
    if args.json:
        return dumps(out)
    pairs = [("case", str(case.source)),
             ("frequency", f"{case.load.frequency:g} Hz"),
             ("method", str(out["method"])),
             ("u_max(c=0)", f"{u0:.6e} m")]
    if res.u_max_at_zero_speed_limit is not None:
        pairs.append(("u_max(c->0+)", f"{res.u_max_at_zero_speed_limit:.6e} m"))
    if res.note:
        pairs.append(("note", res.note))
    head = key_values(pairs)
    rows = [[f"{c:g}", fmt(u), fmt(v, "10.4f")] for c, u, v in zip(speeds, u_max, norm)]
    return head + "\n\n" + text_table(["speed [m/s]", "u_max [m]", f"u_max/u_max({label})"], rows)



def _wave_cell(entry) -> tuple[str, str]:
    if not isinstance(entry, dict):
        return "-", "-"
    sp, at = entry.get("speed"), entry.get("attenuation")
    # + 0.0 turns a negative zero (an undamped medium) into 0
    return (f"{float(sp):.5g}" if sp is not None else "-",
            f"{float(at) + 0.0:.4g}" if at is not None else "-")



#: the Rayleigh speeds above are each medium's as a half-space; a layered ground's
#: critical speed is its slowest surface-wave (mode) phase speed instead
WAVES_LAYERED_NOTE = ("each Rayleigh speed is that medium's as a half-space; none of them is a "
                      "layered profile's critical speed (its slowest surface-wave phase speed): "
                      "see `poro-model dispersion CASE` and `poro-model critical-speed CASE`")


def cmd_waves(args) -> str:
    case = load_case_with_overrides(args)
    from ..ground.waves import media_waves

    media = media_waves(case.ground, case.load.frequency)
    out = {"case": case.source, "frequency": real(case.load.frequency), "media": jsonable(media)}
    if len(case.ground.layers) > 0:
        out["note"] = WAVES_LAYERED_NOTE
    if args.json:
        return dumps(out)
    n_layers = len(case.ground.layers)
    header = ["medium", "model", "wave", "speed [m/s]", "atten. [Np/m]"]
    rows = []
    for i, med in enumerate(media):
        name = f"layers[{i}]" if i < n_layers else "base"
        model = str(med.get("model", "?"))
        waves = [w for w in ("P", "P_fast", "P_slow", "S") if w in med]
        if "rayleigh" in med:
            waves.append("rayleigh")
        if not waves:
            rows.append([name, model, "-", "-", "-"])
        for j, w in enumerate(waves):
            sp, at = _wave_cell(med[w])
            # an elastic medium has one P wave (the JSON keeps the key P_fast of the interface)
            label = "P" if w == "P_fast" and "P_slow" not in med else w
            rows.append([name if j == 0 else "", model if j == 0 else "", label, sp, at])
    text = f"frequency  {case.load.frequency:g} Hz\n\n" + text_table(header, rows, left=3)
    if "note" in out:
        text += "\n\nnote: " + WAVES_LAYERED_NOTE
    return text


def add_parsers(sub) -> None:
    """Add this module's subcommands to the subparsers ``sub``."""
    p = sub.add_parser("response", help="moving-frame response of the soil surface",
                       description="Moving-frame response u_z(x, y=0) of the soil surface under the "
                                   "load of the case: its maximum modulus u_max, where it occurs, and "
                                   "u_z at x = y = 0.")
    add_case_options(p)
    p.add_argument("--speed", type=nonnegative, metavar="C",
                   help="load speed c [m/s], >= 0; overrides [load] speed")
    p.add_argument("--x", type=number_list, metavar="X1,X2,...",
                   help="also report u_z(x, y=0) at these x [m] (moving frame, x > 0 ahead of the load); "
                        "write --x=-5,0,5 when the first value is negative")
    p.add_argument("--method", choices=NUMERICS_METHODS,
                   help="inverse transform: line (lines y = const), fft2 (2D FFT), auto (default; "
                        "overrides [numerics] method)")
    add_run_options(p)
    p.add_argument("--plot", metavar="PNG", help="with --x: write the profile along the track to this PNG")
    p.add_argument("--map", metavar="PNG", help="write a map of the soil surface u_z(x, y) (2-D FFT) to this PNG")
    p.set_defaults(func=cmd_response)

    p = sub.add_parser("sweep", help="u_max against load speed",
                       description="u_max at N evenly spaced speeds from START to STOP (both "
                                   "included), and u_max normalised by its value at c = 0.")
    add_case_options(p)
    p.add_argument("--speeds", type=speeds_option, required=True, metavar="START:STOP:N",
                   help="N >= 1 speeds [m/s] from START to STOP, 0 <= START <= STOP")
    p.add_argument("--workers", type=workers_option, default=None, metavar="N",
                   help="processes to use (default: all cores); progress goes to stderr on a terminal")
    p.add_argument("--method", choices=NUMERICS_METHODS,
                   help="inverse transform: line, fft2 or auto (default; overrides [numerics] method)")
    add_run_options(p)
    p.add_argument("--normalize", choices=("zero", "limit"), default="zero",
                   help="normalise u_max by its value at c = 0 (zero, default, the seed's figures) or "
                        "by its limit c -> 0+ (limit). They differ for a constant load with hysteretic "
                        "damping: at c = 0 the static load sees no loss, at any c > 0 every kx != 0 "
                        "sees the full loss factor")
    p.add_argument("--plot", metavar="PNG", help="write u_max against speed to this PNG")
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("waves", help="body and surface waves of each medium",
                       description="Speeds and attenuations of the body waves (P_fast, P_slow for "
                                   "Biot media, S) and the Rayleigh wave speed of each layer (top "
                                   "first) and of the base, at the load frequency.")
    add_case_options(p)
    p.set_defaults(func=cmd_waves)

