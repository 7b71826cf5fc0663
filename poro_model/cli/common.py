"""What every subcommand shares: the error type, option parsers, JSON and text output."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from typing import Sequence

from ..case import Case, load_case

PROG = "poro-model"
EXIT_USAGE = 2


class UsageError(Exception):
    """Bad command-line input; reported as one line on stderr with exit code 2."""


class Parser(argparse.ArgumentParser):
    """ArgumentParser that raises instead of printing usage and exiting."""

    def error(self, message):  # noqa: D102 - argparse API
        raise UsageError(message)


def add_case_options(p, frequency=True):
    """CASE, --frequency and --json, the options of the solver commands."""
    p.add_argument("case", metavar="CASE", help="case file (TOML), see README 'Case file'")
    if frequency:
        p.add_argument("--frequency", type=nonnegative, metavar="F",
                       help="load frequency f [Hz], >= 0 (0 = constant load); overrides [load] frequency")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


# --- option types --------------------------------------------------------------------------

def finite(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return value


def nonnegative(text: str) -> float:
    value = finite(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return value


def positive(text: str) -> float:
    value = finite(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return value


def number_list(text: str) -> list[float]:
    parts = text.split(",")
    if not text.strip() or any(not p.strip() for p in parts):
        raise argparse.ArgumentTypeError(f"must be a comma-separated list of numbers, got {text!r}")
    out = []
    for p in parts:
        try:
            out.append(finite(p.strip()))
        except argparse.ArgumentTypeError:
            raise argparse.ArgumentTypeError(
                f"must be a comma-separated list of finite numbers, got {text!r} (bad item {p.strip()!r})") from None
    return out


def workers_option(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--workers must be an integer >= 1, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"--workers must be an integer >= 1, got {n}")
    return n


def speeds_option(text: str) -> list[float]:
    """START:STOP:N -> N evenly spaced speeds from START to STOP, both included."""
    parts = text.split(":")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"must be START:STOP:N, got {text!r}")
    try:
        start, stop = (nonnegative(p.strip()) for p in parts[:2])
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



def observers_option(text: str) -> list[tuple[float, float]]:
    out = []
    for item in text.split(","):
        parts = item.split(":")
        if len(parts) != 2:
            raise argparse.ArgumentTypeError(f"observers must be X:Y pairs separated by commas, got {text!r}")
        try:
            out.append((finite(parts[0]), finite(parts[1])))
        except argparse.ArgumentTypeError:
            raise argparse.ArgumentTypeError(f"observers must be X:Y pairs of numbers, got {item!r}") from None
    return out



# --- output helpers --------------------------------------------------------------------------

def real(value):
    """JSON-safe float (non-finite -> null)."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def cplx(value):
    value = complex(value)
    return [real(value.real), real(value.imag)]


def jsonable(obj):
    """Recursively convert numpy scalars/arrays and complex numbers for json.dumps."""
    import numpy as np
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [jsonable(v) for v in obj.tolist()]
    if isinstance(obj, bool) or obj is None or isinstance(obj, str):
        return obj
    if isinstance(obj, complex) or (isinstance(obj, np.complexfloating)):
        return cplx(obj)
    if isinstance(obj, int) or (isinstance(obj, np.integer)):
        return int(obj)
    if isinstance(obj, float) or (isinstance(obj, np.floating)):
        return real(obj)
    return obj


def dumps(obj) -> str:
    return json.dumps(jsonable(obj), allow_nan=False)


def fmt(value, spec="11.4e") -> str:
    if value is None:
        return "-".rjust(int(spec.split(".")[0]))
    return format(float(value), spec)


def text_table(header: Sequence[str], rows: Sequence[Sequence[str]], left: int = 0) -> str:
    """Aligned columns; the first ``left`` columns (text) left-aligned, the others right-aligned."""
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(header)]

    def line(cells):
        return "  ".join(c.ljust(w) if i < left else c.rjust(w)
                         for i, (c, w) in enumerate(zip(cells, widths))).rstrip()

    return "\n".join([line(header)] + [line(r) for r in rows])


def key_values(pairs) -> str:
    width = max(len(k) for k, _ in pairs)
    return "\n".join(f"{k.ljust(width)}  {v}" for k, v in pairs)



def load_case_with_overrides(args) -> Case:
    case = load_case(args.case)
    changes = {}
    if getattr(args, "frequency", None) is not None:
        changes["frequency"] = args.frequency
    if getattr(args, "speed", None) is not None:
        changes["speed"] = args.speed
    return case.with_load(**changes) if changes else case


def method_of(args, case: Case) -> str:
    return args.method or case.numerics.get("method", "auto")


def progress(label: str):
    """progress(done, total) on stderr, when stderr is a terminal (or PORO_MODEL_PROGRESS is set)."""
    def progress(done, total):
        if sys.stderr.isatty() or os.environ.get("PORO_MODEL_PROGRESS"):
            print(f"\r{label}: {done}/{total}", end="\n" if done == total else "",
                  file=sys.stderr, flush=True)
    return progress


