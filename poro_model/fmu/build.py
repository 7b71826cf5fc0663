"""Build the FMI 2.0 / 3.0 co-simulation FMU of the track-ground system.

case file -> receptance table -> zero-order-hold kernels for one speed, step and wheel/observer
layout (:mod:`poro_model.fmu.kernel_file`) -> FMU. The FMU's run time is either native (C,
``poro_model/fmu/runtime/poro_fmu.c``, compiled at build time; FMI 2.0 or 3.0; nothing but the
FMU is needed to run it) or the pythonfmu slave of ``poro_model/fmu/runtime/slave_template.py``
(numpy only, FMI 2.0). Its physics is the kernel file ``kernels.bin`` and its interface the
variable table ``variables.json`` (:mod:`poro_model.fmu.variables`), both in its resources; the
modelDescription is generated from that table for both runtimes (``model_description``).

The built-in default case (``DEFAULT_CASE``) is the seed paper's section 4.2 track on its
18 m Biot layer (K = 1e-9 m3 s/kg) with a small-strain soil loss factor of 0.03 added: the
seed gives no skeleton damping, and the nearly undamped soil makes the (kx, Omega) table
ridges narrower than any practical grid (README, 'Receptance tables: accuracy').

The model identifier (= binary name, = the Python slave's module and class name) and the GUID
are a hash of the kernels, the variable table, the runtime and the FMI version: FMUs of different
kernels load side by side in one process, and a rebuild of the same inputs keeps its identity.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import uuid
import zipfile
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Literal
from xml.sax.saxutils import escape

import numpy as np

from .kernel_file import (
    KERNEL_FILE_NAME,
    check_speed_range,
    load_kernels,
    make_kernels,
    make_variable_speed_kernels,
    variable_speed_grid,
    write_kernel_file,
)
from .variables import UNITS, fmu_variables

__all__ = ["BuiltFMU", "check_speed_range", "DEFAULT_CASE", "DEFAULT_WHEELS",
           "DEFAULT_OBSERVERS", "DEFAULT_SPEED", "DEFAULT_ENVELOPE",
           "build_fmu", "build_case_fmu", "case_envelope", "case_table", "runtime_source",
           "model_description", "fmu_identity",
           "VARIABLES_FILE_NAME", "RUNTIMES"]

Runtime = Literal["native", "python"]
RUNTIMES = ("native", "python")

DEFAULT_CASE = Path(__file__).resolve().parent.parent / "data" / "default_track_case.toml"
#: wheel positions along the track at t = 0 [m]: two bogies (2.5 m wheelbase, 17.5 m apart)
DEFAULT_WHEELS = (20.0, 17.5, 2.5, 0.0)
#: fixed observers (x, y) on the ground surface [m]
DEFAULT_OBSERVERS = ((30.0, 7.5), (50.0, 7.5))
DEFAULT_SPEED = 30.0
#: table envelope of the default build: band [Hz], max speed [m/s], max spacing [m]
DEFAULT_ENVELOPE = {"band_hz": 120.0, "max_speed": 40.0, "max_spacing": 20.0}
VARIABLES_FILE_NAME = "variables.json"
#: the native FMU's GUID / instantiation token, which its runtime compares with the host's
TOKEN_FILE_NAME = "token.txt"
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


#: the native runtime's files (in poro_model.fmu.runtime) shipped in sources/, and those compiled
NATIVE_SOURCES = ("poro_fmu.c", "poro_fmi.h")
NATIVE_COMPILED = ("poro_fmu.c",)
#: FMI 3.0 platform tuple -> zig target (linux: glibc 2.17, so that the binary loads on old systems)
ZIG_TARGETS = {"x86_64-linux": "x86_64-linux-gnu.2.17", "x86_64-windows": "x86_64-windows-gnu",
               "x86_64-darwin": "x86_64-macos", "aarch64-linux": "aarch64-linux-gnu.2.17"}
FMI2_PLATFORMS = {"x86_64-linux": "linux64", "x86_64-windows": "win64", "x86_64-darwin": "darwin64"}
BINARY_SUFFIX = {"x86_64-linux": ".so", "x86_64-windows": ".dll", "x86_64-darwin": ".dylib",
                 "aarch64-linux": ".so"}
#: unit -> (declared type, quantity) of the modelDescription
DECLARED_TYPES = {"m": ("Displacement", "Length"), "N": ("Force", "Force"), "m/s": ("Velocity", "Velocity"),
                  "m/N": ("Compliance", "Compliance")}
DEFAULT_LICENSE = "not stated: ask the author of the case this FMU was built from"


def runtime_source(name: str) -> str:
    """The text of one file of the FMU run time shipped in ``poro_model.fmu.runtime``."""
    return resources.files("poro_model.fmu.runtime").joinpath(name).read_text(encoding="utf-8")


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
    vs = getattr(kernels, "variable_speed", False)
    if kernels.rails == 1:
        return fmu_variables(kernels.nw, kernels.no, speed_input=vs)
    n = kernels.nw // 2
    if kernels.nw % 2 or list(kernels.contact_side) != [0] * n + [1] * n:
        raise ValueError("a two-rail kernel file must list the left wheels' contacts then the "
                         "right wheels' (contact_side = 0 ... 0 1 ... 1, as many of each)")
    return fmu_variables(n, kernels.no, rails=2, speed_input=vs)


def _xml_attrs(attrs: dict) -> str:
    return " ".join(f'{k}="{escape(str(v), {chr(34): "&quot;"})}"' for k, v in attrs.items() if v is not None)


def _num(x: float) -> str:
    """A float as the shortest text that reads back to the same double."""
    return repr(float(x))


def _stop_time(k) -> float:
    """DefaultExperiment stop time [s]: the memory, or until every wheel has left the soil's xi
    range of every observer and the memory has passed, rounded up to a multiple of dt."""
    t = k.n_mem * k.dt
    if getattr(k, "variable_speed", False):
        return float(np.ceil(t / k.dt - 1e-9) * k.dt)
    if k.no and k.speed > 0.0:
        xi_base = k.observer_x[:, None] - k.wheel_position[None, :]
        t += max(0.0, float(np.max((xi_base - k.soil_xi[0]) / k.speed)))
    return float(np.ceil(t / k.dt - 1e-9) * k.dt)


def _start_values(k) -> dict:
    """name -> start value of the variables that have one (parameters, outputs, inputs); the
    n-th variable of a group takes the n-th value (contacts in the file's order)."""
    values = {"speed": [k.speed], "wheel_position": k.wheel_position, "observer_x": k.observer_x,
              "observer_y": k.observer_y, "rail_compliance": k.compliance.ravel(),
              "wheel_preload": np.zeros(k.nw)}
    out, seen = {}, {}
    for v in _variable_table(k):
        if v.group in values:
            n = seen.get(v.group, 0)
            seen[v.group] = n + 1
            out[v.name] = float(values[v.group][n])
    return out


def model_description(k, *, fmi: int, model_identifier: str, token: str, runtime: str,
                      license: str = DEFAULT_LICENSE) -> str:
    """The modelDescription.xml of an FMU of kernels ``k``, generated from the variable table.

    Units and declared types on every variable, outputs with ``dependencies=""`` (an output
    depends on the inputs only through the step; in a variable-speed FMU rail_free_displacement
    and rail_compliance depend on the ``speed`` input directly: the next step's speed), a
    DefaultExperiment, the FMU state flags and,
    for the native runtime, the source files. FMI 3.0 adds the independent variable ``time``
    (value reference = the table's length, after the table).
    """
    from .. import __version__
    table = _variable_table(k)
    start = _start_values(k)
    wheels = f"{k.nw} wheel(s)" if k.rails == 1 else f"two rails, {k.nw // 2} wheel(s) on each"
    vs = getattr(k, "variable_speed", False)
    speed_text = (f"speed an input in [{k.speed_min:.6g}, {k.speed_max:.6g}] m/s" if vs
                  else f"speed = {k.speed:.6g} m/s")
    desc = (f"Railway track-ground system, {wheels}, {k.no} ground observer(s); precomputed step "
            f"responses: dt = {k.dt:.6g} s (fixed communication step; integer multiples are sub-stepped"
            f"{'' if runtime == 'native' else ' by the native runtime only'}), {speed_text}, "
            f"memory {k.n_mem} steps. Forces and displacements downward positive, SI units.")
    top = {"fmiVersion": f"{fmi}.0", "modelName": model_identifier,
           ("guid" if fmi == 2 else "instantiationToken"): token, "description": desc,
           "author": "poro-model", "version": __version__, "license": license,
           "generationTool": f"poro-model {__version__} ({runtime} runtime)",
           "variableNamingConvention": "flat"}
    if fmi == 2:
        top["numberOfEventIndicators"] = 0
    cs = {"modelIdentifier": model_identifier, "needsExecutionTool": "false",
          "canHandleVariableCommunicationStepSize": "false", "canBeInstantiatedOnlyOncePerProcess": "false"}
    if fmi == 2:
        cs.update(canNotUseMemoryManagementFunctions="false", canGetAndSetFMUstate="true",
                  canSerializeFMUstate="true", providesDirectionalDerivative="false")
    else:
        cs.update(canGetAndSetFMUState="true", canSerializeFMUState="true", fixedInternalStepSize=_num(k.dt),
                  hasEventMode="false", providesIntermediateUpdate="false")
    lines = ['<?xml version="1.0" encoding="UTF-8"?>', f"<fmiModelDescription {_xml_attrs(top)}>"]
    if runtime == "native" and fmi == 2:
        lines += [f"  <CoSimulation {_xml_attrs(cs)}>", "    <SourceFiles>",
                  *(f'      <File name="{f}"/>' for f in NATIVE_COMPILED), "    </SourceFiles>", "  </CoSimulation>"]
    else:
        lines.append(f"  <CoSimulation {_xml_attrs(cs)}/>")
    lines.append("  <UnitDefinitions>")
    for unit, (kg, m, s) in UNITS.items():
        base = _xml_attrs({"kg": kg or None, "m": m or None, "s": s or None})
        lines.append(f'    <Unit name="{escape(unit)}"><BaseUnit {base}/></Unit>')
    lines.append("  </UnitDefinitions>")
    lines.append("  <TypeDefinitions>")
    for unit, (tname, quantity) in DECLARED_TYPES.items():
        if fmi == 2:
            lines.append(f'    <SimpleType name="{tname}"><Real quantity="{quantity}" '
                         f'unit="{escape(unit)}"/></SimpleType>')
        else:
            lines.append(f'    <Float64Type name="{tname}" quantity="{quantity}" unit="{escape(unit)}"/>')
    lines += ["  </TypeDefinitions>", "  <LogCategories>",
              '    <Category name="logStatusError" description="refused calls and their reasons"/>',
              '    <Category name="logAll" description="information (with debug logging on)"/>',
              "  </LogCategories>",
              f'  <DefaultExperiment startTime="0.0" stopTime="{_num(_stop_time(k))}" stepSize="{_num(k.dt)}"/>',
              "  <ModelVariables>"]
    if fmi == 3:
        lines.append(f'    <Float64 name="time" valueReference="{len(table)}" causality="independent" '
                     'variability="continuous" description="simulation time [s]"/>')
    for v in table:
        attrs = {"name": v.name, "valueReference": v.value_reference, "description": v.description,
                 "causality": v.causality, "variability": v.variability}
        typ = {"declaredType": DECLARED_TYPES[v.unit][0], "unit": v.unit}
        if v.causality == "output":
            attrs["initial"] = "exact"
        value = start.get(v.name, 0.0)
        if fmi == 2:
            lines.append(f"    <ScalarVariable {_xml_attrs(attrs)}>"
                         f"<Real {_xml_attrs({**typ, 'start': _num(value)})}/></ScalarVariable>")
        else:
            lines.append(f"    <Float64 {_xml_attrs({**attrs, **typ, 'start': _num(value)})}/>")
    lines.append("  </ModelVariables>")
    outputs = [v for v in table if v.causality == "output"]
    speed_vr = next(v.value_reference for v in table if v.name == "speed")
    feedthrough = ("rail_free_displacement", "rail_compliance") if vs else ()

    def deps(v, base):
        return str(speed_vr + base) if v.group in feedthrough else ""
    if fmi == 2:
        lines += ["  <ModelStructure>", "    <Outputs>",
                  *(f'      <Unknown index="{v.value_reference + 1}" dependencies="{deps(v, 1)}"'
                    + (' dependenciesKind="dependent"' if deps(v, 1) else "") + "/>" for v in outputs),
                  "    </Outputs>", "  </ModelStructure>"]
    else:
        lines += ["  <ModelStructure>",
                  *(f'    <Output valueReference="{v.value_reference}" dependencies="{deps(v, 0)}"'
                    + (' dependenciesKind="dependent"' if deps(v, 0) else "") + "/>" for v in outputs),
                  "  </ModelStructure>"]
    lines.append("</fmiModelDescription>")
    return "\n".join(lines) + "\n"


def build_description(model_identifier: str) -> str:
    """sources/buildDescription.xml (FMI 3.0) of the native runtime."""
    files = "\n".join(f'      <SourceFile name="{f}"/>' for f in NATIVE_COMPILED)
    return ('<?xml version="1.0" encoding="UTF-8"?>\n<fmiBuildDescription fmiVersion="3.0">\n'
            f'  <BuildConfiguration modelIdentifier="{model_identifier}" description="plain C99, libc and libm '
            'only; link with -lm where libm is separate">\n'
            f'    <SourceFileSet language="C99">\n{files}\n    </SourceFileSet>\n'
            '  </BuildConfiguration>\n</fmiBuildDescription>\n')


def fmu_identity(kernel_bytes: bytes, nw: int, no: int, runtime: str, fmi: int, model_name=None,
                 speed_input: bool = False) -> tuple[str, str]:
    """(model identifier, GUID / instantiation token): a hash of the kernels, the variable table,
    the runtime and the FMI version, so that the same inputs give the same FMU identity."""
    h = hashlib.sha256()
    h.update(kernel_bytes)
    h.update(json.dumps([v.as_dict() for v in fmu_variables(nw, no, speed_input=speed_input)],
                        sort_keys=True).encode())
    h.update(f"{runtime}/fmi{fmi}".encode())
    digest = h.hexdigest()
    base = re.sub(r"[^A-Za-z0-9_]", "_", model_name or "PoroTrack").strip("_") or "PoroTrack"
    if not base[0].isalpha():
        base = "M" + base
    return f"{base[:40]}_{digest[:12]}", "{" + str(uuid.UUID(digest[:32])) + "}"


def find_zig() -> list[str] | None:
    """The command that runs zig's C compiler (``python -m ziglang``), or None."""
    try:
        import ziglang  # noqa: F401
    except ImportError:
        return None
    return [sys.executable, "-m", "ziglang"]


def find_cc() -> str | None:
    """The system C compiler: $CC, cc, gcc or clang (None if there is none)."""
    for cand in ([os.environ["CC"]] if os.environ.get("CC") else []) + ["cc", "gcc", "clang"]:
        exe = shutil.which(cand)
        if exe:
            return exe
    return None


def compile_native(out: Path, platform: str, src_dir: Path) -> str:
    """Compile the native runtime for ``platform`` (FMI 3.0 platform tuple) into ``out``; returns the
    compiler used. linux64 with the system compiler, or with zig targeting glibc 2.17 where zig is
    present; the other platforms with zig only. Raises RuntimeError on failure."""
    zig = find_zig()
    sources = list(NATIVE_COMPILED)    # relative to src_dir (the cwd): no build path in the binary
    flags = ["-std=c99", "-O2", "-fvisibility=hidden", f"-ffile-prefix-map={src_dir}=.", "-I", "."]
    if zig is not None:
        target = ZIG_TARGETS[platform]
        cmd = [*zig, "cc", "-target", target, *flags, "-shared", *(["-fPIC"] if "windows" not in target else []),
               "-o", str(out), *sources, *(["-lm"] if "linux" in target else [])]
        used = f"zig cc -target {target}"
    elif platform == "x86_64-linux":
        cc = find_cc()
        if cc is None:
            raise RuntimeError("no C compiler found (set CC, or install gcc/clang, or 'pip install ziglang'); "
                               "or build with --runtime python")
        cmd = [cc, *flags, "-fPIC", "-shared", "-o", str(out), *sources, "-lm"]
        used = f"{Path(cc).name} (system)"
    else:
        raise RuntimeError(f"no cross compiler for {platform} ('pip install ziglang')")
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=src_dir)
    if r.returncode != 0 or not out.is_file():
        raise RuntimeError(f"compiling the native runtime for {platform} failed ({' '.join(cmd)}):\n"
                           f"{r.stdout}{r.stderr}")
    return used


