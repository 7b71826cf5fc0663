"""Parameter studies: one command at every point of a grid of case values, one CSV row each.

A study file (TOML)::

    case = "site.toml"            # the case file, relative to the study file
    command = "response"          # response | sweep | critical-speed
    [options]                     # optional, per command: sweep: speeds = "0:300:31"
    [grid]                        # every combination is one task
    speed = [0, 50, 100]          # "speed", "frequency" = load.speed, load.frequency
    "layers[0].permeability" = [1e-9, 1e-7]   # any case key by its dotted name

Every grid point is checked (the case it makes is validated) before any work starts. The
CSV has the columns ``task`` (the grid point's index), the grid keys, the command's scalar
outputs and ``status`` (``ok`` or ``error: <reason>``). It is rewritten atomically (temporary
file + rename) after every finished task, so an interrupted study leaves a valid file; run
again, it keeps the rows with status ok and computes the others. A failed task is retried
twice; if it still fails its row says why (never dropped) and the study reports it.

Local runs use :func:`poro_model.parallel.parallel_map`; with a scheduler address the tasks
go to a Dask distributed cluster (``dask scheduler`` / ``dask worker``; the optional extra
``[cluster]``), with ``retries=2``. Each task is a pure function of its inputs, so both give
the same rows.
"""

from __future__ import annotations

import copy
import csv
import itertools
import math
import os
import re
import tempfile
import tomllib
from dataclasses import dataclass

__all__ = ["Study", "StudyError", "load_study", "run_study", "run_task", "COMMANDS"]

COMMANDS = {
    "response": ("u_max", "x_at_max", "u_origin_re", "u_origin_im", "rail_max", "sleeper_max",
                 "ballast_max"),
    "sweep": ("u_max_at_zero_speed", "u_max_peak", "speed_at_peak", "u_max_normalized_peak"),
    "critical-speed": ("intersection_speed", "intersection_frequency", "peak_speed", "amplification",
                       "rail_static"),
}
_OPTIONS = {"response": (), "sweep": ("speeds",), "critical-speed": ()}
_ALIASES = {"speed": "load.speed", "frequency": "load.frequency"}
_RETRIES = 2
_PART = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+)\])?$")


class StudyError(ValueError):
    """A bad study file or results file; the message is one line."""


@dataclass(frozen=True)
class Study:
    """source: the study file; case_data: the parsed case TOML; command; options (dict);
    keys: the grid keys as written; values: their value lists; case_dir: for relative paths."""

    source: str
    case_data: dict
    command: str
    options: dict
    keys: tuple
    values: tuple

    def points(self) -> list[tuple]:
        return list(itertools.product(*self.values))

    @property
    def columns(self) -> list[str]:
        return ["task", *self.keys, *COMMANDS[self.command], "status"]


def _path(key: str) -> list:
    parts = []
    for part in _ALIASES.get(key, key).split("."):
        m = _PART.match(part)
        if not m:
            raise StudyError(f"grid key {key!r} is not a dotted case key like 'load.speed' or "
                             "'layers[0].permeability'")
        parts.append(m.group(1))
        if m.group(2) is not None:
            parts.append(int(m.group(2)))
    return parts


def _set(data: dict, key: str, value) -> dict:
    """A copy of the case dict with the key at the dotted ``key`` set to ``value``."""
    out = copy.deepcopy(data)
    node = out
    path = _path(key)
    for i, p in enumerate(path[:-1]):
        nxt = path[i + 1]
        if isinstance(p, int):
            if not isinstance(node, list) or p >= len(node):
                raise StudyError(f"grid key {key!r}: the case has no {path[i - 1]}[{p}]")
            node = node[p]
            continue
        if not isinstance(node, dict) or p not in node:
            raise StudyError(f"grid key {key!r}: the case has no table '{p}'")
        node = node[p]
        if isinstance(nxt, int) and not isinstance(node, list):
            raise StudyError(f"grid key {key!r}: '{p}' is not an array of tables")
    last = path[-1]
    if isinstance(last, int) or not isinstance(node, dict):
        raise StudyError(f"grid key {key!r} must name a value, not a table")
    node[last] = value
    return out


def _read_toml(path: str, what: str) -> dict:
    """The TOML document at ``path``; StudyError naming ``what`` if it is missing or unreadable."""
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise StudyError(f"{what} '{path}' does not exist") from None
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise StudyError(f"cannot read {what} '{path}': {exc}") from None


