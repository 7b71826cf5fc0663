"""``poro-model demo``: the four-axle vehicle on the track-ground FMUs of the built-in two-rail case.

Two runs, each on an FMU built here (or reused from the cache in the output folder):

1. the whole vehicle on two rails (:class:`poro_model.vehicle.FullVehicle`: car body and bogies
   with bounce, pitch and roll, four wheelsets with a left and a right wheel) on the fixed-speed
   FMU of the built-in two-rail case (``TWO_RAIL_CASE``; wheels ``DEFAULT_WHEELS``, observers
   ``TWO_RAIL_OBSERVERS`` on both sides of the track, y from the centre line), with two rail
   roughness cases: a random common profile plus an independent left/right difference
   (``random``), and the same profile on both rails (``equal``: left and right forces equal, the
   check); plots of the left and right contact forces, rail displacements and the soil;
2. the accelerating run (``--speed-range MIN:MAX``, default 20:70 m/s): the same whole vehicle
   on the two-rail variable-speed FMU of TWO_RAIL_CASE (same wheels and observers; ``speed`` an
   input), accelerating at a constant rate from MIN to MAX over the coupled phase, on the
   ``random`` rail profiles of run 1 (common + left/right difference), implicit coupling over the
   8 x 8 compliance, static preloads; plots of the left and right contact forces and rail
   deflections and of the soil against the speed. ``--no-accelerating`` leaves it out.

Both FMUs are built from one receptance table of TWO_RAIL_CASE (``<out>/fmu/table_two_rail.npz``,
cached like the FMUs), whose envelope covers run 1's speed and the speed range's MAX (also with
``--no-accelerating``, so that the fixed-speed FMU's cache does not depend on it).

Coupling: implicit by default (the contact law solved at the end of each step with the FMU's
``rail_free_displacement`` and ``rail_compliance`` outputs; stable at any step). ``--coupling
explicit`` adds the explicit scheme (forces from the previous step's rail displacement) on
purpose: with Hertz contact at dt = 1 ms it is unstable (stability number k_H (c_ii - d_ii) > 2),
and the summary says so.

Cache: ``<out>/fmu/<name>.fmu`` (and the table ``table_two_rail.npz``) with ``<name>.json``
beside it, which holds a SHA-256 fingerprint of what it depends on: the case file's bytes, the
build arguments (the table's envelope among them), the package version and the sources of
every module that changes the kernels or the FMU (the whole package but the command line, the
demo and the vehicle). An FMU (or the table) is rebuilt when the fingerprint differs, when it is
missing or damaged, or with ``--rebuild``; the table is computed only if an FMU is built.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from pathlib import Path

__all__ = ["main", "run", "add_arguments", "ensure_fmu", "ensure_table", "table_envelope", "fingerprint",
           "TWO_RAIL_CASE", "TWO_RAIL_OBSERVERS"]

PACKAGE = Path(__file__).resolve().parent
#: package modules and folders that do not change the FMU (left out of the cache fingerprint)
_NOT_IN_FMU = {"cli", "demo.py", "vehicle", "__main__.py"}
DEFAULT_OUT = "demo-output"
DEFAULT_DURATION = 2.0
FMU_NAME = "track_two_rail.fmu"
SPEED_FMU_NAME = "track_two_rail_speed.fmu"
TABLE_NAME = "table_two_rail.npz"
#: the built-in two-rail case (ships in the wheel; the track and ground of
#: examples/cases/two_rail_default.toml)
TWO_RAIL_CASE = PACKAGE / "data" / "default_two_rail_case.toml"
#: observers (x, y) of the two-rail FMU [m], y from the track centre line (> 0: the left rail's
#: side); one |y| (the table's soil cost grows with each distinct |y|)
TWO_RAIL_OBSERVERS = ((30.0, 7.5), (30.0, -7.5), (50.0, 7.5))
#: the accelerating run: default speed range [m/s] and the top of the demo's speed range (the
#: two-rail Green's function's working memory at 2 s, 1 ms, 8 contacts: 1.3 GiB for MAX = 70 m/s,
#: 2.2 GiB for 120, above the 3 GiB cap beyond ~140)
DEFAULT_SPEED_RANGE = (20.0, 70.0)
MAX_RANGE_SPEED = 120.0
#: the vehicle example holds the static loads for SETTLE s, then ramps the roughness in over RAMP s
SETTLE, RAMP = 0.2, 0.1
MIN_DURATION = SETTLE + RAMP
#: the random roughness is defined for x in [-100, 900] m: the leading wheel (DEFAULT_WHEELS,
#: 20 m at t = 0) must stay below ROUGHNESS_END
ROUGHNESS_END = 900.0
#: simulated time limit at speed 0 (and an upper bound at any speed)
MAX_DURATION = 60.0


def max_duration(speed: float, speed_range=None) -> float:
    """Longest --duration [s] at ``speed`` [m/s] (and, with ``speed_range`` (MIN, MAX), on the
    accelerating run: MIN for the settling phase, then a constant acceleration to MAX at the end):
    the leading wheel stays on the roughness profile."""
    from .fmu.build import DEFAULT_WHEELS
    room = ROUGHNESS_END - 1.0 - max(DEFAULT_WHEELS)
    top = MAX_DURATION if speed <= 0 else min(MAX_DURATION, room / speed)
    if speed_range is not None:
        lo, hi = speed_range
        mean = 0.5 * (lo + hi)        # distance lo SETTLE + mean (T - SETTLE) <= room
        top = min(top, SETTLE + (room - lo * SETTLE) / mean) if mean > 0 else top
    return top


def _case_speed(case_path) -> float:
    from .case import CaseError, load_case
    from .fmu.build import DEFAULT_SPEED
    try:
        c = load_case(case_path).load.speed
    except CaseError:       # the build reports a bad case; the range check needs a speed only
        c = 0.0
    return c if c > 0 else DEFAULT_SPEED


def _check_speed_range(speed_range) -> None:
    """ValueError unless 0 <= MIN < MAX <= MAX_RANGE_SPEED [m/s] (``speed_range`` (MIN, MAX));
    checked with --no-accelerating too: MAX sets the shared table's envelope."""
    lo, hi = speed_range
    if not (0.0 <= lo < hi <= MAX_RANGE_SPEED):
        raise ValueError(f"--speed-range {lo:g}:{hi:g} m/s must satisfy 0 <= MIN < MAX <= "
                         f"{MAX_RANGE_SPEED:g} m/s (the table's and the two-rail Green's function's cost "
                         "grow with MAX)")