def _write_zip(path: Path, files: dict):
    """A deterministic zip: entries sorted, fixed time stamps, deflated."""
    tmp = path.with_name(path.name + ".part")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED, compresslevel=9) as z:
        for name in sorted(files):
            info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            z.writestr(info, files[name])
    os.replace(tmp, path)


def build_fmu(kernel_file_path, out_fmu_path, *, model_name=None, extra_resources=(),
              runtime: Runtime = "python", fmi: int = 2, platforms=None, license: str = DEFAULT_LICENSE,
              log=None) -> Path:
    """Build the FMU; return the path of the written ``.fmu`` file.

    kernel_file_path: kernel file (``write_kernel_file``, format v2), validated before building;
        it is stored in the FMU's resources as ``kernels.bin`` whatever its name.
    out_fmu_path: the FMU file to write (``.fmu``); its folder must exist.
    model_name: the readable part of the model identifier (default "PoroTrack"); a hash of the
        kernels, the variable table, the runtime and the FMI version is appended
        (``fmu_identity``): the same inputs give the same identifier and GUID.
    extra_resources: further files or folders to put in the FMU's resources.
    runtime: "native" (C, no Python at run time; ``poro_fmu.c``) or "python" (the pythonfmu slave).
    fmi: 2 or 3 (FMI 3.0: native runtime only).
    platforms: native binaries to build (FMI 3.0 tuples); default: x86_64-linux, plus
        x86_64-windows, x86_64-darwin and aarch64-linux where zig (``pip install ziglang``) is
        present. The C source is always in ``sources/``.
    """
    log = log or (lambda msg: None)
    if runtime not in ("native", "python"):
        raise ValueError(f"runtime = {runtime!r} must be 'native' or 'python'")
    if fmi not in (2, 3):
        raise ValueError(f"fmi = {fmi!r} must be 2 or 3")
    if runtime == "python" and fmi != 2:
        raise ValueError("the python runtime (pythonfmu) supports FMI 2.0 only: use runtime='native' for FMI 3.0")
    kernel_file_path = Path(kernel_file_path)
    out_fmu_path = Path(out_fmu_path)
    if out_fmu_path.suffix != ".fmu":
        raise ValueError(f"the FMU file name must end with .fmu: {out_fmu_path}")
    kernels = load_kernels(kernel_file_path)   # raises KernelFileError with the reason
    extras = [Path(p) for p in extra_resources]
    for p in extras:
        if not p.exists():
            raise FileNotFoundError(f"extra resource not found: {p}")
        if p.name in (KERNEL_FILE_NAME, VARIABLES_FILE_NAME, TOKEN_FILE_NAME):
            raise ValueError(f"extra resource {p} would replace the FMU's {p.name}")
    if not out_fmu_path.parent.is_dir():
        raise FileNotFoundError(f"the folder of the FMU does not exist: {out_fmu_path.parent}")
    kernel_bytes = kernel_file_path.read_bytes()
    ident, token = fmu_identity(kernel_bytes, kernels.nw, kernels.no, runtime, fmi, model_name,
                                speed_input=getattr(kernels, "variable_speed", False))
    table = json.dumps({"variables": [v.as_dict() for v in _variable_table(kernels)]}, indent=1)
    xml = model_description(kernels, fmi=fmi, model_identifier=ident, token=token, runtime=runtime,
                            license=license)
    if runtime == "python":
        return _build_python_fmu(kernel_file_path, out_fmu_path, ident, table, xml, extras)
    files = {"modelDescription.xml": xml, f"resources/{KERNEL_FILE_NAME}": kernel_bytes,
             f"resources/{VARIABLES_FILE_NAME}": table,
             f"resources/{TOKEN_FILE_NAME}": token + "\n"}   # the C runtime checks the host's token
    for p in extras:
        for f in ([p] if p.is_file() else sorted(q for q in p.rglob("*") if q.is_file())):
            rel = f.name if f == p else f"{p.name}/{f.relative_to(p).as_posix()}"
            files[f"resources/{rel}"] = f.read_bytes()
    src_dir = resources.files("poro_model.fmu.runtime")
    for name in NATIVE_SOURCES:
        files[f"sources/{name}"] = src_dir.joinpath(name).read_bytes()
    if fmi == 3:
        files["sources/buildDescription.xml"] = build_description(ident)
    if platforms is None:
        platforms = list(ZIG_TARGETS) if find_zig() else ["x86_64-linux"]
    with tempfile.TemporaryDirectory(prefix="poro_native_") as tmp:
        tmp = Path(tmp)
        for name in NATIVE_SOURCES:
            (tmp / name).write_bytes(files[f"sources/{name}"])
        for platform in platforms:
            if platform not in ZIG_TARGETS:
                raise ValueError(f"unknown platform {platform!r}; known: {', '.join(ZIG_TARGETS)}")
            folder = platform if fmi == 3 else FMI2_PLATFORMS.get(platform)
            if folder is None:
                log(f"native: no FMI 2.0 platform name for {platform}; skipped")
                continue
            out = tmp / f"{ident}{BINARY_SUFFIX[platform]}"
            used = compile_native(out, platform, tmp)
            log(f"native: binaries/{folder}/{out.name} ({used})")
            files[f"binaries/{folder}/{out.name}"] = out.read_bytes()
    _write_zip(out_fmu_path, files)
    return out_fmu_path


