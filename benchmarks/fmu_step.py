"""Cost of one co-simulation step of the track-ground FMU, against a bare pythonfmu FMU.

One step = set the wheel forces (fmi2SetReal) + fmi2DoStep + get the outputs (fmi2GetReal of the
rail, ballast and soil displacements and the rail free displacements; the compliances are
constant and read once). 4 wheels, 2 observers, 2 s of memory at 1 kHz (n_mem = 2000), synthetic
kernels. The bare FMU has the same variables and a do_step that does nothing: its time is the
floor that pythonfmu and the FMI calls cost. Both run in the same process, alternately.
The goal is ours <= 2 x bare.

Two cases of ours: "away" (the train at 30 m/s has left the observers' xi range: the soil adds
nothing; the usual case of a long run) and "soil active" (a standing train over the observers:
every step adds the interpolated soil rows of all 8 observer-wheel pairs; the worst case).
Note: ours reads/writes its variables through leaner accessors than stock pythonfmu's (which the
bare FMU uses); "do_step only" is the in-process cost of ours' do_step itself.

    python benchmarks/fmu_step.py [--steps N] [--repeats R]

Prints the figures and ends with one line holding a JSON object.
"""

import argparse
import ctypes
import json
import statistics
import sys
import tempfile
import time
import uuid
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402

from poro_model.fmu.build import MODEL_OPTIONS, VARIABLES_FILE_NAME, build_fmu, render_slave_source  # noqa: E402
from poro_model.fmu.kernel_file import write_kernel_file  # noqa: E402
from poro_model.fmu.variables import fmu_variables  # noqa: E402

NW, NO, DT, MEMORY_S, SPEED = 4, 2, 1e-3, 2.0, 30.0


def make_kernels(path, speed=SPEED):
    n_mem = int(round(MEMORY_S / DT))
    rng = np.random.default_rng(0)
    A = rng.normal(size=(NW, NW))
    C = (A @ A.T + NW * np.eye(NW)) * 1e-9
    lag = np.arange(n_mem)
    rail = C[None] * (np.exp(-lag / 150.0) * np.cos(0.05 * lag))[:, None, None]
    xi = np.linspace(-40.0, 40.0, 401)
    soil = np.stack([1e-10 * np.exp(-(xi[:, None] / (5.0 + j)) ** 2) * np.exp(-lag / 300.0)[None, :]
                     for j in range(NO)])
    write_kernel_file(path, dict(
        format_version=1, dt=DT, speed=speed, n_mem=n_mem,
        wheel_position=np.array([-12.0, -9.5, 9.5, 12.0]), observer_x=np.array([0.0, 5.0]),
        observer_y=np.array([3.0, 6.0]), rail=rail, ballast=0.4 * rail, soil_xi=xi, soil=soil))
    return n_mem


def variable_names():
    table = fmu_variables(NW, NO)
    params, inputs, outputs = ([v.name for v in table if v.causality == c]
                               for c in ("parameter", "input", "output"))
    return params, inputs, outputs


def build_bare_fmu(out_dir):
    """A plain pythonfmu FMU with the same variables and a trivial do_step."""
    from pythonfmu import FmuBuilder
    name = f"BareTrack_{uuid.uuid4().hex[:12]}"
    params, inputs, outputs = variable_names()
    lines = [
        "from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real",
        "",
        f"class {name}(Fmi2Slave):",
        "    def __init__(self, **kwargs):",
        "        super().__init__(**kwargs)",
    ]
    for n in params + inputs + outputs:
        lines.append(f"        self.{n} = 0.0")
    for n in params:
        lines.append(f"        self.register_variable(Real('{n}', causality=Fmi2Causality.parameter, "
                     "variability=Fmi2Variability.fixed))")
    for n in inputs:
        lines.append(f"        self.register_variable(Real('{n}', causality=Fmi2Causality.input))")
    for n in outputs:
        lines.append(f"        self.register_variable(Real('{n}', causality=Fmi2Causality.output, "
                     "initial=Fmi2Initial.exact))")
    lines += ["", "    def do_step(self, current_time, step_size):", "        return True", ""]
    src_dir = Path(out_dir) / "bare_src"
    src_dir.mkdir()
    script = src_dir / f"{name}.py"
    script.write_text("\n".join(lines))
    path_before = list(sys.path)
    try:
        return FmuBuilder.build_FMU(script, dest=Path(out_dir) / "bare.fmu", **MODEL_OPTIONS)
    finally:
        sys.modules.pop(name, None)
        sys.path[:] = [p for p in sys.path if p in path_before]


