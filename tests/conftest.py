"""Shared test helpers: paths of the repository and its example cases, and a CLI runner."""

from __future__ import annotations

import os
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