def _build_python_fmu(kernel_file_path, out_fmu_path, class_name, table, xml, extras):
    """The pythonfmu FMU, its modelDescription replaced by the generated one."""
    from pythonfmu import FmuBuilder

    with tempfile.TemporaryDirectory(prefix="poro_fmu_build_") as tmp:
        tmp = Path(tmp)
        script = tmp / f"{class_name}.py"
        script.write_text(render_slave_source(class_name), encoding="utf-8")
        kernel_copy = tmp / KERNEL_FILE_NAME
        shutil.copyfile(kernel_file_path, kernel_copy)
        variables = tmp / VARIABLES_FILE_NAME
        variables.write_text(table, encoding="utf-8")
        if any(p.name == script.name for p in extras):
            raise ValueError(f"an extra resource is named like the slave module {script.name}")
        path_before = list(sys.path)
        try:
            built = Path(FmuBuilder.build_FMU(script, dest=tmp / "pythonfmu", project_files=[
                kernel_copy, variables, *extras], **MODEL_OPTIONS))
        finally:
            # pythonfmu imports the slave module from the build folder and leaves it in
            # sys.modules / sys.path; drop both, so that loading the FMU later in this process
            # imports the module from the FMU's own resources
            sys.modules.pop(class_name, None)
            sys.path[:] = [p for p in sys.path if p in path_before]
        with zipfile.ZipFile(built) as z:
            files = {n: z.read(n) for n in z.namelist() if not n.endswith("/")}
        files["modelDescription.xml"] = xml
        _write_zip(out_fmu_path, files)
    return out_fmu_path


