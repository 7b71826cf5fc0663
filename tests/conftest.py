"""Shared test helpers: paths of the repository and its example cases, and a CLI runner."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
CASES_DIR = REPO / "examples" / "cases"

# Run the tests against the working tree even when the package is not installed.
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))


@pytest.fixture(scope="session")
def repo_root() -> Path:
    """The repository root."""
    return REPO


@pytest.fixture(scope="session")
def cases_dir() -> Path:
    """examples/cases/."""
    return CASES_DIR


@pytest.fixture(scope="session")
def example_cases() -> list[Path]:
    """All example case files, sorted."""
    return sorted(CASES_DIR.glob("*.toml"))


def run_cli(*args: str, cwd: Path | None = None, timeout: float = 600) -> subprocess.CompletedProcess:
    """Run ``python -m poro_model ARGS`` in a subprocess; returns the CompletedProcess (text)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return subprocess.run([sys.executable, "-m", "poro_model", *map(str, args)],
                          cwd=str(cwd or REPO), env=env, capture_output=True, text=True,
                          timeout=timeout, stdin=subprocess.DEVNULL)


@pytest.fixture(scope="session")
def cli():
    """The :func:`run_cli` helper as a fixture."""
    return run_cli


@pytest.fixture(scope="session")
def small_table_path(tmp_path_factory):
    """A small receptance table of the built-in default case, shared by the table and FMU tests:
    envelope 60 Hz, c <= 30 m/s, spacings <= 10 m, soil offset 5 m, default grid rule."""
    from poro_model.case import load_case
    from poro_model.fmu.build import DEFAULT_CASE
    from poro_model.receptance import Envelope, ReceptanceTable

    case = load_case(DEFAULT_CASE)
    tab = ReceptanceTable.compute(case.ground, case.track, Envelope(60.0, 30.0, 10.0, (5.0,)),
                                  case_text=DEFAULT_CASE.read_text())
    path = tmp_path_factory.mktemp("tables") / "small.npz"
    tab.save(path)
    return path


@pytest.fixture(scope="session")
def host(tmp_path_factory):
    """Our C test host (tests/fmu_host.c), compiled once: it loads an FMU's binary with dlopen
    and drives it without Python."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler")
    exe = tmp_path_factory.mktemp("host") / "fmu_host"
    src = Path(__file__).resolve().parent / "fmu_host.c"
    subprocess.run([cc, "-std=c99", "-O2", "-Wall", "-o", str(exe), str(src), "-ldl", "-lm"], check=True)
    return exe


@pytest.fixture(scope="session")
def sanitizers(tmp_path_factory):
    """tests/sanitizers.py's :class:`Sanitizers`: the C host built with AddressSanitizer, and native
    FMU binaries rebuilt from their own sources with AddressSanitizer and UBSan (skip where the
    compiler has no sanitizer runtime)."""
    from sanitizers import Sanitizers

    s = Sanitizers.build(tmp_path_factory.mktemp("asan"))
    if s is None:
        pytest.skip("the C compiler has no AddressSanitizer runtime")
    return s
