"""The native (C) FMU runtime against the pythonfmu one, in fmpy and in a C host without Python.

Synthetic kernels (made here, written with ``write_kernel_file``): rail[l] = C exp(-l/tau)
cos(0.05 l) with a positive definite C, ballast a scaled copy with another decay, soil a
Gaussian in xi (width 6 m, grid +-20 m) times a decay in l; the wheels pass the observers
during the runs. Both runtimes read the same kernel file, so they must agree to round-off:
1e-12 of each output's maximum (the runtimes sum in different orders - direct overlap-add in
C, FFT blocks for the Python tail - which costs ~1e-15).
"""

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave
from sanitizers import assert_clean

from poro_model.fmu.build import build_fmu, find_zig
from poro_model.fmu.kernel_file import (
    DEFAULT_TOLERANCE,
    KernelFileError,
    encode_kernels,
    load_kernels,
    write_kernel_file,
)
from poro_model.fmu.runtime.kernels import decode_kernels
from poro_model.fmu.variables import UNITS, fmu_variables

NW, NO, N_MEM, DT, SPEED = 4, 2, 300, 1e-3, 25.0
# the FMI Compliance Checker and fmusim: shared/tools beside the checkout, or PORO_MODEL_FMI_TOOLS;
# CI sets PORO_MODEL_REQUIRE_TOOLS=1 so that a missing checker fails instead of skipping
TOOLS = Path(os.environ.get("PORO_MODEL_FMI_TOOLS",
                            Path(__file__).resolve().parents[2] / "shared" / "tools"))


def _require_tool(exe: Path) -> None:
    if not exe.is_file():
        if os.environ.get("PORO_MODEL_REQUIRE_TOOLS"):
            pytest.fail(f"{exe} is missing (PORO_MODEL_REQUIRE_TOOLS is set)")
        pytest.skip(f"{exe.name} not available")
REL = 1e-12   # native vs pythonfmu, relative to each output's maximum (round-off of two summation orders)


def synthetic(path, *, nw=NW, no=NO, n_mem=N_MEM, speed=SPEED, seed=0, tolerance=DEFAULT_TOLERANCE):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(nw, nw))
    C = (A @ A.T + nw * np.eye(nw)) * 1e-9
    lag = np.arange(n_mem)
    rail = C[None] * (np.exp(-lag / 60.0) * np.cos(0.05 * lag))[:, None, None]
    ballast = 0.4 * C[None] * np.exp(-lag / 90.0)[:, None, None]
    xi = np.linspace(-20.0, 20.0, 161)
    soil = np.stack([(1 + 0.3 * j) * 1e-10 * np.exp(-(xi[:, None] / 6.0) ** 2) * np.exp(-lag / 40.0)[None, :]
                     * np.cos(0.1 * lag)[None, :] for j in range(no)])
    data = dict(dt=DT, speed=speed, n_mem=n_mem, wheel_position=np.array([-12.0, -9.5, 9.5, 12.0][:nw]),
                observer_x=np.linspace(-5.0, 15.0, no), observer_y=np.full(no, 3.0), rail=rail,
                ballast=ballast, soil_xi=xi, soil=soil)
    write_kernel_file(path, data, tolerance=tolerance)
    return data


def forces(n_steps, nw=NW):
    """The C host's forces: F_i(n) = 5e4 + 2e4 sin(0.013 (n + 1)(i + 1)) + 1e4 cos(0.0071 n)."""
    n = np.arange(n_steps)[:, None]
    i = np.arange(nw)[None, :]
    return 5e4 + 2e4 * np.sin(0.013 * (n + 1) * (i + 1)) + 1e4 * np.cos(0.0071 * n)


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    d = tmp_path_factory.mktemp("native")
    synthetic(d / "k.bin")
    out = {}
    for runtime, fmi in (("native", 2), ("native", 3), ("python", 2)):
        out[runtime, fmi] = build_fmu(d / "k.bin", d / f"{runtime}{fmi}.fmu", model_name="NativeTest",
                                      runtime=runtime, fmi=fmi, platforms=["x86_64-linux"])
    out["kernels"] = d / "k.bin"
    return out


