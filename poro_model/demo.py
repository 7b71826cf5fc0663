"""``poro-model demo``: a four-axle vehicle on the track-ground FMU of the built-in default case.

Builds the co-simulation FMU of ``poro_model.fmu.build.DEFAULT_CASE`` (wheels ``DEFAULT_WHEELS``,
observers ``DEFAULT_OBSERVERS``, the other build settings at their defaults) - or reuses the one
cached in the output folder - then runs the vehicle (:mod:`poro_model.vehicle`: Hertzian contact,
a sinusoidal and a random rail roughness, coupled through fmpy), prints a summary and writes the
plots (PNG) and ``summary.json`` into the output folder.

Coupling: implicit by default (the contact law solved at the end of each step with the FMU's
``rail_free_displacement`` and ``rail_compliance`` outputs; stable at any step). ``--coupling
explicit`` adds the explicit scheme (forces from the previous step's rail displacement) on
purpose: with Hertz contact at dt = 1 ms it is unstable (stability number k_H (c_ii - d_ii) > 2),
and the summary says so.

Cache: ``<out>/fmu/track.fmu`` with ``<out>/fmu/track.fmu.json`` beside it, which holds a SHA-256
fingerprint of what the FMU depends on: the case file's bytes, the build arguments, the package
version and the sources of every module that changes the kernels or the FMU (the whole package
but the command line, the demo and the vehicle). The FMU is rebuilt when the fingerprint
differs, when the FMU is missing or damaged, or with ``--rebuild``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from pathlib import Path

__all__ = ["main", "run", "add_arguments", "ensure_fmu", "fingerprint"]

PACKAGE = Path(__file__).resolve().parent
#: package modules and folders that do not change the FMU (left out of the cache fingerprint)
_NOT_IN_FMU = {"cli", "demo.py", "vehicle", "__main__.py"}
DEFAULT_OUT = "demo-output"
DEFAULT_DURATION = 2.0
FMU_NAME = "track.fmu"
#: the vehicle example holds the static loads for SETTLE s, then ramps the roughness in over RAMP s
SETTLE, RAMP = 0.2, 0.1
MIN_DURATION = SETTLE + RAMP
#: the random roughness is defined for x in [-100, 900] m: the leading wheel (DEFAULT_WHEELS,
#: 20 m at t = 0) must stay below ROUGHNESS_END
ROUGHNESS_END = 900.0
#: simulated time limit at speed 0 (and an upper bound at any speed)
MAX_DURATION = 60.0


def max_duration(speed: float) -> float:
    """Longest --duration [s] at ``speed`` [m/s]: the leading wheel stays on the roughness profile."""
    from .fmu.build import DEFAULT_WHEELS
    if speed <= 0:
        return MAX_DURATION
    return min(MAX_DURATION, (ROUGHNESS_END - 1.0 - max(DEFAULT_WHEELS)) / speed)


def check_options(duration: float, speed: float | None) -> None:
    """ValueError unless MIN_DURATION < duration <= max_duration(speed) and speed is in the table's
    envelope (checked before any work)."""
    from .case import load_case
    from .fmu.build import DEFAULT_CASE, DEFAULT_SPEED
    if speed is None:
        from .case import CaseError
        try:
            c = load_case(DEFAULT_CASE).load.speed
        except CaseError:       # the build reports a bad case; the range check needs a speed only
            c = 0.0
        speed = c if c > 0 else DEFAULT_SPEED
    if not speed <= 1000.0:
        raise ValueError(f"--speed = {speed:g} m/s is above the demo's limit of 1000 m/s")
    top = max_duration(speed)
    if not MIN_DURATION < duration <= top:
        raise ValueError(f"--duration = {duration:g} s is outside ({MIN_DURATION:g}, {top:.4g}] s at "
                         f"{speed:g} m/s: the first {SETTLE:g} s hold the static loads and the roughness is "
                         f"ramped in over {RAMP:g} s; the roughness profile ends at x = {ROUGHNESS_END:g} m")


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
                   help=f"simulated time [s], {MIN_DURATION:g} < T <= min({MAX_DURATION:g}, "
                        f"{ROUGHNESS_END - 1.0 - 20.0:g} m / speed) (29.3 s at the default 30 m/s); "
                        "default %(default)s; the first 0.2 s hold the static loads")
    p.add_argument("--speed", type=_nonnegative, default=None, metavar="C",
                   help="train speed [m/s] the FMU is built for, <= 1000 (default: the case's, 30)")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.add_argument("--rebuild", action="store_true", help="rebuild the FMU even if the cached one fits")
    p.add_argument("--coupling", choices=("implicit", "explicit", "both"), default="implicit",
                   help="vehicle-track coupling (default %(default)s; 'explicit' shows on purpose that "
                        "the explicit scheme is unstable with Hertz contact at the demo's 1 ms step)")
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
    """Why a cached FMU cannot be used (a zip that does not read back whole), or None."""
    import zipfile
    try:
        with zipfile.ZipFile(fmu) as z:
            bad = z.testzip()
            names = set(z.namelist())
    except (OSError, zipfile.BadZipFile, EOFError, ValueError) as exc:
        return f"{type(exc).__name__}: {exc}"
    if bad is not None:
        return f"member {bad} fails its CRC check"
    if "modelDescription.xml" not in names:
        return "no modelDescription.xml"
    return None


def ensure_fmu(out_dir, *, speed=None, rebuild=False, log=None, progress=None):
    """The FMU of the default case in ``<out_dir>/fmu/``: (path, reused?, seconds spent)."""
    from .fmu.build import DEFAULT_CASE, DEFAULT_OBSERVERS, DEFAULT_WHEELS, build_case_fmu
    log = log or (lambda msg: None)
    fmu_dir = Path(out_dir) / "fmu"
    fmu = fmu_dir / FMU_NAME
    meta = fmu_dir / (FMU_NAME + ".json")
    from .fmu.build import find_cc, find_zig
    # the native FMU needs a C compiler at build time; without one the demo uses the python runtime
    kwargs = {"wheels": DEFAULT_WHEELS, "observers": DEFAULT_OBSERVERS,
              "runtime": "native" if (find_cc() or find_zig()) else "python"}
    if speed is not None:
        kwargs["speed"] = float(speed)
    digest = fingerprint(DEFAULT_CASE, kwargs)
    t0 = time.perf_counter()
    if not rebuild and fmu.is_file() and meta.is_file():
        try:
            stored = json.loads(meta.read_text()).get("fingerprint")
        except (OSError, ValueError):
            stored = None
        damage = _damage(fmu) if stored == digest else None
        if stored == digest and damage is None:
            log(f"reusing the FMU {fmu} (fingerprint matches)")
            return fmu, True, time.perf_counter() - t0
        if damage:
            log(f"the cached FMU {fmu} is damaged ({damage}): rebuilding it")
        else:
            log(f"the case or the build changed: rebuilding {fmu}")
    else:
        log(f"building the FMU of the default case {DEFAULT_CASE} -> {fmu}"
            + (" (--rebuild)" if rebuild and fmu.is_file() else ""))
    fmu_dir.mkdir(parents=True, exist_ok=True)
    meta.unlink(missing_ok=True)
    part = fmu_dir / f".{FMU_NAME}.part.fmu"   # built aside, then renamed: never half-written
    try:
        built = Path(build_case_fmu(DEFAULT_CASE, part, log=log, progress=progress, **kwargs))
        built.replace(fmu)
    finally:
        part.unlink(missing_ok=True)
    meta.write_text(json.dumps({"fingerprint": digest, "case": str(DEFAULT_CASE),
                                "build_kwargs": kwargs}, indent=2, default=_jsonable))
    return fmu, False, time.perf_counter() - t0


def _check_out_dir(out: Path) -> None:
    """--out: an existing writable folder or a new one in an existing writable folder."""
    import os
    parent = out.parent if str(out.parent) else Path(".")
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out}: exists and is not a directory")
    where = out if out.exists() else parent
    if not where.is_dir():
        raise ValueError(f"--out {out}: directory {parent} does not exist (it is not created)")
    if not os.access(where, os.W_OK | os.X_OK):
        raise ValueError(f"--out {out}: directory {where} is not writable")
    sub = out / "fmu"
    if sub.exists() and not sub.is_dir():
        raise ValueError(f"--out {out}: {sub} exists and is not a directory")


def run(args) -> str:
    """Run the demo for parsed arguments (out, duration, speed, rebuild); returns the summary text.

    Progress goes to stderr; the plots and ``summary.json`` go to ``args.out``.
    """
    t_start = time.perf_counter()
    if args.speed is not None and not (args.speed >= 0):
        raise ValueError(f"--speed must be >= 0, got {args.speed}")
    check_options(args.duration, args.speed)
    out = Path(args.out)
    _check_out_dir(out)
    quiet = getattr(args, "quiet", False)

    def log(msg):
        if not quiet:
            print(f"[demo] {msg}", file=sys.stderr, flush=True)

    bar = None
    if not quiet:
        from .cli.common import progress as _progress
        bar = _progress("demo: table chunks")

    from . import vehicle as veh

    couplings = {"implicit": ("implicit",), "explicit": ("explicit",),
                 "both": ("implicit", "explicit")}[getattr(args, "coupling", "implicit")]
    fmu, reused, t_build = ensure_fmu(out, speed=args.speed, rebuild=args.rebuild, log=log, progress=bar)
    log(f"running the vehicle ({args.duration:g} s, {' and '.join(couplings)} coupling)")
    report = veh.run_example(fmu, out, duration=args.duration, couplings=couplings, verbose=False)
    lines = [f"poro-model demo: four-axle vehicle (half vehicle, one rail) on {fmu}",
             f"  FMU {'reused' if reused else 'built'} in {t_build:.1f} s"]
    v = report.get("vehicle", {})
    if v:
        lines.append(
            f"  vehicle: car {v['car_mass_kg'] / 1e3:g} t, bogies {v['bogie_mass_kg'] / 1e3:g} t, wheels "
            f"{v['wheel_mass_kg'] / 1e3:g} t (one rail's share); static wheel load "
            f"{v['static_wheel_loads_N'][0] / 1e3:.2f} kN")
    for case, by_coupling in report["cases"].items():
        for coupling, s in by_coupling.items():
            lines.append(veh.format_summary(s, f"{case} roughness / {coupling} coupling"))
    lines += [
        "what to look at:",
        "  dynamic factor   the largest wheel-rail contact force over the static wheel load: how much",
        "                   the roughness amplifies the load (1 = none; loss of contact if the minimum is 0)",
        "  max |rail|       the rail deflection under the wheels: the track's stiffness as the vehicle sees it",
        "  max |soil|       the ground vibration at the observers (7.5 m from the track): what neighbours feel",
        "  the plots        contact forces, rail and soil displacements against time, per roughness case",
    ]
    lines.append("files:")
    lines += [f"  {p}" for p in report["files"]]
    lines.append(f"total {time.perf_counter() - t_start:.1f} s")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = add_arguments(argparse.ArgumentParser(
        prog="poro-model demo", description="Vehicle on the track-ground FMU of the default case."))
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
