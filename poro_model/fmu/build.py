"""Build the FMI 2.0 co-simulation FMU of the track-ground system.

case file -> receptance table -> zero-order-hold kernels for one speed, step and wheel/observer
layout (:mod:`poro_model.fmu.kernel_file`) -> FMU. The FMU's run time is the pythonfmu slave of
``poro_model/fmu/runtime/slave_template.py`` (numpy only, never the solver); its physics is the
kernel file ``kernels.npz`` and its interface the variable table ``variables.json``
(:mod:`poro_model.fmu.variables`), both in its resources.

The built-in default case (``DEFAULT_CASE``) is the seed paper's section 4.2 track on its
18 m Biot layer (K = 1e-9 m3 s/kg) with a small-strain soil loss factor of 0.03 added: the
seed gives no skeleton damping, and the nearly undamped soil makes the (kx, Omega) table
ridges narrower than any practical grid (README, 'Receptance tables: accuracy').

Each build renders the slave into one self-contained module whose name (= class name = model
identifier = binary name) is unique, so that several FMUs can be loaded in one process.
"""

from __future__ import annotations

import json
import re
import shutil
import sys
import tempfile
import time
import uuid
from importlib import resources
from pathlib import Path

import numpy as np

from .kernel_file import KERNEL_FILE_NAME, load_kernels, make_kernels, write_kernel_file
from .variables import fmu_variables

__all__ = ["DEFAULT_CASE", "DEFAULT_WHEELS", "DEFAULT_OBSERVERS", "DEFAULT_SPEED", "DEFAULT_ENVELOPE",
           "build_fmu", "build_case_fmu", "runtime_source", "VARIABLES_FILE_NAME"]

DEFAULT_CASE = Path(__file__).resolve().parent.parent / "data" / "default_track_case.toml"
#: wheel positions along the track at t = 0 [m]: two bogies (2.5 m wheelbase, 17.5 m apart)
DEFAULT_WHEELS = (20.0, 17.5, 2.5, 0.0)
#: fixed observers (x, y) on the ground surface [m]
DEFAULT_OBSERVERS = ((30.0, 7.5), (50.0, 7.5))
DEFAULT_SPEED = 30.0
#: table envelope of the default build: band [Hz], max speed [m/s], max spacing [m]
DEFAULT_ENVELOPE = {"band_hz": 120.0, "max_speed": 40.0, "max_spacing": 20.0}
VARIABLES_FILE_NAME = "variables.json"
TEMPLATE_CLASS = "PoroTrackSlave"
KERNELS_IMPORT_MARK = "# @@KERNELS@@"

#: FMI model options of the FMU (PyFMI refuses needsExecutionTool="true").
MODEL_OPTIONS = {
    "needsExecutionTool": False,
    "canHandleVariableCommunicationStepSize": False,
    "canBeInstantiatedOnlyOncePerProcess": False,
    "canGetAndSetFMUstate": True,
    "canSerializeFMUstate": True,
}


def runtime_source(name: str) -> str:
    """The text of one file of the FMU run time shipped in ``poro_model.fmu.runtime``."""
    return resources.files("poro_model.fmu.runtime").joinpath(name).read_text(encoding="utf-8")


def unique_model_identifier(model_name: str | None = None) -> str:
    """A fresh identifier ``<model_name>_<12 hex>`` (a valid Python and C identifier)."""
    base = re.sub(r"[^A-Za-z0-9_]", "_", model_name or "PoroTrack").strip("_") or "PoroTrack"
    if not base[0].isalpha():
        base = "M" + base
    return f"{base[:40]}_{uuid.uuid4().hex[:12]}"


def render_slave_source(class_name: str) -> str:
    """The slave module for one FMU: kernels.py pasted in, the class renamed."""
    if not class_name.isidentifier():
        raise ValueError(f"not a valid class name: {class_name!r}")
    template = runtime_source("slave_template.py")
    kernels_src = runtime_source("kernels.py")
    lines = template.splitlines(keepends=True)
    marked = [i for i, line in enumerate(lines) if line.rstrip().endswith(KERNELS_IMPORT_MARK)]
    if len(marked) != 1:
        raise RuntimeError("slave template: expected exactly one kernels import line")
    lines[marked[0]] = ("# ---- begin kernels.py ----\n" + kernels_src.rstrip("\n")
                        + "\n# ---- end kernels.py ----\n")
    source = "".join(lines)
    source, count = re.subn(rf"^class {TEMPLATE_CLASS}\(Fmi2Slave\):", f"class {class_name}(Fmi2Slave):",
                            source, flags=re.M)
    if count != 1:
        raise RuntimeError("slave template: expected exactly one slave class")
    return source


def _variable_table(kernels):
    """The variables of a kernel file's layout; two rails: its contacts must be the left wheels
    then the right wheels (the naming of poro_model.fmu.variables)."""
    if kernels.rails == 1:
        return fmu_variables(kernels.nw, kernels.no)
    n = kernels.nw // 2
    if kernels.nw % 2 or list(kernels.contact_side) != [0] * n + [1] * n:
        raise ValueError("a two-rail kernel file must list the left wheels' contacts then the "
                         "right wheels' (contact_side = 0 ... 0 1 ... 1, as many of each)")
    return fmu_variables(n, kernels.no, rails=2)


