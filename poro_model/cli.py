"""Command line: ``poro-model SUBCOMMAND CASE [options]``.

The subcommands, options and JSON keys are the contract of ``shared/spec/interfaces.md``
("Command line"). Options override the case file. With ``--json`` one JSON object is printed on
stdout (complex numbers as ``[re, im]``; lengths m, displacements m, speeds m/s, frequencies
Hz); without it a short aligned table. Bad input (case file, options) gives exactly one line
``poro-model: error: <message>`` on stderr and exit code 2, with nothing on stdout.

The solver modules are imported inside the command functions, so this module (and ``--help``)
works on its own.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from typing import Sequence

from .case import Case, CaseError, NUMERICS_METHODS, load_case
from .materials import ParameterError

__all__ = ["main", "build_parser"]

PROG = "poro-model"
EXIT_USAGE = 2
EXIT_MISSING = 1
_SOLVER_MODULES = ("poro_model.response", "poro_model.waves", "poro_model.stiffness", "poro_model.cosim",
                   "poro_model.transforms")


class UsageError(Exception):
    """Bad command-line input; reported as one line on stderr with exit code 2."""


class _Parser(argparse.ArgumentParser):
    """ArgumentParser that raises instead of printing usage and exiting."""

    def error(self, message):  # noqa: D102 - argparse API
        raise UsageError(message)


# --- option types --------------------------------------------------------------------------

def _finite(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return value


def _nonnegative(text: str) -> float:
    value = _finite(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return value


def _positive(text: str) -> float:
    value = _finite(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return value


def _number_list(text: str) -> list[float]:
    parts = text.split(",")
    if not text.strip() or any(not p.strip() for p in parts):
        raise argparse.ArgumentTypeError(f"must be a comma-separated list of numbers, got {text!r}")
    out = []
    for p in parts:
        try:
            out.append(_finite(p.strip()))
        except argparse.ArgumentTypeError:
            raise argparse.ArgumentTypeError(
                f"must be a comma-separated list of finite numbers, got {text!r} (bad item {p.strip()!r})") from None
    return out


def _workers(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--workers must be an integer >= 1, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"--workers must be an integer >= 1, got {n}")
    return n


def _speeds(text: str) -> list[float]:
    """START:STOP:N -> N evenly spaced speeds from START to STOP, both included."""
    parts = text.split(":")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"must be START:STOP:N, got {text!r}")
    try:
        start, stop = (_nonnegative(p.strip()) for p in parts[:2])
    except argparse.ArgumentTypeError as exc:
        raise argparse.ArgumentTypeError(f"START and STOP {exc} (in {text!r})") from None
    n_text = parts[2].strip()
    if not n_text.isdigit() or int(n_text) < 1:
        raise argparse.ArgumentTypeError(f"N must be an integer >= 1, got {parts[2]!r} (in {text!r})")
    n = int(n_text)
    if start > stop:
        raise argparse.ArgumentTypeError(f"START must be <= STOP, got {text!r}")
    if n == 1 and start != stop:
        raise argparse.ArgumentTypeError(f"N = 1 needs START = STOP, got {text!r}")
    if n == 1:
        return [start]
    step = (stop - start) / (n - 1)
    return [start + i * step for i in range(n - 1)] + [stop]


# --- parser --------------------------------------------------------------------------------

def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog=PROG,
        description="Railway track-ground dynamics: a Biot poroviscoelastic layered ground "
                    "under a moving harmonic rectangular load. SI units; z and displacements "
                    "positive downward.",
    )
    from . import __version__
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="SUBCOMMAND", required=True)

    def common(p, frequency=True):
        p.add_argument("case", metavar="CASE", help="case file (TOML), see README 'Case file'")
        if frequency:
            p.add_argument("--frequency", type=_nonnegative, metavar="F",
                           help="load frequency f [Hz], >= 0 (0 = constant load); overrides [load] frequency")
        p.add_argument("--json", action="store_true", help="print one JSON object on stdout")

    p = sub.add_parser("response", help="moving-frame response of the soil surface",
                       description="Moving-frame response u_z(x, y=0) of the soil surface under the "
                                   "load of the case: its maximum modulus u_max, where it occurs, and "
                                   "u_z at x = y = 0.")
    common(p)
    p.add_argument("--speed", type=_nonnegative, metavar="C",
                   help="load speed c [m/s], >= 0; overrides [load] speed")
    p.add_argument("--x", type=_number_list, metavar="X1,X2,...",
                   help="also report u_z(x, y=0) at these x [m] (moving frame, x > 0 ahead of the load); "
                        "write --x=-5,0,5 when the first value is negative")
    p.add_argument("--method", choices=NUMERICS_METHODS,
                   help="inverse transform: line (lines y = const), fft2 (2D FFT), auto (default; "
                        "overrides [numerics] method)")
    p.set_defaults(func=cmd_response)

    p = sub.add_parser("sweep", help="u_max against load speed",
                       description="u_max at N evenly spaced speeds from START to STOP (both "
                                   "included), and u_max normalised by its value at c = 0.")
    common(p)
    p.add_argument("--speeds", type=_speeds, required=True, metavar="START:STOP:N",
                   help="N >= 1 speeds [m/s] from START to STOP, 0 <= START <= STOP")
    p.add_argument("--workers", type=_workers, default=None, metavar="N",
                   help="processes to use (default: all cores); progress goes to stderr on a terminal")
    p.add_argument("--method", choices=NUMERICS_METHODS,
                   help="inverse transform: line, fft2 or auto (default; overrides [numerics] method)")
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("waves", help="body and surface waves of each medium",
                       description="Speeds and attenuations of the body waves (P_fast, P_slow for "
                                   "Biot media, S) and the Rayleigh wave speed of each layer (top "
                                   "first) and of the base, at the load frequency.")
    common(p)
    p.set_defaults(func=cmd_waves)

    p = sub.add_parser("table", help="stationary receptance table T(kx, Omega) of a track case",
                       description="Compute the stationary track-ground transfer functions per unit "
                                   "rail point force (rail, sleeper, ballast; soil at offsets y) on a "
                                   "(kx, Omega) grid sized for a validity envelope, and write them "
                                   "to FILE (format: README 'Receptance tables').")
    p.add_argument("case", metavar="CASE", help="case file (TOML) with a [track]")
    p.add_argument("-o", "--output", required=True, metavar="FILE", help="table file to write (.npz)")
    p.add_argument("--band", type=_positive, default=250.0, metavar="HZ",
                   help="frequency band seen by the wheels [Hz], > 0 (default 250)")
    p.add_argument("--max-speed", type=_nonnegative, default=100.0, metavar="C",
                   help="largest load speed [m/s], >= 0 (default 100)")
    p.add_argument("--max-spacing", type=_positive, default=20.0, metavar="D",
                   help="largest wheel spacing [m], > 0 (default 20)")
    p.add_argument("--offsets", type=_number_list, default=[5.0, 10.0], metavar="Y1,Y2,...",
                   help="soil offsets from the track centre line [m], >= 0 (default 5,10)")
    p.add_argument("--dk", type=_positive, metavar="DK", help="kx spacing [rad/m] (default: the rule)")
    p.add_argument("--domega", type=_positive, metavar="DW", help="Omega spacing [rad/s] (default: the rule)")
    p.add_argument("--workers", type=_workers, default=None, metavar="N", help="processes (default: all cores)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=cmd_table)

    p = sub.add_parser("receptance", help="moving-frame receptance from a table",
                       description="Displacement at distance D ahead of (D > 0) or behind a unit "
                                   "harmonic rail force moving at speed C, from a table.")
    p.add_argument("table", metavar="TABLE", help="table file written by 'poro-model table'")
    p.add_argument("--speed", type=_nonnegative, required=True, metavar="C", help="load speed [m/s], >= 0")
    p.add_argument("--frequency", type=_number_list, required=True, metavar="F1,F2,...",
                   help="frequencies [Hz] (moving frame)")
    p.add_argument("--offset", type=_finite, default=0.0, metavar="D",
                   help="distance along the track from the force [m] (default 0)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=cmd_receptance)

    p = sub.add_parser("build-fmu", help="FMI 2.0 co-simulation FMU of a track case",
                       description="Build the FMU of a track case: a receptance table (computed, or "
                                   "reused with --table), the zero-order-hold kernels for the speed, "
                                   "step and wheel/observer layout, and the pythonfmu slave.")
    p.add_argument("case", metavar="CASE", help="case file (TOML) with a [track]")
    p.add_argument("-o", "--output", required=True, metavar="FILE.fmu", help="FMU file to write")
    p.add_argument("--wheels", type=_number_list, metavar="X1,X2,...",
                   help="wheel positions along the track at t = 0 [m] (default 20,17.5,2.5,0)")
    p.add_argument("--observers", type=_observers, metavar="X:Y,...",
                   help="fixed ground points x:y [m] (default 30:7.5,50:7.5)")
    p.add_argument("--table", metavar="FILE", help="reuse a table from 'poro-model table'")
    p.add_argument("--speed", type=_nonnegative, metavar="C",
                   help="train speed [m/s] (default: the case's load speed, or 30)")
    p.add_argument("--dt", type=_positive, default=1e-3, metavar="S",
                   help="communication step [s], >= 1e-4 (default 1e-3)")
    p.add_argument("--memory", type=_positive, default=2.0, metavar="S",
                   help="kernel memory [s] (default 2)")
    p.add_argument("--workers", type=_workers, default=None, metavar="N", help="processes (default: all cores)")
    p.set_defaults(func=cmd_build_fmu)

    p = sub.add_parser("demo", help="vehicle on the track-ground FMU of the default case",
                       description="Build (or reuse) the FMU of the built-in default case and run "
                                   "the four-axle vehicle example on it; prints a summary, writes plots.")
    from .demo import add_arguments as demo_arguments
    demo_arguments(p)
    p.set_defaults(func=cmd_demo)
    return parser


# --- output helpers --------------------------------------------------------------------------

def _real(value):
    """JSON-safe float (non-finite -> null)."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def _cplx(value):
    value = complex(value)
    return [_real(value.real), _real(value.imag)]


