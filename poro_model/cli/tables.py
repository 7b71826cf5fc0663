"""``table``, ``receptance``: stationary receptance tables and moving receptances from them."""

from __future__ import annotations

import math

from .common import (
    UsageError,
    add_run_options,
    atomic_output,
    check_output_file,
    cplx,
    dumps,
    finite,
    key_values,
    load_case_with_overrides,
    nonnegative,
    number_list,
    positive,
    progress,
    stage,
    text_table,
    workers_option,
)
from .practice import check_output, frequencies_option, receptance_plot

#: table nodes (n_kx x n_omega) above which `table` refuses unless --allow-large (the default
#: FMU table has ~5e4 nodes, the command's default envelope ~9e4: about a minute each here)
MAX_TABLE_NODES = 1e6


def check_table_size(case, env, dk=None, dw=None, allow_large=False) -> tuple[int, int]:
    """(n_kx, n_omega) of the table of ``case`` for ``env``; UsageError above MAX_TABLE_NODES."""
    from ..receptance.table import table_grid_size

    n_kx, n_w = table_grid_size(case.ground, case.track, env, dk, dw)
    nodes = float(n_kx) * float(n_w)
    if nodes > MAX_TABLE_NODES and not allow_large:
        raise UsageError(f"the table would have {n_kx} x {n_w} = {nodes:.3g} (kx, Omega) nodes "
                         f"(~{nodes * 16 * 8 / 2**30:.3g} GiB of results, ~{nodes / 9e4:.2g} times the "
                         f"default table's work), above the limit of {MAX_TABLE_NODES:g}; use a "
                         "smaller --band/--max-speed or larger --dk/--domega, or --allow-large")
    return n_kx, n_w


def cmd_table(args) -> str:
    case = load_case_with_overrides(args)
    if case.track is None:
        raise UsageError(f"case '{case.source}' has no [track]: a receptance table is of a track")
    if any(y < 0 for y in args.offsets):
        raise UsageError(f"--offsets must be >= 0, got {args.offsets}")
    out_path = check_output_file(args.output, "-o")
    from ..receptance import Envelope, ReceptanceTable

    try:
        env = Envelope(args.band, args.max_speed, args.max_spacing, tuple(args.offsets))
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    check_table_size(case, env, args.dk, args.domega, args.allow_large)
    with open(case.source, encoding="utf-8") as fh:
        text = fh.read()
    stage(args, f"table: computing {case.source} (Ctrl-C stops, nothing is written)")
    tab = ReceptanceTable.compute(case.ground, case.track, env, dk=args.dk, dw=args.domega,
                                  workers=args.workers, case_text=text,
                                  progress=progress("table: chunks", args))
    with atomic_output(out_path) as tmp:
        tab.save(tmp)
    meta = tab.meta
    out = {"file": args.output, "envelope": meta["envelope"], "grid": meta["grid"],
           "seconds": meta["seconds"], "evaluations": meta["evaluations"]}
    if args.json:
        return dumps(out)
    g = meta["grid"]
    return key_values([("file", args.output),
                        ("envelope", f"{env.band_hz:g} Hz, c <= {env.max_speed:g} m/s, "
                                     f"d <= {env.max_spacing:g} m, y = {list(env.offsets)}"),
                        ("grid", f"{g['n_kx']} kx (dk {g['dk']:.3g} rad/m) x {g['n_omega']} Omega "
                                 f"(dW {g['domega']:.3g} rad/s)"),
                        ("seconds", f"{meta['seconds']:.1f}")])