def build_fmu(kernels_npz_path, out_fmu_path, *, model_name=None, extra_resources=()):
    """Build the FMU; return the path of the written ``.fmu`` file.

    kernels_npz_path: kernel file (format v1), validated before building; it is stored in the
        FMU's resources as ``kernels.npz`` whatever its name.
    out_fmu_path: the FMU file to write (``.fmu``); its folder must exist.
    model_name: the readable part of the model identifier (default "PoroTrack"); a unique suffix
        is always appended (see ``unique_model_identifier``).
    extra_resources: further files or folders to put in the FMU's resources.
    """
    from pythonfmu import FmuBuilder

    kernels_npz_path = Path(kernels_npz_path)
    out_fmu_path = Path(out_fmu_path)
    if out_fmu_path.suffix != ".fmu":
        raise ValueError(f"the FMU file name must end with .fmu: {out_fmu_path}")
    kernels = load_kernels(kernels_npz_path)   # raises KernelFileError with the reason
    extras = [Path(p) for p in extra_resources]
    for p in extras:
        if not p.exists():
            raise FileNotFoundError(f"extra resource not found: {p}")
        if p.name in (KERNEL_FILE_NAME, VARIABLES_FILE_NAME):
            raise ValueError(f"extra resource {p} would replace the FMU's {p.name}")

    class_name = unique_model_identifier(model_name)
    if not out_fmu_path.parent.is_dir():
        raise FileNotFoundError(f"the folder of the FMU does not exist: {out_fmu_path.parent}")
    with tempfile.TemporaryDirectory(prefix="poro_fmu_build_") as tmp:
        tmp = Path(tmp)
        script = tmp / f"{class_name}.py"
        script.write_text(render_slave_source(class_name), encoding="utf-8")
        kernel_copy = tmp / KERNEL_FILE_NAME
        shutil.copyfile(kernels_npz_path, kernel_copy)
        variables = tmp / VARIABLES_FILE_NAME
        table = [v.as_dict() for v in _variable_table(kernels)]
        variables.write_text(json.dumps({"variables": table}, indent=1), encoding="utf-8")
        if any(p.name == script.name for p in extras):
            raise ValueError(f"an extra resource is named like the slave module {script.name}")
        path_before = list(sys.path)
        try:
            built = FmuBuilder.build_FMU(script, dest=out_fmu_path,
                                         project_files=[kernel_copy, variables, *extras], **MODEL_OPTIONS)
        finally:
            # pythonfmu imports the slave module from the build folder and leaves it in
            # sys.modules / sys.path; drop both, so that loading the FMU later in this process
            # imports the module from the FMU's own resources
            sys.modules.pop(class_name, None)
            sys.path[:] = [p for p in sys.path if p in path_before]
    return Path(built)


def build_case_fmu(case_path, out_fmu, *, wheels=DEFAULT_WHEELS, observers=DEFAULT_OBSERVERS,
                   dt: float = 1e-3, memory: float = 2.0, speed: float | None = None, table=None,
                   envelope: dict | None = None, workers=None, log=print) -> Path:
    """Build the FMU of a track case: table (computed, or read from ``table``), kernels, FMU.

    Parameters
    ----------
    case_path : path of the case file (TOML, with a [track])
    out_fmu : the .fmu to write
    wheels : wheel positions at t = 0 [m] (they move towards +x at ``speed``)
    observers : (x, y) fixed ground points [m]
    dt : communication step [s]; memory : kernel memory [s]
    speed : [m/s]; default: the case's load speed if > 0, else DEFAULT_SPEED
    table : path of a table to reuse (its envelope must cover speed, spacings and offsets)
    envelope : dict for a new table (band_hz, max_speed, max_spacing); offsets = observers' |y|
    """
    from ..case import load_case
    from ..receptance import Envelope, ReceptanceTable

    t0 = time.perf_counter()
    case = load_case(case_path)
    if case.track is None:
        raise ValueError(f"case '{case_path}' has no [track]: the FMU is of a track on the ground")
    if speed is None:
        speed = case.load.speed if case.load.speed > 0 else DEFAULT_SPEED
    obs = np.asarray(observers, float).reshape(-1, 2)
    with tempfile.TemporaryDirectory(prefix="poro_cosim_") as tmp:
        if table is None:
            env = dict(DEFAULT_ENVELOPE if envelope is None else envelope)
            wheels_a = np.asarray(wheels, float)
            env["max_spacing"] = max(env.get("max_spacing", 0.0), float(np.ptp(wheels_a)) or 1.0)
            env["max_speed"] = max(env.get("max_speed", 0.0), float(speed))
            offs = sorted(set(float(abs(y)) for y in obs[:, 1]))
            t = ReceptanceTable.compute(case.ground, case.track,
                                        Envelope(env["band_hz"], env["max_speed"], env["max_spacing"], offs),
                                        workers=workers, case_text=Path(case_path).read_text())
            log(f"table: {t.kx.size} x {t.omega.size} nodes in {t.meta['seconds']:.1f} s")
        else:
            t = ReceptanceTable.load(table)
            if t.track.rails != case.track.rails:
                raise ValueError(f"table {table} is of a {t.track.rails}-rail track, the case's "
                                 f"track has {case.track.rails} rail(s)")
        arrays, info = make_kernels(t, float(speed), dt, wheels, obs, memory)
        kpath = Path(tmp) / KERNEL_FILE_NAME
        write_kernel_file(kpath, arrays)
        pre = max(max(v["precursor"]) for v in info.values())
        log(f"kernels: {arrays['rail'].shape[0]} steps of {dt:g} s at {speed:g} m/s; "
            f"largest precursor energy fraction {pre:.2e}")
        out = build_fmu(kpath, out_fmu, model_name="PoroTrack")
    log(f"FMU: {out} ({time.perf_counter() - t0:.1f} s)")
    return Path(out)