def _jsonable(obj):
    """Recursively convert numpy scalars/arrays and complex numbers for json.dumps."""
    try:
        import numpy as np
    except ImportError:  # pragma: no cover - numpy is a dependency
        np = None
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if np is not None and isinstance(obj, np.ndarray):
        return [_jsonable(v) for v in obj.tolist()]
    if isinstance(obj, bool) or obj is None or isinstance(obj, str):
        return obj
    if isinstance(obj, complex) or (np is not None and isinstance(obj, np.complexfloating)):
        return _cplx(obj)
    if isinstance(obj, int) or (np is not None and isinstance(obj, np.integer)):
        return int(obj)
    if isinstance(obj, float) or (np is not None and isinstance(obj, np.floating)):
        return _real(obj)
    return obj


def _dumps(obj) -> str:
    return json.dumps(_jsonable(obj), allow_nan=False)


def _fmt(value, spec="11.4e") -> str:
    if value is None:
        return "-".rjust(int(spec.split(".")[0]))
    return format(float(value), spec)


def _table(header: Sequence[str], rows: Sequence[Sequence[str]], left: int = 0) -> str:
    """Aligned columns; the first ``left`` columns (text) left-aligned, the others right-aligned."""
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(header)]

    def line(cells):
        return "  ".join(c.ljust(w) if i < left else c.rjust(w)
                         for i, (c, w) in enumerate(zip(cells, widths))).rstrip()

    return "\n".join([line(header)] + [line(r) for r in rows])