def cmd_receptance(args) -> str:
    from ..receptance import ReceptanceTable, TableFormatError, moving_receptance

    try:
        table = ReceptanceTable.load(args.table)
    except (TableFormatError, OSError) as exc:
        raise UsageError(str(exc)) from None
    env = table.envelope
    try:
        table.check_envelope(speed=args.speed, spacing=abs(args.offset))
    except ValueError as exc:
        raise UsageError(f"--speed/--offset: {exc}") from None
    freqs = list(args.frequency)
    if args.plot:
        check_output(args.plot, "--plot")
    for f in freqs:
        if abs(f) > env.band_hz * (1 + 1e-9):
            raise UsageError(f"--frequency {f:g} Hz is outside the table's band [-{env.band_hz:g}, "
                             f"{env.band_hz:g}] Hz")
    import numpy as np

    w = 2 * math.pi * np.asarray(freqs, float)
    out = {"table": args.table, "speed": args.speed, "offset": args.offset, "frequency": freqs}
    names = ("rail", "sleeper", "ballast")
    for q in names:
        h = moving_receptance(table, args.speed, w, args.offset, q)
        if table.track.rails == 2:
            # a unit force on the left rail: (heave + roll)/2 on its side, (heave - roll)/2 across
            r = moving_receptance(table, args.speed, w, args.offset, q + "_roll")
            out[q + "_same_side"] = [cplx(v) for v in 0.5 * (h + r)]
            out[q + "_other_side"] = [cplx(v) for v in 0.5 * (h - r)]
        else:
            out[q] = [cplx(v) for v in h]
    if table.track.rails == 2:
        names = tuple(f"{q}_{s}" for q in names for s in ("same_side", "other_side"))
    if args.plot:
        receptance_plot(args, table, w, out)
    if args.json:
        return dumps(out)
    rows = [[f"{f:g}"] + [f"{out[q][i][0]:.4e} {out[q][i][1]:+.4e}i" for q in names]
            for i, f in enumerate(freqs)]
    return text_table(["f [Hz]"] + [f"{q} [m/N]" for q in names], rows)


def add_parsers(sub) -> None:
    """Add this module's subcommands to the subparsers ``sub``."""
    p = sub.add_parser("table", help="stationary receptance table T(kx, Omega) of a track case",
                       description="Compute the stationary track-ground transfer functions per unit "
                                   "rail point force (rail, sleeper, ballast; soil at offsets y) on a "
                                   "(kx, Omega) grid sized for a validity envelope, and write them "
                                   "to FILE (format: README 'Receptance tables').")
    p.add_argument("case", metavar="CASE", help="case file (TOML) with a [track]")
    p.add_argument("-o", "--output", required=True, metavar="FILE", help="table file to write (.npz)")
    p.add_argument("--band", type=positive, default=250.0, metavar="HZ",
                   help="frequency band seen by the wheels [Hz], > 0 (default 250)")
    p.add_argument("--max-speed", type=nonnegative, default=100.0, metavar="C",
                   help="largest load speed [m/s], >= 0 (default 100)")
    p.add_argument("--max-spacing", type=positive, default=20.0, metavar="D",
                   help="largest wheel spacing [m], > 0 (default 20)")
    p.add_argument("--offsets", type=number_list, default=[5.0, 10.0], metavar="Y1,Y2,...",
                   help="soil offsets from the track centre line [m], >= 0 (default 5,10)")
    p.add_argument("--dk", type=positive, metavar="DK", help="kx spacing [rad/m] (default: the rule)")
    p.add_argument("--domega", type=positive, metavar="DW", help="Omega spacing [rad/s] (default: the rule)")
    p.add_argument("--workers", type=workers_option, default=None, metavar="N", help="processes (default: all cores)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    add_run_options(p)
    p.set_defaults(func=cmd_table)

    p = sub.add_parser("receptance", help="moving-frame receptance from a table",
                       description="Displacement at distance D ahead of (D > 0) or behind a unit "
                                   "harmonic rail force moving at speed C, from a table.")
    p.add_argument("table", metavar="TABLE", help="table file written by 'poro-model table'")
    p.add_argument("--speed", type=nonnegative, required=True, metavar="C", help="load speed [m/s], >= 0")
    p.add_argument("--frequency", type=frequencies_option, required=True, metavar="F1,...|START:STOP:N",
                   help="frequencies [Hz] (moving frame)")
    p.add_argument("--offset", type=finite, default=0.0, metavar="D",
                   help="distance along the track from the force [m] (default 0)")
    p.add_argument("--plot", metavar="PNG", help="write magnitude and phase against frequency to this PNG")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=cmd_receptance)

