"""Build the FMI 2.0 co-simulation FMU of the track-ground system from a kernel file.

The FMU's run time is the pythonfmu slave of ``fmu_src/slave_template.py`` (numpy only, never the
solver); its physics is the kernel file ``kernels.npz`` (format v1, ``fmu_src/kernels.py``) that
the FMU carries in its resources.

Each build renders the slave into one self-contained module whose name (= class name = model
identifier = binary name) is unique, so that several FMUs can be loaded in one process.
"""

from __future__ import annotations

import importlib.util
import re
import shutil
import sys
import tempfile
import uuid
from pathlib import Path

FMU_SRC = Path(__file__).resolve().parent.parent / "fmu_src"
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


def _fmu_src_file(name: str) -> Path:
    path = FMU_SRC / name
    if not path.is_file():
        raise FileNotFoundError(f"FMU runtime source not found: {path} (build from a source checkout)")
    return path


def load_kernel_module():
    """The kernel-file loader/validator (``fmu_src/kernels.py``) as a module."""
    name = "_poro_fmu_kernels"
    mod = sys.modules.get(name)
    if mod is None:
        spec = importlib.util.spec_from_file_location(name, _fmu_src_file("kernels.py"))
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        spec.loader.exec_module(mod)
    return mod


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
    template = _fmu_src_file("slave_template.py").read_text(encoding="utf-8")
    kernels_src = _fmu_src_file("kernels.py").read_text(encoding="utf-8")
    lines = template.splitlines(keepends=True)
    marked = [i for i, line in enumerate(lines) if line.rstrip().endswith(KERNELS_IMPORT_MARK)]
    if len(marked) != 1:
        raise RuntimeError("slave template: expected exactly one kernels import line")
    lines[marked[0]] = ("# ---- begin fmu_src/kernels.py ----\n" + kernels_src.rstrip("\n")
                        + "\n# ---- end fmu_src/kernels.py ----\n")
    source = "".join(lines)
    source, count = re.subn(rf"^class {TEMPLATE_CLASS}\(Fmi2Slave\):", f"class {class_name}(Fmi2Slave):",
                            source, flags=re.M)
    if count != 1:
        raise RuntimeError("slave template: expected exactly one slave class")
    return source


def build_fmu(kernels_npz_path, out_fmu_path, *, model_name=None, extra_resources=()):
    """Build the FMU; return the path of the written ``.fmu`` file.

    kernels_npz_path: kernel file (format v1), validated before building; it is stored in the
        FMU's resources as ``kernels.npz`` whatever its name.
    out_fmu_path: the FMU file to write (``.fmu``); its folder is created if needed.
    model_name: the readable part of the model identifier (default "PoroTrack"); a unique suffix
        is always appended (see ``unique_model_identifier``).
    extra_resources: further files or folders to put in the FMU's resources.
    """
    try:
        from pythonfmu import FmuBuilder
    except ImportError as e:  # pragma: no cover - depends on the installation
        raise RuntimeError("building an FMU needs pythonfmu: pip install 'poro-model[fmu]'") from e

    kernels_npz_path = Path(kernels_npz_path)
    out_fmu_path = Path(out_fmu_path)
    if out_fmu_path.suffix != ".fmu":
        raise ValueError(f"the FMU file name must end with .fmu: {out_fmu_path}")
    km = load_kernel_module()
    km.load_kernels(kernels_npz_path)   # raises KernelFileError with the reason
    extras = [Path(p) for p in extra_resources]
    for p in extras:
        if not p.exists():
            raise FileNotFoundError(f"extra resource not found: {p}")
        if p.name == km.KERNEL_FILE_NAME:
            raise ValueError(f"extra resource {p} would replace the FMU's {km.KERNEL_FILE_NAME}")

    class_name = unique_model_identifier(model_name)
    out_fmu_path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="poro_fmu_build_") as tmp:
        tmp = Path(tmp)
        script = tmp / f"{class_name}.py"
        script.write_text(render_slave_source(class_name), encoding="utf-8")
        kernels = tmp / km.KERNEL_FILE_NAME
        shutil.copyfile(kernels_npz_path, kernels)
        if any(p.name == script.name for p in extras):
            raise ValueError(f"an extra resource is named like the slave module {script.name}")
        path_before = list(sys.path)
        try:
            built = FmuBuilder.build_FMU(script, dest=out_fmu_path,
                                         project_files=[kernels, *extras], **MODEL_OPTIONS)
        finally:
            # pythonfmu imports the slave module from the build folder and leaves it in
            # sys.modules / sys.path; drop both, so that loading the FMU later in this process
            # imports the module from the FMU's own resources
            sys.modules.pop(class_name, None)
            sys.path[:] = [p for p in sys.path if p in path_before]
    return Path(built)