def check_options(duration: float, speed: float | None, speed_range=None) -> None:
    """ValueError unless MIN_DURATION < duration <= max_duration(speed, speed_range), speed <= 1000
    m/s and the speed range's MAX <= MAX_RANGE_SPEED (checked before any work); ``speed_range``
    None: no accelerating run."""
    if speed is None:
        speed = _case_speed(TWO_RAIL_CASE)
    if not speed <= 1000.0:
        raise ValueError(f"--speed = {speed:g} m/s is above the demo's limit of 1000 m/s")
    if speed_range is not None:
        _check_speed_range(speed_range)
    top = max_duration(speed, speed_range)
    if not MIN_DURATION < duration <= top:
        where = f"at most {max_duration(speed):.4g} s at {speed:g} m/s"
        if speed_range is not None:
            where += (f", {top:.4g} s accelerating {speed_range[0]:g} -> {speed_range[1]:g} m/s "
                      "(--no-accelerating leaves that run out)")
        raise ValueError(f"--duration = {duration:g} s is outside ({MIN_DURATION:g}, {top:.4g}] s ({where}): "
                         f"the first {SETTLE:g} s hold the static loads and the roughness is ramped in over "
                         f"{RAMP:g} s; the roughness profile ends at x = {ROUGHNESS_END:g} m")


