"""``build-fmu``, ``demo``: the co-simulation FMU and the vehicle on it."""

from __future__ import annotations

from .common import (
    UsageError,
    load_case_with_overrides,
    nonnegative,
    number_list,
    observers_option,
    positive,
    workers_option,
)


def cmd_build_fmu(args) -> str:
    case = load_case_with_overrides(args)
    if case.track is None:
        raise UsageError(f"case '{case.source}' has no [track]: the FMU is of a track on the ground")
    if not args.output.endswith(".fmu"):
        raise UsageError(f"-o {args.output}: the FMU file name must end with .fmu")
    if args.dt < 1e-4:
        raise UsageError(f"--dt = {args.dt:g} s is below the supported 1e-4 s")
    if args.memory < args.dt:
        raise UsageError(f"--memory = {args.memory:g} s must be at least one step (--dt = {args.dt:g} s)")
    if args.runtime == "python" and args.fmi != 2:
        raise UsageError("--fmi 3 needs --runtime native (pythonfmu makes FMI 2.0 FMUs only)")
    from ..fmu.build import DEFAULT_OBSERVERS, DEFAULT_WHEELS, build_case_fmu
    from ..receptance import TableFormatError

    wheels = args.wheels if args.wheels else list(DEFAULT_WHEELS)
    observers = args.observers if args.observers is not None else list(DEFAULT_OBSERVERS)
    messages = []
    try:
        path = build_case_fmu(case.source, args.output, wheels=wheels, observers=observers, dt=args.dt,
                              memory=args.memory, speed=args.speed, table=args.table,
                              workers=args.workers, log=messages.append, runtime=args.runtime,
                              fmi=args.fmi)
    except (ValueError, TableFormatError, FileNotFoundError, RuntimeError) as exc:
        raise UsageError(str(exc)) from None
    return "\n".join(messages + [f"wrote {path}"])



def cmd_demo(args) -> str:
    from .. import demo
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
                   help="wheel positions along the track at t = 0 [m] (default 20,17.5,2.5,0)")
    p.add_argument("--observers", type=observers_option, metavar="X:Y,...",
                   help="fixed ground points x:y [m] (default 30:7.5,50:7.5)")
    p.add_argument("--table", metavar="FILE", help="reuse a table from 'poro-model table'")
    p.add_argument("--speed", type=nonnegative, metavar="C",
                   help="train speed [m/s] (default: the case's load speed, or 30)")
    p.add_argument("--dt", type=positive, default=1e-3, metavar="S",
                   help="communication step [s], >= 1e-4 (default 1e-3)")
    p.add_argument("--memory", type=positive, default=2.0, metavar="S",
                   help="kernel memory [s] (default 2)")
    p.add_argument("--runtime", choices=("native", "python"), default="native",
                   help="native: C, compiled now with the system compiler (and zig, if installed, for "
                        "win64/darwin64/aarch64), no Python at run time; python: the pythonfmu slave "
                        "(needs Python and numpy on the host) (default native)")
    p.add_argument("--fmi", type=int, choices=(2, 3), default=2, help="FMI version 2 or 3 (3: native only; default 2)")
    p.add_argument("--workers", type=workers_option, default=None, metavar="N", help="processes (default: all cores)")
    p.set_defaults(func=cmd_build_fmu)

    p = sub.add_parser("demo", help="vehicle on the track-ground FMU of the default case",
                       description="Build (or reuse) the FMU of the built-in default case and run "
                                   "the four-axle vehicle example on it; prints a summary, writes plots.")
    from ..demo import add_arguments as demo_arguments
    demo_arguments(p)
    p.set_defaults(func=cmd_demo)

