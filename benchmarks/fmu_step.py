"""Cost of one co-simulation step: the native FMU vs the pythonfmu FMU vs a trivial C FMU, in one C host.

One step = fmi2SetReal(4 wheel forces) + fmi2DoStep + fmi2GetReal(rail, ballast, soil and free rail
displacements: 14 outputs). 4 wheels, 2 observers, 2 s of memory at 1 kHz (n_mem = 2000),
synthetic kernels written with ``write_kernel_file`` (float32, trimmed at the default tolerance).
All three FMUs run in the same C host (tests/fmu_host.c, compiled here with the system cc), one
after the other, alternately over the repeats:

* native: the C runtime (poro_fmu.c) of ``build_fmu(..., runtime="native")``;
* python: the pythonfmu FMU of the same kernel file (the host preloads libpython and points
  PYTHONPATH at this interpreter's site-packages, which a C host needs for pythonfmu);
* trivial: benchmarks/trivial_fmu.c, the same value references and an empty doStep (the floor:
  the cost of the FMI calls themselves).

Two phases: "passage" (the first steps: every wheel is inside both observers' soil xi range, so
every step adds the interpolated soil rows of all 8 observer-wheel pairs) and "away" (after
3000 steps the wheels have left the xi range: rail and ballast only).
Goals (issue 10): native <= 0.2 x python, native <= 3 x trivial, in both phases.

    python benchmarks/fmu_step.py [--repeats R]

Prints the figures, the machine (lscpu model, load average) and ends with one JSON line.
"""

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import sysconfig
import tempfile
import zipfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from fmpy import read_model_description  # noqa: E402

from poro_model.fmu.build import build_fmu  # noqa: E402
from poro_model.fmu.kernel_file import load_kernels, write_kernel_file  # noqa: E402

NW, NO, DT, MEMORY_S, SPEED = 4, 2, 1e-3, 2.0, 30.0
STEPS = {"native": 4000, "python": 1500, "trivial": 200000}


def make_kernels(path):
    n_mem = int(round(MEMORY_S / DT))
    rng = np.random.default_rng(0)
    A = rng.normal(size=(NW, NW))
    C = (A @ A.T + NW * np.eye(NW)) * 1e-9
    lag = np.arange(n_mem)
    rail = C[None] * (np.exp(-lag / 150.0) * np.cos(0.05 * lag))[:, None, None]
    xi = np.linspace(-40.0, 40.0, 401)
    soil = np.stack([1e-10 * np.exp(-(xi[:, None] / (15.0 + j)) ** 2) * np.exp(-lag / 300.0)[None, :]
                     for j in range(NO)])
    write_kernel_file(path, dict(
        dt=DT, speed=SPEED, n_mem=n_mem, wheel_position=np.array([-12.0, -9.5, 9.5, 12.0]),
        observer_x=np.array([0.0, 5.0]), observer_y=np.array([3.0, 6.0]), rail=rail, ballast=0.4 * rail,
        soil_xi=xi, soil=soil))
    return n_mem


def machine():
    model = "unknown"
    try:
        for line in subprocess.run(["lscpu"], capture_output=True, text=True).stdout.splitlines():
            if line.startswith("Model name:"):
                model = line.split(":", 1)[1].strip()
    except OSError:
        pass
    return model, os.cpu_count()


def unpack(fmu, dest):
    with zipfile.ZipFile(fmu) as z:
        z.extractall(dest)
    md = read_model_description(fmu)
    return next((Path(dest) / "binaries" / "linux64").glob("*.so")), Path(dest) / "resources", md.guid


def python_env():
    """What a C host needs to run the pythonfmu FMU: libpython preloaded, site-packages on the path."""
    libdir, soname = sysconfig.get_config_var("LIBDIR"), sysconfig.get_config_var("INSTSONAME")
    lib = Path(libdir) / soname
    if not lib.exists():
        return None
    site = [p for p in sys.path if p.endswith("site-packages")]
    return {"LD_PRELOAD": str(lib), "PYTHONPATH": os.pathsep.join([str(ROOT), *site]),
            "PYTHONHOME": sys.base_prefix}