def _positive(text):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not (value > 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return value


def _nonnegative(text):
    value = _positive(text) if text.strip() not in ("0", "0.0") else 0.0
    return value


def add_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The demo's options (shared by ``poro-model demo`` and ``python -m poro_model.demo``)."""
    p.add_argument("--out", default=DEFAULT_OUT, metavar="DIR",
                   help="output folder: plots, summary.json and the cached FMU (default %(default)s)")
    p.add_argument("--duration", type=_positive, default=DEFAULT_DURATION, metavar="T",
                   help=f"simulated time [s] of each run, {MIN_DURATION:g} < T <= min({MAX_DURATION:g}, "
                        f"{ROUGHNESS_END - 1.0 - 20.0:g} m / speed) (29.3 s at the default 30 m/s; 19.6 s "
                        "accelerating 20 -> 70 m/s); default %(default)s; the first 0.2 s hold the static loads")
    p.add_argument("--speed", type=_nonnegative, default=None, metavar="C",
                   help="train speed [m/s] the two-rail FMU is built for, <= 1000 (default: the case's, 30)")
    from .cli.fmu import speed_range_option
    p.add_argument("--speed-range", type=speed_range_option, default=DEFAULT_SPEED_RANGE, metavar="MIN:MAX",
                   help="the accelerating run: from MIN to MAX [m/s] on a variable-speed FMU valid in "
                        f"MIN..MAX, MAX <= {MAX_RANGE_SPEED:g} (default %(default)s)")
    p.add_argument("--no-accelerating", action="store_true", help="leave the accelerating run out")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.add_argument("--rebuild", action="store_true", help="rebuild the FMUs even if the cached ones fit")
    p.add_argument("--coupling", choices=("implicit", "explicit", "both"), default="implicit",
                   help="vehicle-track coupling of the two-rail run (default %(default)s; 'explicit' shows on "
                        "purpose that the explicit scheme is unstable with Hertz contact at the demo's 1 ms step)")
    return p


def _jsonable(value):
    import numpy as np

    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, (tuple, set)):
        return list(value)
    return repr(value)


def fingerprint(case_path, build_kwargs: dict) -> str:
    """SHA-256 of what the FMU depends on (case bytes, build arguments, runtime and builder sources)."""
    from . import __version__
    h = hashlib.sha256()
    h.update(b"poro-model demo fmu v1\0")
    h.update(__version__.encode())
    h.update(b"\0case\0")
    h.update(Path(case_path).read_bytes())
    h.update(b"\0kwargs\0")
    h.update(json.dumps(build_kwargs, sort_keys=True, default=_jsonable).encode())
    sources = [p for p in sorted(PACKAGE.rglob("*")) if p.suffix in (".py", ".c", ".h")
               and p.relative_to(PACKAGE).parts[0] not in _NOT_IN_FMU and "__pycache__" not in p.parts]
    for src in sources:
        h.update(b"\0" + src.relative_to(PACKAGE).as_posix().encode() + b"\0")
        h.update(src.read_bytes())
    return h.hexdigest()


def _damage(fmu: Path) -> str | None:
    """Why a cached FMU (or table, an npz) cannot be used (a zip that does not read back whole),
    or None."""
    import zipfile
    try:
        with zipfile.ZipFile(fmu) as z:
            bad = z.testzip()
            names = set(z.namelist())
    except (OSError, zipfile.BadZipFile, EOFError, ValueError) as exc:
        return f"{type(exc).__name__}: {exc}"
    if bad is not None:
        return f"member {bad} fails its CRC check"
    need = "meta.npy" if fmu.suffix == ".npz" else "modelDescription.xml"
    if need not in names:
        return f"no {need}"
    return None