def _key_values(pairs) -> str:
    width = max(len(k) for k, _ in pairs)
    return "\n".join(f"{k.ljust(width)}  {v}" for k, v in pairs)


# --- commands --------------------------------------------------------------------------------

def _load(args) -> Case:
    case = load_case(args.case)
    changes = {}
    if getattr(args, "frequency", None) is not None:
        changes["frequency"] = args.frequency
    if getattr(args, "speed", None) is not None:
        changes["speed"] = args.speed
    return case.with_load(**changes) if changes else case


def _method(args, case: Case) -> str:
    return args.method or case.numerics.get("method", "auto")


def _solver_kwargs(func, case: Case) -> dict:
    """Pass the track to the solver; refuse a track case if the solver cannot take one."""
    if case.track is None:
        return {}
    import inspect
    params = inspect.signature(func).parameters
    if "track" in params or any(p.kind is p.VAR_KEYWORD for p in params.values()):
        return {"track": case.track}
    raise UsageError(f"case '{case.source}' has a [track], which this version's "
                     f"{func.__name__} cannot take yet")


_TRACK_MAXIMA = ("rail_max", "sleeper_max", "ballast_max")
_TRACK_LINES = ("rail", "sleeper", "ballast")


def cmd_response(args) -> str:
    case = _load(args)
    from .response import moving_load_response

    kwargs = _solver_kwargs(moving_load_response, case)
    res = moving_load_response(case.ground, case.load, method=_method(args, case), x=args.x,
                               numerics=case.numerics, **kwargs)
    out = {
        "case": case.source,
        "speed": _real(res.speed),
        "frequency": _real(res.frequency),
        "method": getattr(res, "method", None),
        "u_max": _real(res.u_max),
        "x_at_max": _real(res.x_at_max),
        "u_origin": _cplx(res.u_origin),
    }
    for key in _TRACK_MAXIMA:
        if getattr(res, key, None) is not None:
            out[key] = _real(getattr(res, key))
    if args.x is not None:
        line = {"x": [_real(v) for v in res.x], "u_z": [_cplx(v) for v in res.u_z]}
        for key in _TRACK_LINES:
            if getattr(res, key, None) is not None:
                line[key] = [_cplx(v) for v in getattr(res, key)]
        out["line"] = line
    if getattr(res, "grid", None) is not None:
        out["grid"] = _jsonable(res.grid)
    if args.json:
        return _dumps(out)

    uo = complex(res.u_origin)
    pairs = [("case", str(case.source)),
             ("speed", f"{float(res.speed):g} m/s"),
             ("frequency", f"{float(res.frequency):g} Hz"),
             ("method", str(out["method"])),
             ("u_max", f"{float(res.u_max):.6e} m"),
             ("x_at_max", f"{float(res.x_at_max):.4g} m"),
             ("u_origin", f"{uo.real:.6e} {uo.imag:+.6e}i m  (|u| = {abs(uo):.6e} m)")]
    for key in _TRACK_MAXIMA:
        if key in out:
            pairs.append((key, f"{out[key]:.6e} m"))
    text = _key_values(pairs)
    if args.x is not None:
        header = ["x [m]", "Re u_z [m]", "Im u_z [m]", "|u_z| [m]"]
        rows = [[f"{float(x):.4g}", _fmt(complex(u).real), _fmt(complex(u).imag), _fmt(abs(complex(u)))]
                for x, u in zip(res.x, res.u_z)]
        text += "\n\n" + _table(header, rows)
    return text


