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

Variable speed (issue 11; ``--variable-speed`` only / ``--fixed-only`` to skip it): the FMU
whose speed is an input (kernel format v3) against the fixed-speed FMU of the same real table
(the built-in default case: Biot layer, table 60 Hz, c <= 30 m/s, spacings <= 20 m, offset
7.5 m), 4 wheels, 2 observers, 1 s memory at 1 kHz, in the same C host: fixed at 20 m/s; variable
in [10, 30] m/s with the host's speed history c(n) = 10 + 20 (1 - cos(0.004 n)) / 2. Prints the
step costs (native and python), their ratios (goal: variable <= 2 x fixed, native), the kernel
file sizes and the kernel build times.

    python benchmarks/fmu_step.py [--repeats R] [--variable-speed | --fixed-only]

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


VS = {"wheels": (20.0, 17.5, 2.5, 0.0), "observers": ((30.0, 7.5), (50.0, 7.5)), "memory": 1.0, "speed": 20.0,
      "range": (10.0, 30.0), "steps": {"native": 2000, "python": 300}}


def variable_speed(host, tmp, repeats):
    """The variable-speed FMU against the fixed-speed FMU of one real table (module docstring)."""
    import time

    from poro_model.case import load_case
    from poro_model.fmu.build import DEFAULT_CASE
    from poro_model.fmu.kernel_file import make_kernels as make_fixed
    from poro_model.fmu.kernel_file import make_variable_speed_kernels
    from poro_model.receptance import Envelope, ReceptanceTable

    case = load_case(DEFAULT_CASE)
    t0 = time.perf_counter()
    table = ReceptanceTable.compute(case.ground, case.track, Envelope(60.0, 30.0, 20.0, (7.5,)), workers=1)
    t_table = time.perf_counter() - t0
    build, size, info = {}, {}, {}
    t0 = time.perf_counter()
    arrays, _ = make_fixed(table, VS["speed"], DT, VS["wheels"], VS["observers"], VS["memory"])
    write_kernel_file(tmp / "fixed.bin", arrays)
    build["fixed"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    arrays, vinfo = make_variable_speed_kernels(table, VS["range"], DT, VS["wheels"], VS["observers"], VS["memory"])
    write_kernel_file(tmp / "variable.bin", arrays)
    build["variable"] = time.perf_counter() - t0
    del arrays
    kv = load_kernels(tmp / "variable.bin")
    info = {"n_track": kv.n_track, "band_width": kv.rail.shape[2], "xi_step": kv.xi_step, "order": kv.n_order - 1,
            "period_factor": vinfo["grid"].period_factor, "soil_n_xi": kv.n_xs}
    targets = {}
    for kind in ("fixed", "variable"):
        size[kind] = (tmp / f"{kind}.bin").stat().st_size
        for rt in ("native", "python"):
            fmu = build_fmu(tmp / f"{kind}.bin", tmp / f"{kind}_{rt}.fmu", runtime=rt, platforms=["x86_64-linux"])
            targets[kind, rt] = unpack(fmu, tmp / f"{kind}_{rt}")
    envs = {"native": {}, "python": python_env()}
    speed_env = {"FMU_HOST_SPEED": f"{VS['range'][0]:g}:{VS['range'][1]:g}"}
    times = {key: [] for key in targets}
    for _ in range(repeats):
        for (kind, rt), (lib, res, token) in targets.items():
            env = {**envs[rt], **(speed_env if kind == "variable" else {})}
            times[kind, rt].append(bench(host, lib, res, token, VS["steps"][rt], 0, env))
    us = {key: statistics.median(v) for key, v in times.items()}
    n_mem = int(round(VS["memory"] / DT))
    print(f"Variable speed vs fixed speed: default case (table {t_table:.1f} s), {len(VS['wheels'])} wheels, "
          f"{len(VS['observers'])} observers, n_mem = {n_mem}, speed {VS['speed']:g} m/s vs input in "
          f"[{VS['range'][0]:g}, {VS['range'][1]:g}] m/s; median of {repeats} runs, one C host")
    print(f"  v3 kernels: {info['n_track']} track lags, band up to {info['band_width']} nodes of "
          f"{info['xi_step']:.3g} m, series order {info['order']}, soil {info['soil_n_xi']} xi nodes, period "
          f"{info['period_factor']:.1f} x memory")
    for rt in ("native", "python"):
        print(f"  {rt:7s}: fixed {us['fixed', rt]:9.2f} us   variable {us['variable', rt]:9.2f} us   "
              f"variable/fixed {us['variable', rt] / us['fixed', rt]:.2f}   runs fixed {times['fixed', rt]}, "
              f"variable {times['variable', rt]}")
    print(f"  kernel file: fixed {size['fixed'] / 1e6:.2f} MB, variable {size['variable'] / 1e6:.2f} MB "
          f"(x{size['variable'] / size['fixed']:.2f}); build: fixed {build['fixed']:.1f} s, variable "
          f"{build['variable']:.1f} s (x{build['variable'] / build['fixed']:.2f})")
    ratio = us["variable", "native"] / us["fixed", "native"]
    return {"n_mem": n_mem, "speed_range": list(VS["range"]), **info,
            **{f"{kind}_{rt}_us": round(us[kind, rt], 3) for kind, rt in us},
            "native_variable_over_fixed": round(ratio, 3),
            "python_variable_over_fixed": round(us["variable", "python"] / us["fixed", "python"], 3),
            "goal_native_2x_met": ratio <= 2.0, "kernel_bytes_fixed": size["fixed"],
            "kernel_bytes_variable": size["variable"], "build_s_fixed": round(build["fixed"], 2),
            "build_s_variable": round(build["variable"], 2)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    which = ap.add_mutually_exclusive_group()
    which.add_argument("--variable-speed", action="store_true", help="only the variable-speed comparison")
    which.add_argument("--fixed-only", action="store_true", help="skip the variable-speed comparison")
    args = ap.parse_args(argv)
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        sys.exit("fmu_step: needs a C compiler (cc)")
    if python_env() is None:
        sys.exit("fmu_step: libpython not found; the python FMU cannot run in a C host")
    if args.variable_speed:
        with tempfile.TemporaryDirectory(prefix="fmu_step_") as tmp:
            tmp = Path(tmp)
            host = tmp / "fmu_host"
            subprocess.run([cc, "-std=c99", "-O2", "-o", str(host), str(ROOT / "tests" / "fmu_host.c"), "-ldl",
                            "-lm"], check=True)
            load_before = os.getloadavg()
            vs = variable_speed(host, tmp, args.repeats)
            load_after = os.getloadavg()
        model, ncpu = machine()
        print(f"  machine: {model}, {ncpu} CPUs; load average {load_before[0]:.2f} before, {load_after[0]:.2f} after")
        print(json.dumps({"machine": model, "cpus": ncpu, "load_before": round(load_before[0], 2),
                          "load_after": round(load_after[0], 2), "variable_speed": vs}))
        return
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
        vs = None if args.fixed_only else variable_speed(host, tmp, args.repeats)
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
    if vs is not None:
        result["variable_speed"] = vs
    print(json.dumps(result))


if __name__ == "__main__":
    main()