def table_envelope(speed=None, speed_range=None) -> dict:
    """The shared table's envelope (dict for ``build_case_fmu``): DEFAULT_ENVELOPE with its
    max_speed [m/s] raised to run 1's ``speed`` (None: the case's) and the speed range's MAX
    (None: DEFAULT_SPEED_RANGE)."""
    from .fmu.build import DEFAULT_ENVELOPE
    lo, hi = speed_range or DEFAULT_SPEED_RANGE
    c = _case_speed(TWO_RAIL_CASE) if speed is None else float(speed)
    return dict(DEFAULT_ENVELOPE, max_speed=max(DEFAULT_ENVELOPE["max_speed"], c, float(hi)))


def _cached(path: Path, what: str, case, kwargs: dict, make, rebuild: bool, log) -> tuple[Path, bool, float]:
    """``path`` if its ``<path>.json`` fingerprint (of ``case`` and ``kwargs``) matches and it is
    sound, else made by ``make(part)`` beside it and renamed (never half-written): (path, reused?,
    seconds)."""
    meta = path.with_name(path.name + ".json")
    digest = fingerprint(case, kwargs)
    t0 = time.perf_counter()
    if not rebuild and path.is_file() and meta.is_file():
        try:
            stored = json.loads(meta.read_text()).get("fingerprint")
        except (OSError, ValueError):
            stored = None
        damage = _damage(path) if stored == digest else None
        if stored == digest and damage is None:
            log(f"reusing the {what} {path} (fingerprint matches)")
            return path, True, time.perf_counter() - t0
        if damage:
            log(f"the cached {what} {path} is damaged ({damage}): rebuilding it")
        else:
            log(f"the case or the build changed: rebuilding {path}")
    else:
        log(f"building the {what} of {case} -> {path}" + (" (--rebuild)" if rebuild and path.is_file() else ""))
    path.parent.mkdir(parents=True, exist_ok=True)
    meta.unlink(missing_ok=True)
    part = path.with_name(f".{path.stem}.part{path.suffix}")
    try:
        Path(make(part)).replace(path)
    finally:
        part.unlink(missing_ok=True)
    meta.write_text(json.dumps({"fingerprint": digest, "case": str(case), "build_kwargs": kwargs},
                               indent=2, default=_jsonable))
    return path, False, time.perf_counter() - t0


def ensure_table(out_dir, envelope: dict, *, rebuild=False, log=None, progress=None) -> tuple[Path, bool, float]:
    """The shared receptance table of TWO_RAIL_CASE in ``<out_dir>/fmu/`` for ``envelope`` (see
    :func:`table_envelope`; wheels DEFAULT_WHEELS, offsets of TWO_RAIL_OBSERVERS): (path, reused?,
    seconds)."""
    from .fmu import build as fmu_build
    log = log or (lambda msg: None)
    env = fmu_build.case_envelope(envelope, fmu_build.DEFAULT_WHEELS, TWO_RAIL_OBSERVERS, 0.0)

    def make(part):
        t = fmu_build.case_table(TWO_RAIL_CASE, env, progress=progress, log=log)
        return t.save(part)

    return _cached(Path(out_dir) / "fmu" / TABLE_NAME, "table", TWO_RAIL_CASE, {"envelope": env.as_dict()},
                   make, rebuild, log)