@dataclass(frozen=True)
class BuiltFMU:
    """What :func:`build_case_fmu` made: the FMU's ``path`` (the object is path-like) and the
    numbers a caller checks or reports.

    Parameters
    ----------
    path : Path
        The FMU written.
    precursor : float
        Largest precursor energy fraction of the kernels [-]: the share of a response's energy
        before its force (folded into the first step; non-causal loss laws, coarse steps).
    seconds : float
        Build time [s], table included.
    """

    path: Path
    precursor: float
    seconds: float

    def __fspath__(self) -> str:
        return str(self.path)


def case_envelope(envelope: dict | None, wheels, observers, speed: float):
    """The :class:`~poro_model.receptance.Envelope` of a case FMU's table: ``envelope`` (dict of
    band_hz [Hz], max_speed [m/s], max_spacing [m]; None: DEFAULT_ENVELOPE) widened to the
    wheels' spread [m] and ``speed`` [m/s], offsets the observers' distinct |y| [m]."""
    from ..receptance import Envelope
    env = dict(DEFAULT_ENVELOPE if envelope is None else envelope)
    obs = np.asarray(observers, float).reshape(-1, 2)
    env["max_spacing"] = max(env.get("max_spacing", 0.0), float(np.ptp(np.asarray(wheels, float))) or 1.0)
    env["max_speed"] = max(env.get("max_speed", 0.0), float(speed))
    offs = sorted(set(float(abs(y)) for y in obs[:, 1]))
    return Envelope(env["band_hz"], env["max_speed"], env["max_spacing"], offs)