def load_study(path: str) -> Study:
    """Read and validate a study file (every grid point's case is validated)."""
    from .case import CaseError, parse_case

    raw = _read_toml(path, "study file")
    allowed = ("case", "command", "options", "grid")
    for key in raw:
        if key not in allowed:
            raise StudyError(f"unknown key '{key}' in the study file (allowed keys: {', '.join(allowed)})")
    for key in ("case", "command", "grid"):
        if key not in raw:
            raise StudyError(f"missing required key '{key}' in the study file")
    command = raw["command"]
    if command not in COMMANDS:
        raise StudyError(f"command = {command!r} is not one of: {', '.join(COMMANDS)}")
    options = raw.get("options", {})
    if not isinstance(options, dict):
        raise StudyError("[options] must be a table")
    for key in options:
        if key not in _OPTIONS[command]:
            raise StudyError(f"unknown key '{key}' in [options] of command {command!r} "
                             f"(allowed keys: {', '.join(_OPTIONS[command]) or 'none'})")
    if command == "sweep":
        if "speeds" not in options:
            raise StudyError("command 'sweep' needs [options] speeds = \"START:STOP:N\"")
        options = {"speeds": _speeds(options["speeds"])}
    case_path = raw["case"]
    if not isinstance(case_path, str):
        raise StudyError("case must be a string (the case file's path)")
    case_path = os.path.join(os.path.dirname(os.path.abspath(path)), case_path)
    case_data = _read_toml(case_path, "case file")
    grid = raw["grid"]
    if not isinstance(grid, dict) or not grid:
        raise StudyError("[grid] must be a table with at least one key")
    keys, values = [], []
    for key, vals in grid.items():
        if not isinstance(vals, list) or not vals:
            raise StudyError(f"grid key {key!r} must be a non-empty array of values")
        keys.append(key)
        values.append(tuple(vals))
    study = Study(path, case_data, command, options, tuple(keys), tuple(values))
    for point in study.points():
        try:
            parse_case(_point_case(study, point))
        except CaseError as exc:
            where = ", ".join(f"{k} = {v!r}" for k, v in zip(keys, point))
            raise StudyError(f"grid point ({where}): {exc}") from None
    if command == "critical-speed" and "track" not in case_data:
        raise StudyError("command 'critical-speed' needs a case with a [track]")
    return study


def _speeds(text) -> list[float]:
    """START:STOP:N -> N evenly spaced speeds [m/s], both ends included (as ``sweep --speeds``)."""
    parts = str(text).split(":")
    try:
        start, stop, n = float(parts[0]), float(parts[1]), int(parts[2])
        if len(parts) != 3:
            raise ValueError
    except (ValueError, IndexError):
        raise StudyError(f"[options] speeds = {text!r} must be \"START:STOP:N\"") from None
    if not (math.isfinite(start) and math.isfinite(stop)) or start < 0 or stop < start or n < 1 \
            or (n == 1 and start != stop):
        raise StudyError(f"[options] speeds = {text!r}: need 0 <= START <= STOP and N >= 1 (N = 1 only "
                         "with START = STOP)")
    return [start] if n == 1 else [start + (stop - start) * i / (n - 1) for i in range(n)]


def _point_case(study: Study, point) -> dict:
    data = study.case_data
    for key, value in zip(study.keys, point):
        data = _set(data, key, value)
    return data


# --- tasks ----------------------------------------------------------------------------------

def run_task(task) -> dict:
    """One grid point: (case dict, command, options) -> the command's scalar outputs."""
    data, command, options = task
    from .case import parse_case

    case = parse_case(data)
    if command == "response":
        from .response import moving_load_response

        r = moving_load_response(case.ground, case.load, numerics=case.numerics, track=case.track)
        return {"u_max": r.u_max, "x_at_max": r.x_at_max, "u_origin_re": r.u_origin.real,
                "u_origin_im": r.u_origin.imag, "rail_max": r.rail_max, "sleeper_max": r.sleeper_max,
                "ballast_max": r.ballast_max}
    if command == "sweep":
        from .response import sweep

        s = sweep(case.ground, case.load, options["speeds"], numerics=case.numerics, track=case.track, workers=1)
        i = max(range(len(s.u_max)), key=lambda j: s.u_max[j])
        return {"u_max_at_zero_speed": s.u_max_at_zero_speed, "u_max_peak": float(s.u_max[i]),
                "speed_at_peak": float(s.speed[i]), "u_max_normalized_peak": float(s.u_max_normalized[i])}
    from .critical_speed import critical_speed

    out, _, _ = critical_speed(case, workers=1)
    return {"intersection_speed": out["dispersion_intersection"]["speed"],
            "intersection_frequency": out["dispersion_intersection"]["frequency"],
            "peak_speed": out["moving_load_peak"]["speed"],
            "amplification": out["moving_load_peak"]["amplification"], "rail_static": out["rail_static"]}