def step_fmpy(fmu, F, dt=DT):
    """Step an FMU in fmpy with forces F (n_steps, nw); returns (n_steps, 3 nw + no) outputs."""
    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    nw = F.shape[1]
    no = sum(1 for n in vr if n.startswith("soil_displacement_"))
    vin = [vr[f"wheel_force_{i + 1}"] for i in range(nw)]
    vout = [vr[f"{g}_{i + 1}"] for g, n in (("rail_displacement", nw), ("ballast_displacement", nw),
                                            ("soil_displacement", no), ("rail_free_displacement", nw))
            for i in range(n)]
    unzip = extract(fmu)
    if md.fmiVersion == "3.0":
        s = FMU3Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier)
        s.instantiate()
        s.enterInitializationMode(startTime=0.0)
        s.exitInitializationMode()
        get, set_ = s.getFloat64, s.setFloat64
    else:
        s = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier)
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        get, set_ = s.getReal, s.setReal
    out = np.empty((F.shape[0], len(vout)))
    try:
        for n, f in enumerate(F):
            set_(vin, list(f))
            s.doStep(currentCommunicationPoint=n * dt, communicationStepSize=dt)
            out[n] = get(vout)
    finally:
        s.terminate()
        s.freeInstance()
        shutil.rmtree(unzip, ignore_errors=True)
    return out


def assert_same_outputs(a, b, nw=NW, no=NO):
    groups = {"rail": slice(0, nw), "ballast": slice(nw, 2 * nw), "soil": slice(2 * nw, 2 * nw + no),
              "free": slice(2 * nw + no, 3 * nw + no)}
    for name, g in groups.items():
        scale = np.abs(a[:, g]).max()
        assert scale > 0, name
        err = np.abs(a[:, g] - b[:, g]).max() / scale
        assert err <= REL, f"{name}: {err:.2e}"


# --------------------------------------------------------------------------- the two runtimes agree
def test_native_matches_pythonfmu_over_a_passage(fmus):
    F = forces(3000)     # 75 m of travel: every wheel passes both observers' xi range
    native = step_fmpy(fmus["native", 2], F)
    python = step_fmpy(fmus["python", 2], F)
    assert np.abs(native[:, 2 * NW:2 * NW + NO]).max() > 0     # the soil is active
    assert_same_outputs(python, native)


def test_fmi3_equals_fmi2(fmus):
    F = forces(800)
    a, b = step_fmpy(fmus["native", 2], F), step_fmpy(fmus["native", 3], F)
    assert np.array_equal(a, b)          # the same C code behind both interfaces


def test_fmpy_simulate_fmu_both_versions(fmus):
    from fmpy import simulate_fmu
    t = np.arange(0, 401) * DT
    sig = np.zeros(t.size, dtype=[("time", float)] + [(f"wheel_force_{i + 1}", float) for i in range(NW)])
    sig["time"] = t
    for i in range(NW):
        sig[f"wheel_force_{i + 1}"] = 6e4 + 1e4 * np.sin(20 * t * (i + 1))
    names = [f"rail_displacement_{i + 1}" for i in range(NW)] + ["soil_displacement_1"]
    res = [simulate_fmu(str(fmus[key]), stop_time=0.4, step_size=DT, output_interval=DT, input=sig, output=names)
           for key in (("native", 2), ("native", 3), ("python", 2))]
    for r in res[1:]:
        assert r.size == res[0].size
        for n in names:
            scale = np.abs(res[0][n]).max()
            assert scale > 0 and np.abs(r[n] - res[0][n]).max() <= REL * scale, n


def test_real_kernels_native_matches_pythonfmu(small_table_path, tmp_path):
    from poro_model.fmu.kernel_file import make_kernels
    from poro_model.receptance import ReceptanceTable
    table = ReceptanceTable.load(small_table_path)
    arrays, _ = make_kernels(table, 20.0, 1e-3, (2.5, 0.0), ((6.0, 5.0),), 0.3, xi_range=15.0)
    write_kernel_file(tmp_path / "k.bin", arrays)
    F = forces(1200, nw=2)
    outs = [step_fmpy(build_fmu(tmp_path / "k.bin", tmp_path / f"{rt}.fmu", runtime=rt, platforms=["x86_64-linux"]), F)
            for rt in ("native", "python")]
    assert_same_outputs(outs[1], outs[0], nw=2, no=1)


# --------------------------------------------------------------------------- importers and checkers
@pytest.mark.parametrize("key", [("native", 2), ("native", 3), ("python", 2)])
def test_fmpy_validate_is_clean(fmus, key):
    from fmpy.validation import validate_fmu
    assert validate_fmu(str(fmus[key])) == []