def ensure_fmu(out_dir, *, which="two_rail", speed=None, speed_range=None, rebuild=False, log=None,
               progress=None, envelope=None, table=None) -> tuple[Path, bool, float]:
    """One of the demo's FMUs of TWO_RAIL_CASE in ``<out_dir>/fmu/``: (path, reused?, seconds spent).

    ``which`` = "two_rail": the fixed-speed FMU at ``speed``; "speed": the variable-speed FMU
    valid in ``speed_range``; both with the wheels DEFAULT_WHEELS, the observers
    TWO_RAIL_OBSERVERS and the default 2 s memory (1 s changes the soil at the observers by ~5 %
    of its maximum), from a table of ``envelope`` (default :func:`table_envelope`): ``table()``,
    called only if the FMU is built, gives the path of a shared one; None: the build computes it."""
    from .fmu import build as fmu_build
    from .fmu.build import find_cc, find_zig
    log = log or (lambda msg: None)
    # the native FMU needs a C compiler at build time; without one the demo uses the python runtime
    kwargs = {"wheels": fmu_build.DEFAULT_WHEELS, "observers": TWO_RAIL_OBSERVERS,
              "runtime": "native" if (find_cc() or find_zig()) else "python",
              "envelope": dict(envelope or table_envelope(speed, speed_range))}
    if which == "two_rail":
        name = FMU_NAME
        if speed is not None:
            kwargs["speed"] = float(speed)
    elif which == "speed":
        name = SPEED_FMU_NAME
        kwargs["speed_range"] = tuple(float(v) for v in speed_range)
    else:
        raise ValueError(f"which = {which!r} must be 'two_rail' or 'speed'")

    def make(part):
        kw = dict(kwargs)
        if table is not None:     # the shared table (its envelope is kwargs' envelope)
            kw.pop("envelope")
            kw["table"] = table()
        return fmu_build.build_case_fmu(TWO_RAIL_CASE, part, log=log, progress=progress, **kw)

    return _cached(Path(out_dir) / "fmu" / name, "FMU", TWO_RAIL_CASE, kwargs, make, rebuild, log)


def _check_out_dir(out: Path) -> None:
    """--out: the CLI's output-folder rule (an existing writable folder or a new one in an
    existing writable folder), and its fmu/ cache a folder if it exists (ValueError)."""
    from .cli.common import UsageError, check_output_dir
    try:
        check_output_dir(str(out), "--out")
    except UsageError as exc:
        raise ValueError(str(exc)) from None
    sub = out / "fmu"
    if sub.exists() and not sub.is_dir():
        raise ValueError(f"--out {out}: {sub} exists and is not a directory")


def _speed_range(args):
    return None if getattr(args, "no_accelerating", False) else \
        tuple(getattr(args, "speed_range", None) or DEFAULT_SPEED_RANGE)


