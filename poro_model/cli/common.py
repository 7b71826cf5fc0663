"""What every subcommand shares: the error type, option parsers, JSON and text output."""

from __future__ import annotations

import argparse
import contextlib
import glob
import json
import math
import os
import shutil
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Sequence

from ..case import Case, load_case

PROG = "poro-model"
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
#: stated limits of the options (README, 'Error contract')
MAX_SPEEDS = 10000          # sweep --speeds N: each speed is one full solve
MAX_LIST = 10000            # items of a comma-separated list (--x, --frequency, --wheels, ...)


class UsageError(Exception):
    """Bad command-line input; reported as one line on stderr with exit code 2."""


class Parser(argparse.ArgumentParser):
    """ArgumentParser that raises instead of printing usage and exiting."""

    def error(self, message):  # noqa: D102 - argparse API
        raise UsageError(message)


def add_case_options(p, frequency=True) -> argparse.ArgumentParser:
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
    if len(parts) > MAX_LIST:
        raise argparse.ArgumentTypeError(f"has {len(parts)} items, more than the limit of {MAX_LIST}")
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
    if not n_text.isdigit() or int(n_text[:20]) < 1:
        raise argparse.ArgumentTypeError(f"N must be an integer >= 1, got {parts[2][:30]!r} (in {text[:60]!r})")
    if len(n_text) > 6 or int(n_text) > MAX_SPEEDS:
        shown = n_text if len(n_text) <= 25 else f"{n_text[:6]}...({len(n_text)} digits)"
        raise argparse.ArgumentTypeError(
            f"N = {shown} speeds exceeds the limit of {MAX_SPEEDS}: each speed is one full solve "
            "(seconds to minutes each)")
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
    if text.count(",") >= MAX_LIST:
        raise argparse.ArgumentTypeError(f"more than the limit of {MAX_LIST} observers")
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

def real(value) -> float | None:
    """JSON-safe float (non-finite -> null)."""
    if value is None:
        return None
    value = float(value) + 0.0   # + 0.0: no negative zero
    return value if math.isfinite(value) else None


def cplx(value) -> list:
    value = complex(value)
    return [real(value.real), real(value.imag)]


def jsonable(obj) -> object:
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

    def line(cells) -> str:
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


def add_run_options(p, large=True) -> None:
    """--quiet (and --allow-large) of the commands that do long work."""
    p.add_argument("--quiet", action="store_true",
                   help="no progress on stderr (also quiet when --json output goes to a pipe)")
    if large:
        p.add_argument("--allow-large", action="store_true",
                       help="lift the work-size limits (README 'Error contract'); the hard limits stay")


def quiet(args) -> bool:
    """No progress with --quiet, or when --json output goes to a pipe or file."""
    return bool(getattr(args, "quiet", False)) or (bool(getattr(args, "json", False))
                                                   and not sys.stdout.isatty())


def progress(label: str, args=None) -> Callable[[int, int], None] | None:
    """A progress(done, total) callback drawing a tqdm bar on stderr, or None when quiet."""
    if args is not None and quiet(args):
        return None
    from tqdm import tqdm

    bar = {}

    def update(done, total) -> None:
        if "bar" not in bar:
            bar["bar"] = tqdm(total=total, desc=label, file=sys.stderr, leave=False, mininterval=1.0,
                              dynamic_ncols=True)
        b = bar["bar"]
        b.update(done - b.n)
        if done >= total:
            b.close()
    return update


def stage(args, message: str) -> None:
    """One line on stderr before a long step (none when quiet)."""
    if not quiet(args):
        print(f"{PROG}: {message}", file=sys.stderr, flush=True)


# --- warnings --------------------------------------------------------------------------------

def warn(out: dict, message: str) -> None:
    """A suspect answer: one line on stderr and an entry in the JSON 'warnings' list."""
    message = " ".join(str(message).split())
    out.setdefault("warnings", []).append(message)
    print(f"{PROG}: warning: {message}", file=sys.stderr, flush=True)


# --- output paths: one rule for every command, checked before any work ---------------------

def check_output_file(path: str, option: str, suffix: str | None = None) -> Path:
    """The file an option names, checked before any work: not a directory, its folder exists
    (it is never created) and is writable, an existing file is a writable regular file (it is
    replaced at the end, atomically), and the name ends with ``suffix``."""
    p = Path(path)
    if p.is_dir():
        raise UsageError(f"{option} {path}: is a directory (give a file name)")
    if suffix is not None and p.suffix != suffix:
        raise UsageError(f"{option} {path}: the file name must end with {suffix}")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise UsageError(f"{option} {path}: directory {parent} does not exist (it is not created)")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UsageError(f"{option} {path}: directory {parent} is not writable")
    if p.exists() and (not p.is_file() or not os.access(p, os.W_OK)):
        raise UsageError(f"{option} {path}: exists and is not a writable file")
    return p


def check_output_dir(path: str, option: str) -> Path:
    """A folder an option names: an existing writable folder, or a new one in an existing
    writable folder (created by the command, the one thing it creates)."""
    p = Path(path)
    if p.exists():
        if not p.is_dir():
            raise UsageError(f"{option} {path}: exists and is not a directory")
        if not os.access(p, os.W_OK | os.X_OK):
            raise UsageError(f"{option} {path}: directory is not writable")
        return p
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise UsageError(f"{option} {path}: directory {parent} does not exist (it is not created)")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UsageError(f"{option} {path}: directory {parent} is not writable")
    return p


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:   # exists, another user's
        return True
    return True


def _remove_stale_parts(path: Path) -> None:
    """Remove the part folders of ``path`` whose writer is gone (a SIGKILL cannot be caught, so
    the writer's own clean-up never ran): ``.<name>.<pid>.<random>.part`` with a dead pid."""
    for d in path.parent.glob(f".{glob.escape(path.name)}.*.part"):
        pid = d.name[len(path.name) + 2:].split(".", 1)[0]
        if d.is_dir() and pid.isdigit() and not _pid_alive(int(pid)):
            shutil.rmtree(d, ignore_errors=True)


@contextlib.contextmanager
def atomic_output(path: Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path``, on any error
    (Ctrl-C included) it is removed: nothing half-written is left. A part folder left by a
    writer that was killed (SIGKILL) is removed by the next write of the same path."""
    path = Path(path)
    _remove_stale_parts(path)
    tmpdir = Path(tempfile.mkdtemp(prefix=f".{path.name}.{os.getpid()}.", suffix=".part",
                                   dir=path.parent))
    try:
        tmp = tmpdir / path.name
        yield tmp
        os.replace(tmp, path)
    finally:
        shutil.rmtree(tmpdir, ignore_errors=True)