@pytest.mark.parametrize("key", [("native", 2), ("native", 3), ("python", 2)])
def test_model_description_metadata(fmus, key):
    fmu = fmus[key]
    md = read_model_description(fmu)
    k = load_kernels(fmus["kernels"])
    assert md.author == "poro-model" and md.version and md.license and md.generationTool.startswith("poro-model")
    assert {u.name for u in md.unitDefinitions} == set(UNITS)
    table = fmu_variables(NW, NO)
    byname = {v.name: v for v in md.modelVariables}
    for v in table:
        x = byname[v.name]
        assert x.valueReference == v.value_reference and x.causality == v.causality
        assert x.unit == v.unit and x.declaredType is not None and x.declaredType.unit == v.unit
    if key[1] == 3:
        assert byname["time"].causality == "independent" and byname["time"].valueReference == len(table)
    outputs = [v.name for v in table if v.causality == "output"]
    assert sorted(u.variable.name for u in md.outputs) == sorted(outputs)
    assert all(u.dependencies == [] for u in md.outputs)
    xml = zipfile.ZipFile(fmu).read("modelDescription.xml").decode()
    assert xml.count('dependencies=""') == len(outputs)
    de = md.defaultExperiment
    assert float(de.startTime) == 0.0 and float(de.stepSize) == k.dt and float(de.stopTime) >= k.n_mem * k.dt
    cs = md.coSimulation
    assert cs.canGetAndSetFMUstate and cs.canSerializeFMUstate and not cs.needsExecutionTool
    assert cs.canHandleVariableCommunicationStepSize is False
    assert float(byname["rail_compliance_1_2"].start) == k.compliance[0, 1]


def test_native_fmu_layout_and_identity(fmus, tmp_path):
    names2 = set(zipfile.ZipFile(fmus["native", 2]).namelist())
    names3 = set(zipfile.ZipFile(fmus["native", 3]).namelist())
    md2, md3 = (read_model_description(fmus["native", v]) for v in (2, 3))
    id2, id3 = md2.coSimulation.modelIdentifier, md3.coSimulation.modelIdentifier
    assert {f"binaries/linux64/{id2}.so", "sources/poro_fmu.c", "sources/poro_fmi.h",
            "resources/kernels.bin", "resources/variables.json"} <= names2
    assert {f"binaries/x86_64-linux/{id3}.so", "sources/poro_fmu.c", "sources/buildDescription.xml"} <= names3
    assert [f.name for f in md2.coSimulation.sources] if hasattr(md2.coSimulation, "sources") else True
    assert '<File name="poro_fmu.c"/>' in zipfile.ZipFile(fmus["native", 2]).read("modelDescription.xml").decode()
    # a rebuild of the same kernels is the same FMU (identity and bytes)
    again = build_fmu(fmus["kernels"], tmp_path / "again.fmu", model_name="NativeTest", runtime="native",
                      platforms=["x86_64-linux"])
    assert again.read_bytes() == fmus["native", 2].read_bytes()
    assert id2 != id3 and md2.guid != md3.guid


def test_binary_needs_no_python(fmus, tmp_path):
    readelf = shutil.which("readelf")
    if readelf is None:
        pytest.skip("readelf not installed")
    with zipfile.ZipFile(fmus["native", 2]) as z:
        so = next(n for n in z.namelist() if n.startswith("binaries/linux64/"))
        z.extract(so, tmp_path)
    r = subprocess.run([readelf, "-d", str(tmp_path / so)], capture_output=True, text=True, check=True)
    needed = {line.split("[")[1].split("]")[0] for line in r.stdout.splitlines() if "(NEEDED)" in line}
    assert "python" not in r.stdout.lower()
    assert needed <= {"libc.so.6", "libm.so.6"}, needed


# --------------------------------------------------------------------------- a C host without Python


def unpack(fmu, dest):
    with zipfile.ZipFile(fmu) as z:
        z.extractall(dest)
    md = read_model_description(fmu)
    so = next((Path(dest) / "binaries").glob("*/*.so"))
    return so, Path(dest) / "resources", md.guid