def cmd_sweep(args) -> str:
    case = _load(args)
    from .response import sweep

    speeds = list(args.speeds)
    with_zero = speeds[0] == 0.0
    run_speeds = speeds if with_zero else [0.0] + speeds
    kwargs = _solver_kwargs(sweep, case)
    def progress(done, total):
        if sys.stderr.isatty() or os.environ.get("PORO_MODEL_PROGRESS"):
            print(f"\rsweep: {done}/{total} speeds", end="\n" if done == total else "",
                  file=sys.stderr, flush=True)

    res = sweep(case.ground, case.load, run_speeds, method=_method(args, case),
                numerics=case.numerics, workers=args.workers, progress=progress, **kwargs)
    u_all = [float(u) for u in res.u_max]
    if len(u_all) != len(run_speeds):
        raise RuntimeError(f"sweep returned {len(u_all)} values for {len(run_speeds)} speeds")
    u0 = u_all[0]
    u_max = u_all if with_zero else u_all[1:]
    norm = [u / u0 if u0 and math.isfinite(u0) else None for u in u_max]
    out = {
        "case": case.source,
        "frequency": _real(case.load.frequency),
        "method": getattr(res, "method", _method(args, case)),
        "speed": [_real(c) for c in speeds],
        "u_max": [_real(u) for u in u_max],
        "u_max_normalized": [_real(v) for v in norm],
        "u_max_at_zero_speed": _real(u0),
    }
    if args.json:
        return _dumps(out)
    head = _key_values([("case", str(case.source)),
                        ("frequency", f"{case.load.frequency:g} Hz"),
                        ("method", str(out["method"])),
                        ("u_max(c=0)", f"{u0:.6e} m")])
    rows = [[f"{c:g}", _fmt(u), _fmt(v, "10.4f")] for c, u, v in zip(speeds, u_max, norm)]
    return head + "\n\n" + _table(["speed [m/s]", "u_max [m]", "u_max/u_max(c=0)"], rows)