def bench(host, lib, res, token, n, skip, env):
    r = subprocess.run([str(host), "2", str(lib), f"{res}/", token, str(NW), str(NO), "bench", str(n), str(skip)],
                       capture_output=True, text=True, env=env, timeout=600)
    if r.returncode != 0:
        raise RuntimeError(f"host failed on {lib}: {r.stderr[-2000:]}")
    return float(r.stdout.split()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        sys.exit("fmu_step: needs a C compiler (cc)")
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="fmu_step_") as tmp:
        tmp = Path(tmp)
        n_mem = make_kernels(tmp / "k.bin")
        k = load_kernels(tmp / "k.bin")
        host = tmp / "fmu_host"
        subprocess.run([cc, "-std=c99", "-O2", "-o", str(host), str(ROOT / "tests" / "fmu_host.c"), "-ldl", "-lm"],
                       check=True)
        trivial = tmp / "trivial.so"
        subprocess.run([cc, "-std=c99", "-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-o", str(trivial),
                        str(ROOT / "benchmarks" / "trivial_fmu.c")], check=True)
        fmus = {rt: build_fmu(tmp / "k.bin", tmp / f"{rt}.fmu", runtime=rt, platforms=["x86_64-linux"])
                for rt in ("native", "python")}
        targets = {}
        for rt, fmu in fmus.items():
            targets[rt] = unpack(fmu, tmp / rt)
        targets["trivial"] = (trivial, tmp, "none")
        envs = {"native": {}, "trivial": {}, "python": python_env()}
        if envs["python"] is None:
            sys.exit("fmu_step: libpython not found; the python FMU cannot run in a C host")
        phases = {"passage": 0, "away": 3000}
        times = {(rt, ph): [] for rt in targets for ph in phases}
        for _ in range(args.repeats):
            for rt, (lib, res, token) in targets.items():
                for ph, skip in phases.items():
                    times[rt, ph].append(bench(host, lib, res, token, STEPS[rt], skip, envs[rt]))
    load_after = os.getloadavg()
    us = {key: statistics.median(v) for key, v in times.items()}
    model, ncpu = machine()
    print(f"FMU step: {NW} wheels, {NO} observers, n_mem = {n_mem} ({MEMORY_S:g} s at {1 / DT:g} Hz; stored "
          f"rail/ballast lags {k.n_track}), median of {args.repeats} runs, one C host")
    print("  step = fmi2SetReal(4 forces) + fmi2DoStep + fmi2GetReal(14 outputs)")
    print(f"  machine: {model}, {ncpu} CPUs; load average {load_before[0]:.2f} before, {load_after[0]:.2f} after")
    for ph in phases:
        print(f"  {ph:8s}: native {us['native', ph]:9.2f} us   python {us['python', ph]:9.2f} us   "
              f"trivial {us['trivial', ph]:7.3f} us   native/python {us['native', ph] / us['python', ph]:.3f}   "
              f"native/trivial {us['native', ph] / us['trivial', ph]:.1f}")
        print(f"            runs: native {times['native', ph]}, python {times['python', ph]}")
    result = {"machine": model, "cpus": ncpu, "load_before": round(load_before[0], 2),
              "load_after": round(load_after[0], 2), "n_wheels": NW, "n_observers": NO, "n_mem": n_mem,
              "dt": DT, "repeats": args.repeats}
    for ph in phases:
        r_py = us["native", ph] / us["python", ph]
        r_tr = us["native", ph] / us["trivial", ph]
        result[ph] = {"native_us": round(us["native", ph], 3), "python_us": round(us["python", ph], 3),
                      "trivial_us": round(us["trivial", ph], 4), "native_over_python": round(r_py, 4),
                      "native_over_trivial": round(r_tr, 2), "goal_python_met": r_py <= 0.2,
                      "goal_trivial_met": r_tr <= 3.0}
    print(json.dumps(result))


if __name__ == "__main__":
    main()