def case_table(case_path, envelope, *, workers=None, progress=None, log=print):
    """The receptance table of a case file for an :class:`~poro_model.receptance.Envelope`
    (the case text kept as provenance); ``progress(done, total)`` per chunk."""
    from ..case import load_case
    from ..receptance import ReceptanceTable
    case = load_case(case_path)
    t = ReceptanceTable.compute(case.ground, case.track, envelope, workers=workers,
                                case_text=Path(case_path).read_text(), progress=progress)
    log(f"table: {t.kx.size} x {t.omega.size} nodes in {t.meta['seconds']:.1f} s")
    return t


def build_case_fmu(case_path, out_fmu, *, wheels=DEFAULT_WHEELS, observers=DEFAULT_OBSERVERS,
                   dt: float = 1e-3, memory: float = 2.0, speed: float | None = None, table=None,
                   envelope: dict | None = None, workers=None, log=print, runtime: Runtime = "native",
                   fmi: int = 2, tolerance: float | None = None, progress=None,
                   speed_range=None) -> BuiltFMU:
    """Build the FMU of a track case: table (computed, or read from ``table``), kernels, FMU;
    returns a path-like :class:`BuiltFMU` (the path, the kernels' precursor, the build time).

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
    runtime : "native" (default) or "python"; fmi : 2 (default) or 3 (native only)
    tolerance : kernel file trimming tolerance (default ``kernel_file.DEFAULT_TOLERANCE``)
    progress : called as progress(done, total) while the table is computed
    speed_range : (MIN, MAX) [m/s]: a variable-speed FMU (``speed`` an input in the range;
        kernel format v3, one or two rails); None: the fixed-speed FMU at ``speed``
    """
    from ..case import load_case
    from ..receptance import ReceptanceTable

    t0 = time.perf_counter()
    case = load_case(case_path)
    if case.track is None:
        raise ValueError(f"case '{case_path}' has no [track]: the FMU is of a track on the ground")
    if speed_range is not None:
        speed_range = check_speed_range(speed_range)
        speed = speed_range[1]
    if speed is None:
        speed = case.load.speed if case.load.speed > 0 else DEFAULT_SPEED
    obs = np.asarray(observers, float).reshape(-1, 2)
    with tempfile.TemporaryDirectory(prefix="poro_cosim_") as tmp:
        if table is None:
            envelope_ = case_envelope(envelope, wheels, obs, speed)
            if speed_range is not None:   # the Green's function's size, before the table's minutes
                variable_speed_grid(ReceptanceTable.plan(case.ground, case.track, envelope_), speed_range,
                                    dt, wheels, obs, memory)
            t = case_table(case_path, envelope_, workers=workers, progress=progress, log=log)
        else:
            t = ReceptanceTable.load(table)
            if t.track.rails != case.track.rails:
                raise ValueError(f"table {table} is of a {t.track.rails}-rail track, the case's "
                                 f"track has {case.track.rails} rail(s)")
        kpath = Path(tmp) / KERNEL_FILE_NAME
        tol = {} if tolerance is None else {"tolerance": tolerance}
        if speed_range is not None:
            arrays, info = make_variable_speed_kernels(t, speed_range, dt, wheels, obs, memory)
            write_kernel_file(kpath, arrays, **tol)
            g = info["grid"]
            pre = float(max(info["precursor"]))
            log(f"kernels: Green's function of {g.n_mem} steps of {dt:g} s for speeds {speed_range[0]:g} to "
                f"{speed_range[1]:g} m/s (xi step {g.xi_step:.3g} m, series order {g.order}) in "
                f"{info['seconds']:.1f} s; largest precursor energy fraction {pre:.2e}")
            kb = load_kernels(kpath)
            log(f"kernel file: {kpath.stat().st_size / 1e6:.2f} MB (format v3, float32; track {kb.n_track} of "
                f"{kb.n_mem} lags, band width up to {kb.rail.shape[2]} nodes, trimmed at {kb.tolerance:g})")
        else:
            arrays, info = make_kernels(t, float(speed), dt, wheels, obs, memory)
            write_kernel_file(kpath, arrays, **tol)
            pre = float(max(max(v["precursor"]) for v in info.values()))
            log(f"kernels: {arrays['rail'].shape[0]} steps of {dt:g} s at {speed:g} m/s; "
                f"largest precursor energy fraction {pre:.2e}")
            kb = load_kernels(kpath)
            log(f"kernel file: {kpath.stat().st_size / 1e6:.2f} MB (float32; rail/ballast {kb.n_track} of "
                f"{kb.n_mem} lags, soil xi grid {kb.n_xi} points, trimmed at {kb.tolerance:g})")
        if runtime == "python" and fmi != 2:
            raise ValueError("--fmi 3 needs the native runtime (pythonfmu makes FMI 2.0 FMUs only)")
        out = build_fmu(kpath, out_fmu, model_name="PoroTrack", runtime=runtime, fmi=fmi, log=log)
    seconds = time.perf_counter() - t0
    log(f"FMU: {out} ({Path(out).stat().st_size / 1e6:.2f} MB, {runtime} runtime, FMI {fmi}.0; "
        f"{seconds:.1f} s)")
    return BuiltFMU(Path(out), pre, seconds)