def cmd_table(args) -> str:
    case = _load(args)
    if case.track is None:
        raise UsageError(f"case '{case.source}' has no [track]: a receptance table is of a track")
    if any(y < 0 for y in args.offsets):
        raise UsageError(f"--offsets must be >= 0, got {args.offsets}")
    out_dir = os.path.dirname(os.path.abspath(args.output))
    if not os.path.isdir(out_dir):
        raise UsageError(f"-o {args.output}: directory {out_dir} does not exist")
    from .store import save_table
    from .tables import Envelope, compute_table

    env = Envelope(args.band, args.max_speed, args.max_spacing, args.offsets)
    with open(case.source, encoding="utf-8") as fh:
        text = fh.read()

    def progress(done, total):
        if sys.stderr.isatty() or os.environ.get("PORO_MODEL_PROGRESS"):
            print(f"\rtable: {done}/{total} chunks", end="\n" if done == total else "",
                  file=sys.stderr, flush=True)

    tab = compute_table(case.ground, case.track, env, dk=args.dk, dw=args.domega,
                        workers=args.workers, case_text=text, progress=progress)
    save_table(args.output, tab)
    meta = tab["meta"]
    out = {"file": args.output, "envelope": meta["envelope"], "grid": meta["grid"],
           "seconds": meta["seconds"], "evaluations": meta["evaluations"]}
    if args.json:
        return _dumps(out)
    g = meta["grid"]
    return _key_values([("file", args.output),
                        ("envelope", f"{env['band_hz']:g} Hz, c <= {env['max_speed']:g} m/s, "
                                     f"d <= {env['max_spacing']:g} m, y = {env['offsets']}"),
                        ("grid", f"{g['n_kx']} kx (dk {g['dk']:.3g} rad/m) x {g['n_omega']} Omega "
                                 f"(dW {g['domega']:.3g} rad/s)"),
                        ("seconds", f"{meta['seconds']:.1f}")])


def _observers(text: str) -> list[tuple[float, float]]:
    out = []
    for item in text.split(","):
        parts = item.split(":")
        if len(parts) != 2:
            raise argparse.ArgumentTypeError(f"observers must be X:Y pairs separated by commas, got {text!r}")
        try:
            out.append((_finite(parts[0]), _finite(parts[1])))
        except argparse.ArgumentTypeError:
            raise argparse.ArgumentTypeError(f"observers must be X:Y pairs of numbers, got {item!r}") from None
    return out


def cmd_build_fmu(args) -> str:
    case = _load(args)
    if case.track is None:
        raise UsageError(f"case '{case.source}' has no [track]: the FMU is of a track on the ground")
    if not args.output.endswith(".fmu"):
        raise UsageError(f"-o {args.output}: the FMU file name must end with .fmu")
    if args.dt < 1e-4:
        raise UsageError(f"--dt = {args.dt:g} s is below the supported 1e-4 s")
    if args.memory < args.dt:
        raise UsageError(f"--memory = {args.memory:g} s must be at least one step (--dt = {args.dt:g} s)")
    from .cosim import DEFAULT_OBSERVERS, DEFAULT_WHEELS, build_case_fmu
    from .receptance import TableFormatError

    wheels = args.wheels if args.wheels else list(DEFAULT_WHEELS)
    observers = args.observers if args.observers is not None else list(DEFAULT_OBSERVERS)
    messages = []
    try:
        path = build_case_fmu(case.source, args.output, wheels=wheels, observers=observers, dt=args.dt,
                              memory=args.memory, speed=args.speed, table=args.table,
                              workers=args.workers, log=messages.append)
    except (ValueError, TableFormatError, FileNotFoundError) as exc:
        raise UsageError(str(exc)) from None
    return "\n".join(messages + [f"wrote {path}"])