def run_host(host, fmi, fmu, dest, *args):
    so, res, token = unpack(fmu, dest)
    return subprocess.run(["env", "-i", str(host), str(fmi), str(so), f"{res}/", token, str(NW), str(NO), *args],
                          capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("fmi", [2, 3])
def test_c_host_checks_refusals_state_and_substeps(host, fmus, tmp_path, fmi):
    r = run_host(host, fmi, fmus["native", fmi], tmp_path, "checks")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "FAIL" not in r.stdout and r.stdout.count("ok ") >= 25
    # every refusal was logged with its reason
    for needle in ("doStep refused", "speed = ", "wheel_force_1 = nan", "wheel_force_1 = 1e+300", "step size",
                   "is an output",
                   "communication point", "not allowed in terminated"):
        assert needle in r.stderr, needle


def test_c_host_without_python_matches_pythonfmu(host, fmus, tmp_path):
    n = 1500
    r = run_host(host, 2, fmus["native", 2], tmp_path, "run", str(n))
    assert r.returncode == 0, r.stderr
    native = np.array([[float(x) for x in line.split()] for line in r.stdout.splitlines()])
    assert native.shape == (n, 3 * NW + NO)
    assert_same_outputs(step_fmpy(fmus["python", 2], forces(n)), native)



@pytest.mark.parametrize("fmi", [2, 3])
def test_c_host_under_sanitizers(sanitizers, host, fmus, tmp_path, fmi):
    """The refusals, state round trips, sub-steps and a passage with the runtime rebuilt from the
    FMU's own sources under AddressSanitizer and UBSan: no out-of-bounds access, use after free,
    leak or undefined behaviour, and the outputs of the optimised build (the same IEEE
    operations: 1e-12 is the native-vs-python bound, the builds should agree bit for bit)."""
    so = sanitizers.unpack(fmus["native", fmi], tmp_path / "san")
    args = (so, tmp_path / "san" / "resources", read_model_description(fmus["native", fmi]).guid, NW, NO)
    assert_clean(sanitizers.run_host(fmi, *args, "checks"))
    r = sanitizers.run_host(fmi, *args, "run", 400)
    assert_clean(r)
    plain = run_host(host, fmi, fmus["native", fmi], tmp_path / "plain", "run", "400")
    assert plain.returncode == 0, plain.stderr
    rows = [np.array([[float(x) for x in line.split()] for line in out.splitlines()])
            for out in (r.stdout, plain.stdout)]
    assert_same_outputs(*rows)


def test_sanitized_build_reports_a_planted_overflow(sanitizers, fmus, tmp_path):
    """The sanitizer test above can fail: a one-byte heap overflow planted in doStep's sources ends
    the sanitized run with AddressSanitizer's report."""
    def plant(src):
        c = src / "poro_fmu.c"
        text = c.read_text()
        line = "    s->time = t + h;\n    return ST_OK;"
        assert text.count(line) == 1
        bug = "    { volatile char *q = mem_alloc(c, 8); q[8] = 1; mem_free(c, (void *)q); }\n"
        c.write_text(text.replace(line, bug + line))

    so = sanitizers.unpack(fmus["native", 2], tmp_path / "bad", patch=plant)
    r = sanitizers.run_host(2, so, tmp_path / "bad" / "resources", read_model_description(fmus["native", 2]).guid,
                            NW, NO, "run", 3)
    assert r.returncode != 0 and "heap-buffer-overflow" in r.stderr, r.stderr[-2000:]

def test_c_runtime_refuses_a_bad_kernel_file(host, fmus, tmp_path):
    so, res, token = unpack(fmus["native", 2], tmp_path)
    data = (res / "kernels.bin").read_bytes()
    for bad, needle in ((data[:-4], "does not match its header"), (b"PK" + data[2:], "not a poro-model kernel"),
                        (data[:8] + b"\x07" + data[9:], "format_version 7"),
                        (data[:12] + b"\x44" + data[13:], "header size 68 is not supported")):
        (res / "kernels.bin").write_bytes(bad)
        r = subprocess.run(["env", "-i", str(host), "2", str(so), f"{res}/", token, str(NW), str(NO), "run", "1"],
                           capture_output=True, text=True, timeout=60)
        assert r.returncode != 0 and needle in r.stderr, r.stderr


@pytest.mark.parametrize("fmi", [2, 3])
def test_c_runtime_refuses_another_fmus_token(host, fmus, tmp_path, fmi):
    # a host that pairs these binaries with another build's modelDescription passes another
    # GUID / instantiation token: instantiation fails (NULL) with the reason logged; the
    # right token instantiates
    so, res, token = unpack(fmus["native", fmi], tmp_path)
    assert (res / "token.txt").read_text().strip() == token
    other = "{00000000-0000-0000-0000-000000000000}"
    r = subprocess.run(["env", "-i", str(host), str(fmi), str(so), f"{res}/", other, str(NW), str(NO), "run", "1"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode != 0 and f"token {other} is not this FMU's ({token})" in r.stderr, r.stderr
    r = subprocess.run(["env", "-i", str(host), str(fmi), str(so), f"{res}/", token, str(NW), str(NO), "run", "1"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr


# --------------------------------------------------------------------------- external checkers
def test_fmucheck_under_empty_environment(fmus, tmp_path):
    exe = TOOLS / "fmuCheck.linux64"
    _require_tool(exe)
    r = subprocess.run(["env", "-i", str(exe), "-h", "0.001", "-s", "0.5", "-o", str(tmp_path / "out.csv"),
                        str(fmus["native", 2])], capture_output=True, text=True, timeout=120)
    text = r.stdout + r.stderr
    assert r.returncode == 0 and "0 Error(s)" in text, text
    assert "Simulation finished successfully" in text


@pytest.mark.parametrize("fmi", [2, 3])
def test_fmusim_under_empty_environment(fmus, tmp_path, fmi):
    exe = TOOLS / "fmusim"
    _require_tool(exe)
    t = np.arange(0, 301) * DT
    header = "time," + ",".join(f"wheel_force_{i + 1}" for i in range(NW))
    rows = np.column_stack([t] + [6e4 + 1e4 * np.sin(20 * t * (i + 1)) for i in range(NW)])
    np.savetxt(tmp_path / "in.csv", rows, delimiter=",", header=header, comments="")
    out = tmp_path / f"out{fmi}.csv"
    r = subprocess.run(["env", "-i", str(exe), "--interface-type", "cs", "--stop-time", "0.3", "--output-interval",
                        "0.001", "--input-file", str(tmp_path / "in.csv"), "--output-file", str(out),
                        str(fmus["native", fmi])], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "error" not in (r.stdout + r.stderr).lower()
    res = np.genfromtxt(out, delimiter=",", names=True)
    assert res.size >= 300 and np.abs(res["rail_displacement_1"]).max() > 0


@pytest.mark.parametrize("fmi", [2, 3])
def test_fmutool_check(fmus, fmi):
    beside = Path(sys.executable).parent / "fmutool"   # the test venv's script, PATH or not
    exe = str(beside) if beside.is_file() else shutil.which("fmutool")
    if exe is None:
        pytest.skip("fmu_manipulation_toolbox (fmutool) not installed")
    r = subprocess.run([exe, "-input", str(fmus["native", fmi]), "-check"], capture_output=True, text=True,
                       timeout=120)
    text = r.stdout + r.stderr
    assert r.returncode == 0 and f"compliant with FMI-{fmi}.0" in text and "No semantic error" in text, text


def test_zig_cross_compiles_all_platforms(tmp_path):
    if find_zig() is None:
        pytest.skip("ziglang not installed (pip install 'poro-model[cross]')")
    synthetic(tmp_path / "k.bin", n_mem=40)
    fmu = build_fmu(tmp_path / "k.bin", tmp_path / "x.fmu", runtime="native", fmi=3)
    names = zipfile.ZipFile(fmu).namelist()
    for folder in ("x86_64-linux", "x86_64-windows", "x86_64-darwin", "aarch64-linux"):
        assert any(n.startswith(f"binaries/{folder}/") for n in names), folder
    objdump = shutil.which("objdump")
    if objdump:   # the linux binary asks for no glibc symbol version newer than 2.17
        so = next(n for n in names if n.startswith("binaries/x86_64-linux/"))
        zipfile.ZipFile(fmu).extract(so, tmp_path)
        text = subprocess.run([objdump, "-T", str(tmp_path / so)], capture_output=True, text=True).stdout
        versions = {tuple(int(x) for x in v.split(".")) for v in
                    (w.split("GLIBC_")[1].rstrip(")") for w in text.split() if "GLIBC_" in w)}
        assert versions and max(versions) <= (2, 17), versions


# --------------------------------------------------------------------------- the kernel file
def test_kernel_file_round_trip_and_trimming(tmp_path):
    tol = 5e-2      # large, so that the synthetic kernels' tails are trimmed
    data = synthetic(tmp_path / "k.bin", tolerance=tol)
    raw = (tmp_path / "k.bin").read_bytes()
    assert raw[:8] == b"POROKRN\0" and raw == encode_kernels(data, tol)
    k = load_kernels(tmp_path / "k.bin")
    assert k.n_track < N_MEM and k.tolerance == tol and k.n_xi < data["soil_xi"].size   # trimmed
    assert np.any(k.soil[0, :, 0] == 0) and np.any(k.soil[0, :, -1] == 0)
    for q in ("rail", "ballast"):
        ref = data[q]
        # each value: float32 rounding (6e-8 relative) or, where trimmed, below the tolerance
        assert np.abs(getattr(k, q) - ref).max() <= tol * np.abs(ref).max()
    i0 = np.searchsorted(data["soil_xi"], k.soil_xi[0])
    ref = data["soil"][:, i0:i0 + k.n_xi]
    assert np.abs(k.soil - ref).max() <= tol * np.abs(data["soil"]).max()
    untrimmed = decode_kernels(encode_kernels(data, 0.0))
    assert np.array_equal(untrimmed["rail"], data["rail"].astype(np.float32))   # float32 storage, exact


def test_kernel_file_refusals(tmp_path):
    synthetic(tmp_path / "k.bin")
    raw = (tmp_path / "k.bin").read_bytes()
    cases = {"npz": None, "does not match its header": raw[:-1], "not a poro-model kernel file": b"X" + raw[1:],
             "format_version 1 is not supported": raw[:8] + b"\x01" + raw[9:],
             "header size 68 is not supported": raw[:12] + b"\x44" + raw[13:]}
    np.savez(tmp_path / "bad.npz", dt=1e-3)
    for needle, content in cases.items():
        path = tmp_path / "bad.npz" if content is None else tmp_path / "bad.bin"
        if content is not None:
            path.write_bytes(content)
        with pytest.raises(KernelFileError, match=needle):
            load_kernels(path)
    assert not os.path.exists(tmp_path / "bad.fmu")


def test_python_runtime_refuses_fmi3(tmp_path):
    synthetic(tmp_path / "k.bin", n_mem=20)
    with pytest.raises(ValueError, match="FMI 2.0 only"):
        build_fmu(tmp_path / "k.bin", tmp_path / "x.fmu", runtime="python", fmi=3)


def test_cli_build_fmu_native_fmi3(cli, small_table_path, tmp_path):
    from poro_model.fmu.build import DEFAULT_CASE
    out = tmp_path / "x.fmu"
    r = cli("build-fmu", DEFAULT_CASE, "-o", out, "--table", small_table_path, "--wheels", "2.5,0",
            "--observers", "6:5", "--speed", "20", "--memory", "0.2", "--fmi", "3")
    assert r.returncode == 0, r.stderr
    assert "native runtime, FMI 3.0" in r.stdout and read_model_description(out).fmiVersion == "3.0"
    r = cli("build-fmu", DEFAULT_CASE, "-o", out, "--table", small_table_path, "--runtime", "python",
            "--fmi", "3")
    assert r.returncode == 2 and r.stderr.startswith("poro-model: error:") and "--fmi 3" in r.stderr


@pytest.mark.parametrize("fmi", [2, 3])
def test_fmpy_compiles_the_source_code_fmu(fmus, tmp_path, fmi):
    """The sources/ layout (FMI 2.0 <SourceFiles>, FMI 3.0 buildDescription.xml) is enough for a tool
    to compile the FMU: fmpy builds the binary with cmake; it gives the shipped binary's outputs."""
    if shutil.which("cmake") is None:
        pytest.skip("cmake not installed")
    from fmpy.build import build_platform_binary
    src = tmp_path / "src"
    with zipfile.ZipFile(fmus["native", fmi]) as z:
        z.extractall(src)
    shutil.rmtree(src / "binaries")
    build_platform_binary(str(src.resolve()))
    rebuilt = Path(shutil.make_archive(str(tmp_path / "rebuilt"), "zip", src)).rename(tmp_path / "rebuilt.fmu")
    F = forces(400)
    assert_same_outputs(step_fmpy(fmus["native", fmi], F), step_fmpy(rebuilt, F))