class Runner:
    def __init__(self, fmu, name):
        md = read_model_description(fmu)
        vr = {v.name: v.valueReference for v in md.modelVariables}
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu),
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        _, inputs, outputs = variable_names()
        per_step = [n for n in outputs if not n.startswith("rail_compliance")]
        self.vr_in = (ctypes.c_uint * NW)(*[vr[n] for n in inputs])
        self.vr_out = (ctypes.c_uint * len(per_step))(*[vr[n] for n in per_step])
        self.n_out = len(per_step)
        self.values_in = (ctypes.c_double * NW)()
        self.values_out = (ctypes.c_double * self.n_out)()
        self.compliance = self.fmu.getReal([vr[n] for n in outputs if n.startswith("rail_compliance")])
        self.t = 0.0
        self.rng = np.random.default_rng(1)

    def run(self, n):
        f = self.fmu
        c = f.component
        set_real, do_step, get_real = f.fmi2SetReal, f.fmi2DoStep, f.fmi2GetReal
        vin, vout, xin, xout, nout = self.vr_in, self.vr_out, self.values_in, self.values_out, self.n_out
        forces = (6e4 + 1e4 * self.rng.normal(size=(n, NW))).tolist()
        t = self.t
        t_start = time.perf_counter()
        for k in range(n):
            xin[:] = forces[k]
            set_real(c, vin, NW, xin)
            do_step(c, t, DT, 1)
            get_real(c, vout, nout, xout)
            t += DT
        seconds = time.perf_counter() - t_start
        self.t = t
        return seconds / n * 1e6

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def do_step_only(kernels_npz):
    """In-process cost of ours' do_step (no FMI layer), wheels away from the observers."""
    name = f"BenchDirect_{uuid.uuid4().hex[:12]}"
    with tempfile.TemporaryDirectory(prefix="fmu_step_direct_") as d:
        d = Path(d)
        (d / f"{name}.py").write_text(render_slave_source(name))
        (d / "kernels.npz").write_bytes(Path(kernels_npz).read_bytes())
        (d / VARIABLES_FILE_NAME).write_text(json.dumps(
            {"variables": [v.as_dict() for v in fmu_variables(NW, NO)]}))
        sys.path.insert(0, str(d))
        try:
            mod = __import__(name)
            slave = getattr(mod, name)(instance_name="direct", resources=str(d))
            slave.exit_initialization_mode()
            t = 0.0
            for _ in range(3000):
                slave.do_step(t, DT)
                t += DT
            n = 20000
            t_start = time.perf_counter()
            for _ in range(n):
                slave.do_step(t, DT)
                t += DT
            return (time.perf_counter() - t_start) / n * 1e6
        finally:
            sys.path.remove(str(d))
            sys.modules.pop(name, None)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000, help="timed steps per repeat")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="fmu_step_") as tmp:
        tmp = Path(tmp)
        n_mem = make_kernels(tmp / "kernels.npz")
        make_kernels(tmp / "standing.npz", speed=0.0)
        t0 = time.perf_counter()
        ours_fmu = build_fmu(tmp / "kernels.npz", tmp / "track.fmu", model_name="BenchTrack")
        build_s = time.perf_counter() - t0
        standing_fmu = build_fmu(tmp / "standing.npz", tmp / "standing.fmu", model_name="BenchStanding")
        bare_fmu = build_bare_fmu(tmp)
        ours, bare = Runner(ours_fmu, "ours"), Runner(bare_fmu, "bare")
        active = Runner(standing_fmu, "active")
        ours.run(3000)   # warm-up; then the wheels have left the observers' xi range (2 s)
        bare.run(3000)
        active.run(3000)
        t_ours, t_bare, t_active = [], [], []
        for _ in range(args.repeats):
            t_ours.append(ours.run(args.steps))
            t_bare.append(bare.run(args.steps))
            t_active.append(active.run(max(1000, args.steps // 4)))
        ours.close()
        bare.close()
        active.close()
        do_step_us = do_step_only(tmp / "kernels.npz")
    us_ours, us_bare, us_active = (statistics.median(t) for t in (t_ours, t_bare, t_active))
    ratio, ratio_active = us_ours / us_bare, us_active / us_bare
    print(f"track-ground FMU step: {NW} wheels, {NO} observers, n_mem = {n_mem} "
          f"({MEMORY_S:g} s at {1 / DT:g} Hz), {args.repeats} x {args.steps} steps")
    print("  per step = fmi2SetReal(4 forces) + fmi2DoStep + fmi2GetReal(14 outputs)")
    print(f"  ours, away        : {us_ours:8.2f} us/step  (runs: {', '.join(f'{x:.2f}' for x in t_ours)})")
    print(f"  ours, soil active : {us_active:8.2f} us/step  (runs: {', '.join(f'{x:.2f}' for x in t_active)})")
    print(f"  bare              : {us_bare:8.2f} us/step  (runs: {', '.join(f'{x:.2f}' for x in t_bare)})")
    print(f"  ratio ours/bare = {ratio:.2f} away, {ratio_active:.2f} soil active  (goal <= 2)")
    print(f"  ours' do_step only (in process, away): {do_step_us:.2f} us; build {build_s:.2f} s")
    print(json.dumps({
        "us_per_step": round(us_ours, 3), "bare_us_per_step": round(us_bare, 3),
        "ratio": round(ratio, 3), "goal_ratio": 2.0, "goal_met": ratio <= 2.0,
        "soil_active_us_per_step": round(us_active, 3), "soil_active_ratio": round(ratio_active, 3),
        "soil_active_goal_met": ratio_active <= 2.0, "do_step_only_us": round(do_step_us, 3),
        "n_wheels": NW, "n_observers": NO,
        "n_mem": n_mem, "dt": DT, "steps": args.steps, "repeats": args.repeats,
        "build_seconds": round(build_s, 3),
    }))


if __name__ == "__main__":
    main()