def cmd_demo(args) -> str:
    from . import demo
    return demo.run(args)


def cmd_receptance(args) -> str:
    from .receptance import TableFormatError, load_table, moving_receptance

    try:
        table = load_table(args.table)
    except (TableFormatError, OSError) as exc:
        raise UsageError(str(exc)) from None
    env = table.meta["envelope"]
    if args.speed > env["max_speed"] * (1 + 1e-9):
        raise UsageError(f"--speed = {args.speed:g} m/s is outside the table's envelope "
                         f"[0, {env['max_speed']:g}] m/s")
    freqs = list(args.frequency)
    for f in freqs:
        if abs(f) > env["band_hz"] * (1 + 1e-9):
            raise UsageError(f"--frequency {f:g} Hz is outside the table's band [-{env['band_hz']:g}, "
                             f"{env['band_hz']:g}] Hz")
    if abs(args.offset) > env["max_spacing"] * (1 + 1e-9):
        raise UsageError(f"--offset = {args.offset:g} m is outside the table's envelope "
                         f"[-{env['max_spacing']:g}, {env['max_spacing']:g}] m")
    import numpy as np

    w = 2 * math.pi * np.asarray(freqs, float)
    out = {"table": args.table, "speed": args.speed, "offset": args.offset, "frequency": freqs}
    for q in ("rail", "sleeper", "ballast"):
        out[q] = [_cplx(v) for v in moving_receptance(table, args.speed, w, args.offset, q)]
    if args.json:
        return _dumps(out)
    rows = [[f"{f:g}"] + [f"{out[q][i][0]:.4e} {out[q][i][1]:+.4e}i" for q in ("rail", "sleeper", "ballast")]
            for i, f in enumerate(freqs)]
    return _table(["f [Hz]", "rail [m/N]", "sleeper [m/N]", "ballast [m/N]"], rows)


def _wave_cell(entry) -> tuple[str, str]:
    if not isinstance(entry, dict):
        return "-", "-"
    sp, at = entry.get("speed"), entry.get("attenuation")
    return (f"{float(sp):.5g}" if sp is not None else "-",
            f"{float(at):.4g}" if at is not None else "-")


def cmd_waves(args) -> str:
    case = _load(args)
    from .waves import media_waves

    media = media_waves(case.ground, case.load.frequency)
    out = {"case": case.source, "frequency": _real(case.load.frequency), "media": _jsonable(media)}
    if args.json:
        return _dumps(out)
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
            rows.append([name if j == 0 else "", model if j == 0 else "", w, sp, at])
    return f"frequency  {case.load.frequency:g} Hz\n\n" + _table(header, rows, left=3)


# --- entry point -----------------------------------------------------------------------------

def _fail(message: str) -> int:
    message = " ".join(str(message).split())  # exactly one line
    print(f"{PROG}: error: {message}", file=sys.stderr)
    return EXIT_USAGE


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit code (0 ok, 2 bad input)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except UsageError as exc:
        return _fail(exc)
    except SystemExit as exc:  # --help, --version
        return int(exc.code or 0) if not isinstance(exc.code, str) else _fail(exc.code)
    try:
        text = args.func(args)
    except (CaseError, ParameterError, UsageError) as exc:
        return _fail(exc)
    except ModuleNotFoundError as exc:
        if exc.name in _SOLVER_MODULES:  # a part of the package not written yet
            _fail(f"'{args.command}' needs {exc.name}, which this version does not have yet")
            return EXIT_MISSING
        raise
    sys.stdout.write(text + "\n")
    sys.stdout.flush()
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