def run(args) -> str:
    """Run the demo for parsed arguments (out, duration, speed, speed_range, no_accelerating,
    rebuild, coupling, quiet); returns the summary text.

    Progress goes to stderr; the plots, ``summary.json`` (two-rail run) and ``accelerating.json``
    go to ``args.out``.
    """
    t_start = time.perf_counter()
    if args.speed is not None and not (args.speed >= 0):
        raise ValueError(f"--speed must be >= 0, got {args.speed}")
    speed_range = _speed_range(args)
    check_options(args.duration, args.speed, speed_range)
    _check_speed_range(tuple(getattr(args, "speed_range", None) or DEFAULT_SPEED_RANGE))
    out = Path(args.out)
    _check_out_dir(out)
    quiet = getattr(args, "quiet", False)

    def log(msg):
        if not quiet:
            print(f"[demo] {msg}", file=sys.stderr, flush=True)

    def bar():
        if quiet:
            return None
        from .cli.common import progress as _progress
        return _progress("demo: table chunks")

    from . import vehicle as veh

    couplings = {"implicit": ("implicit",), "explicit": ("explicit",),
                 "both": ("implicit", "explicit")}[getattr(args, "coupling", "implicit")]
    # one table for both FMUs: its envelope covers run 1's speed and the speed range (also with
    # --no-accelerating, so that the fixed-speed FMU's fingerprint does not depend on it)
    table_range = tuple(getattr(args, "speed_range", None) or DEFAULT_SPEED_RANGE)
    envelope = table_envelope(args.speed, table_range)
    shared = {}

    def table():
        if "path" not in shared:
            shared["path"], shared["reused"], shared["seconds"] = ensure_table(
                out, envelope, rebuild=args.rebuild, log=log, progress=bar())
        return shared["path"]

    fmu, reused, t_build = ensure_fmu(out, speed=args.speed, rebuild=args.rebuild, log=log, progress=bar(),
                                      envelope=envelope, table=table)
    log(f"running the full vehicle on two rails ({args.duration:g} s, {' and '.join(couplings)} coupling)")
    report = veh.run_example(fmu, out, duration=args.duration, couplings=couplings, settle=SETTLE, ramp=RAMP,
                             verbose=False)
    lines = [f"poro-model demo: four-axle vehicle on the track-ground FMUs ({out})",
             f"1. the whole vehicle on two rails: {fmu} ({'reused' if reused else 'built'} in {t_build:.1f} s)"]
    v = report.get("vehicle", {})
    if v:
        loads = v["static_wheel_loads_N"]
        lines.append(
            f"  vehicle: car {v['car_mass_kg'] / 1e3:g} t, bogies {v['bogie_mass_kg'] / 1e3:g} t, wheelsets "
            f"{v['wheelset_mass_kg'] / 1e3:g} t; static wheel load {loads[0] / 1e3:.2f} kN "
            f"({len(loads)} wheels, {sum(loads) / 1e3:.1f} kN in all)")
    for case, by_coupling in report["cases"].items():
        for coupling, s in by_coupling.items():
            lines.append(veh.format_summary(s, f"{case} rail profiles / {coupling} coupling"))
    files = list(report["files"])
    if speed_range is not None:
        sfmu, sreused, t_sbuild = ensure_fmu(out, which="speed", speed_range=speed_range, rebuild=args.rebuild,
                                             log=log, progress=bar(), envelope=envelope, table=table)
        lo, hi = speed_range
        log(f"running the full vehicle on two rails accelerating {lo:g} -> {hi:g} m/s ({args.duration:g} s)")
        acc = veh.run_accelerating(sfmu, out, v_start=lo, v_end=hi, duration=args.duration, settle=SETTLE,
                                   ramp=RAMP, verbose=False)
        lines.append(f"2. the whole vehicle on two rails accelerating, on the variable-speed FMU {sfmu} "
                     f"({'reused' if sreused else 'built'} in {t_sbuild:.1f} s)")
        lines.append(veh.format_summary(acc["summary"], f"random rail profiles accelerating {lo:g} -> {hi:g} m/s "
                                        "/ implicit coupling"))
        files += acc["files"]
    if shared:
        lines.append(f"table of both FMUs: {shared['path']} ({'reused' if shared['reused'] else 'computed'} in "
                     f"{shared['seconds']:.1f} s; up to {envelope['max_speed']:g} m/s)")
    lines += [
        "what to look at:",
        "  dynamic factor   the largest wheel-rail contact force over the static wheel load: how much",
        "                   the roughness amplifies the load (1 = none; loss of contact if the minimum is 0)",
        "  left - right     the left and right wheels' force difference: the rails' own roughness (zero",
        "                   with equal profiles: the check)",
        "  max |rail|       the rail deflection under the wheels: the track's stiffness as the vehicle sees it",
        "  max |soil|       the ground vibration at the observers (7.5 m from the track): what neighbours feel",
        "  static rail      the rail deflection under the static wheel loads (the preloaded start)",
        "  the plots        forces, rail and soil displacements on both sides; accelerating_*: the left",
        "                   and right forces and rails and the soil against the speed",
    ]
    lines.append("files:")
    lines += [f"  {p}" for p in files]
    lines.append(f"total {time.perf_counter() - t_start:.1f} s")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = add_arguments(argparse.ArgumentParser(
        prog="poro-model demo", description="Vehicle on the track-ground FMUs of the built-in cases."))
    args = p.parse_args(argv)
    try:
        text = run(args)
    except (ValueError, FileNotFoundError) as exc:
        print(f"poro-model demo: error: {exc}", file=sys.stderr)
        return 2
    print(text)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
