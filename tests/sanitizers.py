"""The native FMU runtime under AddressSanitizer and UndefinedBehaviorSanitizer (tests' helper).

A C runtime that writes past an array, reads freed memory or leaks on a refused call can still
return the right numbers: the heap damage shows later, in the host, as a crash far from its cause
("corrupted double-linked list" at exit). These helpers rebuild an FMU's binary from the FMU's
own ``sources/`` with ``-fsanitize=address,undefined`` (UB not recoverable), so that any such
access ends the run with a sanitizer report and a non-zero exit status, and build the C test
host with AddressSanitizer too (the runtime then resolves the sanitizer's symbols from it).
Leaks are checked in the C host (LeakSanitizer at exit: every instance and FMU state the host
made must be freed); a Python host (fmpy) preloads the sanitizer's library and does not check
leaks (the interpreter keeps memory to its exit by design).

Used by the C-host and fuzz tests of each FMU kind (fixed speed, variable speed, one and two
rails): ``sanitizers`` (conftest fixture) is a :class:`Sanitizers`, or the tests skip where
the compiler has no sanitizer runtime.
"""

from __future__ import annotations

import shutil
import subprocess
import zipfile
from dataclasses import dataclass
from pathlib import Path

#: compile flags of the sanitized builds (-O1 keeps the reports' stacks readable)
FLAGS = ["-fsanitize=address,undefined", "-fno-sanitize-recover=undefined", "-fno-omit-frame-pointer",
         "-g", "-O1"]
#: what a sanitizer prints when it finds something
REPORTS = ("ERROR: AddressSanitizer", "ERROR: LeakSanitizer", "runtime error:", "SUMMARY: UndefinedBehavior")
#: environment of a sanitized run: stop at the first report, with its stack
ENV = {"ASAN_OPTIONS": "halt_on_error=1:abort_on_error=0:detect_leaks=1",
       "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1"}
#: the same for a Python host (fmpy), where leaks are not checked
ENV_PYTHON = {"ASAN_OPTIONS": "halt_on_error=1:abort_on_error=0:detect_leaks=0",
              "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1"}


def find_compiler() -> tuple[str, str] | None:
    """(C compiler, path of its libasan.so) when the compiler links a sanitized program, else None."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        return None
    r = subprocess.run([cc, "-print-file-name=libasan.so"], capture_output=True, text=True)
    lib = r.stdout.strip()
    if r.returncode != 0 or not Path(lib).is_file():
        return None
    return cc, lib


@dataclass
class Sanitizers:
    """The compiler, its libasan.so and the C test host (tests/fmu_host.c) built with them."""
    cc: str
    libasan: str
    host: Path

    @classmethod
    def build(cls, directory: Path) -> Sanitizers | None:
        found = find_compiler()
        if found is None:
            return None
        cc, lib = found
        host = directory / "fmu_host_asan"
        src = Path(__file__).resolve().parent / "fmu_host.c"
        r = subprocess.run([cc, "-std=c99", "-Wall", *FLAGS, "-o", str(host), str(src), "-ldl", "-lm"],
                           capture_output=True, text=True)
        if r.returncode != 0:
            return None
        return cls(cc, lib, host)

    def unpack(self, fmu: Path, dest: Path, patch=None) -> Path:
        """Unzip ``fmu`` into ``dest`` and replace its linux binary with a sanitized build of its own
        sources/ (the C files an FMU ships; ``patch``(sources dir) may change them first); returns
        the binary's path."""
        with zipfile.ZipFile(fmu) as z:
            z.extractall(dest)
        so = next((dest / "binaries").glob("*linux*/*.so"))
        src = dest / "sources"
        if patch is not None:
            patch(src)
        sources = sorted(p.name for p in src.glob("*.c"))
        r = subprocess.run([self.cc, "-std=c99", *FLAGS, "-fvisibility=hidden", "-I", ".", "-fPIC", "-shared",
                            "-o", str(so), *sources, "-lm"], cwd=src, capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        return so

    def repack(self, fmu: Path, dest: Path) -> Path:
        """A copy of ``fmu`` at ``dest`` (an .fmu path) whose linux binary is the sanitized build."""
        work = dest.with_suffix(".d")
        self.unpack(fmu, work)
        with zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as z:
            for p in sorted(work.rglob("*")):
                if p.is_file():
                    z.write(p, p.relative_to(work).as_posix())
        return dest

    def run_host(self, fmi: int, so: Path, resources: Path, token: str, nw: int, no: int, *args,
                 env: dict | None = None, timeout: float = 300) -> subprocess.CompletedProcess:
        """The sanitized C host on a sanitized binary, in an empty environment plus ``env``."""
        extra = [f"{k}={v}" for k, v in {**ENV, **(env or {})}.items()]
        return subprocess.run(["env", "-i", *extra, str(self.host), str(fmi), str(so), f"{resources}/", token,
                               str(nw), str(no), *map(str, args)], capture_output=True, text=True,
                              timeout=timeout)

    def python_env(self, base: dict) -> dict:
        """``base`` with the sanitizer's library preloaded, for a Python host of a sanitized FMU."""
        return {**base, **ENV_PYTHON, "LD_PRELOAD": self.libasan}


def assert_clean(r: subprocess.CompletedProcess) -> None:
    """The run ended normally, its own checks passed and no sanitizer reported anything."""
    found = [m for m in REPORTS if m in r.stderr]
    assert not found, f"sanitizer report: {r.stderr[-4000:]}"
    assert r.returncode == 0, f"exit status {r.returncode}: {r.stderr[-2000:]}"
    assert "FAIL" not in r.stdout, r.stdout[-2000:]