def _guarded(task):
    """Local worker: the outputs, or the error (so that one failure does not stop the pool)."""
    try:
        return ("ok", run_task(task))
    except Exception as exc:  # reported in the row, retried
        return ("error", f"{type(exc).__name__}: {exc}")


# --- results file ---------------------------------------------------------------------------

def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    return str(value)


def _read_done(path: str, study: Study) -> dict[int, list[str]]:
    """Rows with status ok of an existing results file, by task index (checked against the study)."""
    if not os.path.exists(path):
        return {}
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        return {}
    if rows[0] != study.columns:
        raise StudyError(f"-o {path}: the existing file's columns {rows[0]} are not this study's "
                         f"{study.columns} (choose another file)")
    points = study.points()
    done = {}
    for row in rows[1:]:
        if len(row) != len(study.columns) or row[-1] != "ok":
            continue
        i = int(row[0])
        if i >= len(points) or row[1:1 + len(study.keys)] != [_cell(v) for v in points[i]]:
            raise StudyError(f"-o {path}: row {i} has inputs {row[1:1 + len(study.keys)]} that are not "
                             "this study's grid point (choose another file)")
        done[i] = row
    return done


def _write(path: str, study: Study, rows: dict[int, list[str]]) -> None:
    directory = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".study-", suffix=".csv", dir=directory)
    try:
        with os.fdopen(fd, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(study.columns)
            for i in sorted(rows):
                w.writerow(rows[i])
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _row(study: Study, i: int, point, status: str, outputs: dict | None) -> list[str]:
    outs = [_cell(None if outputs is None else outputs.get(k)) for k in COMMANDS[study.command]]
    return [str(i), *[_cell(v) for v in point], *outs, status]


# --- runners --------------------------------------------------------------------------------

def _local(tasks: dict, workers):
    from .parallel import parallel_map

    pending = dict(tasks)
    for attempt in range(_RETRIES + 1):
        ids = sorted(pending)
        failed = {}
        for j, (status, value) in parallel_map(_guarded, [pending[i] for i in ids], workers):
            i = ids[j]
            if status == "ok":
                yield i, "ok", value
            elif attempt == _RETRIES:
                yield i, f"error: {value} (after {_RETRIES} retries)", None
            else:
                failed[i] = pending[i]
        pending = failed
        if not pending:
            return


def _dask(tasks: dict, address: str):
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise StudyError("--scheduler needs dask.distributed: pip install 'poro-model[cluster]'") from None
    try:
        client = Client(address, timeout=10)
    except Exception as exc:
        raise StudyError(f"--scheduler {address}: cannot connect ({type(exc).__name__}: {exc})") from None
    try:
        ids = sorted(tasks)
        futures = client.map(run_task, [tasks[i] for i in ids], key=[f"poro-study-{i}" for i in ids],
                             retries=_RETRIES, pure=False)
        index = {f.key: i for f, i in zip(futures, ids)}
        for fut in as_completed(futures):
            i = index[fut.key]
            if fut.status == "finished":
                yield i, "ok", fut.result()
            else:
                exc = fut.exception()
                yield i, f"error: {type(exc).__name__}: {exc} (after {_RETRIES} retries)", None
    finally:
        client.close()


def run_study(study: Study, output: str, scheduler: str | None = None, workers: int | None = None,
              log=None) -> dict:
    """Run the study's pending grid points, rewriting ``output`` after each; returns a summary."""
    log = log or (lambda message: None)
    points = study.points()
    rows = _read_done(output, study)
    tasks = {i: (_point_case(study, p), study.command, study.options)
             for i, p in enumerate(points) if i not in rows}
    if rows:
        log(f"study: resuming, {len(rows)} of {len(points)} tasks already in {output}")
    _write(output, study, rows)
    n_failed = 0
    runner = _dask(tasks, scheduler) if scheduler else _local(tasks, workers)
    for done, (i, status, outputs) in enumerate(runner, 1):
        rows[i] = _row(study, i, points[i], status, outputs)
        n_failed += status != "ok"
        _write(output, study, rows)
        log(f"study: {done}/{len(tasks)} tasks done" + (f" ({n_failed} failed)" if n_failed else "")
            + (f": task {i} {status}" if status != "ok" else ""))
    return {"file": output, "tasks": len(points), "computed": len(tasks), "resumed": len(points) - len(tasks),
            "failed": n_failed, "where": scheduler or "local"}

