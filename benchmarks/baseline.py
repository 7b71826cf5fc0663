"""Run code against the engine as it was (a pinned commit), side by side with this checkout.

``baseline_path(commit)`` extracts ``poro_model/`` of that commit (``git archive``) once into
a cache directory; ``run_baseline(code, commit)`` runs ``code`` (Python source that prints one
JSON line last) in a subprocess whose ``poro_model`` is that copy, and returns the parsed JSON
with the subprocess's CPU seconds; ``run_checkout(code)`` does the same on this checkout.
The pinned default is b11870a, the engine before the FlexibilityStore and the transforms
split (issue: the engine ten times faster).
"""

import json
import os
import resource
import subprocess
import sys
import tarfile
import tempfile
from io import BytesIO
from pathlib import Path

BASELINE = "b11870a"
REPO = Path(__file__).resolve().parent.parent


def baseline_path(commit: str = BASELINE) -> Path:
    dest = Path(tempfile.gettempdir()) / f"poro-model-baseline-{commit}"
    if not (dest / "poro_model" / "__init__.py").exists():
        blob = subprocess.run(["git", "-C", str(REPO), "archive", commit, "poro_model"],
                              check=True, capture_output=True).stdout
        dest.mkdir(parents=True, exist_ok=True)
        with tarfile.open(fileobj=BytesIO(blob)) as tar:
            tar.extractall(dest, filter="data")
    return dest


def run_baseline(code: str, commit: str = BASELINE) -> dict:
    """``code`` on ``poro_model`` of ``commit``, in a fresh interpreter."""
    return _run(code, baseline_path(commit))


def run_checkout(code: str) -> dict:
    """``code`` on this checkout's ``poro_model``, in a fresh interpreter as the baseline is
    (same imports, same cold caches: a side-by-side pair differs only in the engine)."""
    return _run(code, REPO)


def _run(code: str, pythonpath: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(pythonpath))
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    out = subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True,
                         text=True, cwd=tempfile.gettempdir())
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    res = json.loads(out.stdout.strip().splitlines()[-1])
    res["cpu_seconds_process_tree"] = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return res


def cpu_seconds() -> float:
    """CPU seconds of this process and its finished children."""
    s, c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return s.ru_utime + s.ru_stime + c.ru_utime + c.ru_stime
