"""``build-fmu``, ``demo``: the co-simulation FMU and the vehicle on it."""

from __future__ import annotations

from .common import (
    UsageError,
    add_run_options,
    atomic_output,
    check_output_file,
    dumps,
    load_case_with_overrides,
    nonnegative,
    number_list,
    observers_option,
    positive,
    progress,
    stage,
    warn,
    workers_option,
)

#: stated limits of build-fmu (README, 'Error contract')
MAX_WHEELS = 64
MAX_KERNEL_BYTES = 2 * 2**30     # kernel arrays; --allow-large lifts it
N_XI = 1201                      # soil kernel xi nodes per observer (kernel_file: +-60 m, 0.1 m)
PRECURSOR_WARN = 0.05            # largest precursor energy fraction that passes without a warning
OBSERVER_WARN_S = 3600.0         # an observer first reached later than this gets a warning


def speed_range_option(text: str) -> tuple[float, float]:
    """--speed-range MIN:MAX [m/s]: finite, 0 <= MIN < MAX (the FMU builder's rule)."""
    import argparse

    from ..fmu.kernel_file import check_speed_range
    try:
        return check_speed_range(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def kernel_bytes(n_wheels: int, n_observers: int, n_mem: int) -> float:
    """Bytes of the kernel arrays: rail and ballast (n_mem, nw, nw), soil (no, N_XI, n_mem)."""
    return 8.0 * n_mem * (2.0 * n_wheels * n_wheels + n_observers * N_XI)


def _differences(a, b, where=""):
    """Dotted names of the fields in which two (nested) dataclass values differ."""
    import dataclasses

    if dataclasses.is_dataclass(a) and type(a) is type(b):
        out = []
        for f in dataclasses.fields(a):
            out += _differences(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}".lstrip("."))
        return out
    if isinstance(a, tuple) and isinstance(b, tuple) and len(a) == len(b):
        out = []
        for i, (x, y) in enumerate(zip(a, b)):
            out += _differences(x, y, f"{where}[{i}]")
        return out
    if a == b:
        return []
    if dataclasses.is_dataclass(a) or dataclasses.is_dataclass(b):
        return [f"{where} ({type(a).__name__} against {type(b).__name__})"]
    return [f"{where} ({a!r} against {b!r})"]


def check_table_matches_case(table_path, case) -> None:
    """UsageError when the table was computed for another ground or track than ``case``."""
    import tomllib

    from ..case import CaseError, parse_case
    from ..receptance import ReceptanceTable, TableFormatError

    try:
        table = ReceptanceTable.load(table_path)
    except (TableFormatError, OSError) as exc:
        raise UsageError(f"--table: {exc}") from None
    text = table.meta.get("case_text")
    if not isinstance(text, str):
        raise UsageError(f"--table {table_path}: the table does not store the case it was computed for; "
                         "cannot check it against CASE (--force skips the check)")
    try:
        other = parse_case(tomllib.loads(text))
    except (tomllib.TOMLDecodeError, CaseError) as exc:
        raise UsageError(f"--table {table_path}: its stored case is not valid ({exc})") from None
    diff = _differences(case.ground, other.ground, "ground") + _differences(case.track, other.track, "track")
    if diff:
        shown = "; ".join(diff[:4]) + (f"; and {len(diff) - 4} more" if len(diff) > 4 else "")
        raise UsageError(f"--table {table_path} was computed for another case than {case.source}: "
                         f"{shown} (CASE against the table's; --force uses the table anyway)")


def cmd_build_fmu(args) -> str:
    import math
    from pathlib import Path

    case = load_case_with_overrides(args)
    if case.track is None:
        raise UsageError(f"case '{case.source}' has no [track]: the FMU is of a track on the ground")
    out_path = check_output_file(args.output, "-o", ".fmu")
    if args.dt < 1e-4:
        raise UsageError(f"--dt = {args.dt:g} s is below the supported 1e-4 s")
    if args.memory < args.dt:
        raise UsageError(f"--memory = {args.memory:g} s must be at least one step (--dt = {args.dt:g} s)")
    if args.runtime == "python" and args.fmi != 2:
        raise UsageError("--fmi 3 needs --runtime native (pythonfmu makes FMI 2.0 FMUs only)")
    from ..fmu.build import DEFAULT_ENVELOPE, DEFAULT_OBSERVERS, DEFAULT_SPEED, DEFAULT_WHEELS, build_case_fmu
    from ..receptance import Envelope, TableFormatError
    from .tables import check_table_size

    wheels = args.wheels if args.wheels else list(DEFAULT_WHEELS)
    observers = args.observers if args.observers is not None else list(DEFAULT_OBSERVERS)
    if len(wheels) > MAX_WHEELS:
        raise UsageError(f"--wheels: {len(wheels)} wheels, more than the limit of {MAX_WHEELS}")
    speed_range = getattr(args, "speed_range", None)
    if speed_range is not None:
        if args.speed is not None:
            raise UsageError("--speed and --speed-range exclude each other (a fixed-speed or a variable-speed FMU)")
    speed = args.speed if args.speed is not None else (case.load.speed if case.load.speed > 0 else DEFAULT_SPEED)
    if speed_range is not None:
        speed = speed_range[1]
    n_mem = args.memory / args.dt
    size = kernel_bytes(len(wheels), len(observers), n_mem)
    if size > MAX_KERNEL_BYTES and not args.allow_large:
        raise UsageError(f"--memory {args.memory:g} s / --dt {args.dt:g} s = {n_mem:.3g} steps with "
                         f"{len(wheels)} wheels and {len(observers)} observers: the kernels need an "
                         f"estimated {size / 2**30:.3g} GiB, above the limit of {MAX_KERNEL_BYTES / 2**30:g} "
                         "GiB (--allow-large lifts it)")
    if args.table is not None:
        if not args.force:
            check_table_matches_case(args.table, case)
    else:
        spacing = max(DEFAULT_ENVELOPE["max_spacing"], (max(wheels) - min(wheels)) or 1.0)
        offsets = sorted({abs(y) for _, y in observers})
        try:
            env = Envelope(DEFAULT_ENVELOPE["band_hz"], max(DEFAULT_ENVELOPE["max_speed"], speed), spacing,
                           tuple(offsets))
        except ValueError as exc:
            raise UsageError(str(exc)) from None
        check_table_size(case, env, allow_large=args.allow_large)
    out = {"file": str(out_path), "messages": [], "warnings": []}
    shown = {}   # the temporary build path -> the output path, in the messages
    for j, (x, _) in enumerate(observers):
        reach = [(x - w) / speed for w in wheels] if speed > 0 else []
        first = min((t for t in reach if t >= 0), default=math.inf)
        if first > OBSERVER_WARN_S and not any(abs(x - w) <= 60.0 for w in wheels):
            when = "never (it is behind every wheel)" if math.isinf(first) else f"only after {first:.3g} s"
            warn(out, f"observer {j + 1} at x = {x:g} m is reached by the wheels {when} at {speed:g} m/s: its "
                      "soil_displacement stays 0 until then; put the observers near the wheels' path "
                      "(--observers)")

    def log(msg):
        for tmp, final in shown.items():
            msg = msg.replace(tmp, final)
        out["messages"].append(msg)
        stage(args, msg)

    stage(args, f"build-fmu: {case.source} -> {out_path}" + ("" if args.table else
                                                              " (computing the receptance table first)"))
    try:
        with atomic_output(out_path) as tmp:
            shown[str(tmp)] = str(out_path)
            built = build_case_fmu(case.source, tmp, wheels=wheels, observers=observers, dt=args.dt,
                                   memory=args.memory, speed=args.speed, table=args.table,
                                   workers=args.workers, log=log, runtime=args.runtime, fmi=args.fmi,
                                   progress=progress("build-fmu: table chunks", args), speed_range=speed_range)
            if Path(built).resolve() != tmp.resolve():
                Path(built).replace(tmp)
    except (ValueError, TableFormatError, FileNotFoundError, RuntimeError) as exc:
        raise UsageError(str(exc)) from None
    pre = built.precursor
    out["precursor"] = pre
    if pre > PRECURSOR_WARN:
        damping = getattr(case.track, "damping", None)
        cause = (f"the case's track damping '{damping}' is not causal (use damping = \"viscous\" or "
                 "\"constant-loss\"), and " if damping == "hysteretic" else "")
        warn(out, f"the kernels' largest precursor energy fraction is {pre:.3g} (> {PRECURSOR_WARN:g}): that "
                  "share of the response's energy comes before its force and is folded into the first "
                  f"step; causes: {cause}a step too coarse for the response (--dt {args.dt:g} s; "
                  "default 1e-3 s)")
    if args.json:
        return dumps(out)
    return "\n".join(out["messages"] + [f"wrote {out_path}"])


def cmd_demo(args) -> str:
    from pathlib import Path

    from .. import demo
    try:   # up front: nothing is built or simulated for options that cannot work
        demo.check_options(args.duration, args.speed, demo._speed_range(args))
        demo._check_out_dir(Path(args.out))
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    return demo.run(args)


def add_parsers(sub) -> None:
    """Add this module's subcommands to the subparsers ``sub``."""
    p = sub.add_parser("build-fmu", help="FMI 2.0 / 3.0 co-simulation FMU of a track case",
                       description="Build the FMU of a track case: a receptance table (computed, or "
                                   "reused with --table), the zero-order-hold kernels for the speed, "
                                   "step and wheel/observer layout, and the runtime: native C (default; "
                                   "the FMU needs nothing else) or the pythonfmu slave.")
    p.add_argument("case", metavar="CASE", help="case file (TOML) with a [track]")
    p.add_argument("-o", "--output", required=True, metavar="FILE.fmu", help="FMU file to write")
    p.add_argument("--wheels", type=number_list, metavar="X1,X2,...",
                   help="wheel positions along the track at t = 0 [m], at most 64 (default 20,17.5,2.5,0)")
    p.add_argument("--observers", type=observers_option, metavar="X:Y,...",
                   help="fixed ground points x:y [m] (default 30:7.5,50:7.5)")
    p.add_argument("--table", metavar="FILE", help="reuse a table from 'poro-model table'")
    p.add_argument("--speed", type=nonnegative, metavar="C",
                   help="train speed [m/s] (default: the case's load speed, or 30)")
    p.add_argument("--speed-range", type=speed_range_option, metavar="MIN:MAX",
                   help="a variable-speed FMU: speed [m/s] is an input, valid in MIN..MAX (0 <= MIN < MAX, "
                        "inside the table's envelope); excludes --speed")
    p.add_argument("--dt", type=positive, default=1e-3, metavar="S",
                   help="communication step [s], >= 1e-4 (default 1e-3)")
    p.add_argument("--memory", type=positive, default=2.0, metavar="S",
                   help="kernel memory [s], >= --dt (default 2); the kernels are capped at 2 GiB")
    p.add_argument("--runtime", choices=("native", "python"), default="native",
                   help="native: C, compiled now with the system compiler (and zig, if installed, for "
                        "win64/darwin64/aarch64), no Python at run time; python: the pythonfmu slave "
                        "(needs Python and numpy on the host) (default native)")
    p.add_argument("--fmi", type=int, choices=(2, 3), default=2, help="FMI version 2 or 3 (3: native only; default 2)")
    p.add_argument("--workers", type=workers_option, default=None, metavar="N", help="processes (default: all cores)")
    p.add_argument("--force", action="store_true",
                   help="use --table even if it was computed for another ground or track than CASE")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    add_run_options(p)
    p.set_defaults(func=cmd_build_fmu)

    p = sub.add_parser("demo", help="vehicle on the track-ground FMUs of the built-in cases",
                       description="Build (or reuse) the FMUs of the built-in cases and run the four-axle "
                                   "vehicle on them: the whole vehicle on two rails (left/right roughness) "
                                   "and the same vehicle accelerating on the two-rail variable-speed FMU; prints a "
                                   "summary, writes plots.")
    from ..demo import add_arguments as demo_arguments
    demo_arguments(p)
    p.set_defaults(func=cmd_demo)

