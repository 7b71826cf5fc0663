"""The error contract of the command line (README 'Error contract'), issue by issue, and a fuzz test.

Every bad input: exit 2, exactly one stderr line ``poro-model: error: ...``, empty stdout, no
new file. Sizes are refused from an estimate before any allocation; outputs are checked before
any work; Ctrl-C stops with one line and exit 130; pool workers die with their parent.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO, run_cli
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from poro_model.cli.common import atomic_output
from poro_model.fmu.build import DEFAULT_CASE

CASES = REPO / "examples" / "cases"
SEED = CASES / "seed_4_1_K1e-9.toml"
TRACK = CASES / "seed_4_2_track_K1e-9.toml"


def assert_usage_error(proc, *needles, cwd: Path | None = None, before=None):
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-3000:])
    assert proc.stdout == ""
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr[-3000:]
    assert lines[0].startswith("poro-model: error: "), lines[0]
    for n in needles:
        assert n in lines[0], (n, lines[0])
    if cwd is not None:
        assert sorted(os.listdir(cwd)) == before, "a file was left behind"


def _case(tmp_path, text, name="case.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def _edit(path, old, new):
    text = Path(path).read_text()
    assert old in text
    return text.replace(old, new, 1)


# --------------------------------------------------------------------------- sizes
@pytest.mark.parametrize("edit, needle", [
    (("amplitude = 1.0", "amplitude = 1" + "0" * 400), "too large for a float"),
    (("half_length = 0.15", "half_length = 1e-9"), "estimated"),
    ((None, "[numerics]\ntolerance = 1e-300"), "tolerance = 1e-300 is outside"),
    ((None, "[numerics]\nnk = 1000000000"), "GiB"),
    ((None, "[numerics]\nnk = 1" + "0" * 400), "401 digits"),
])
def test_unbounded_case_values_are_refused_with_an_estimate(tmp_path, edit, needle):
    old, new = edit
    text = DEFAULT_CASE.read_text() + "\n" + new + "\n" if old is None else _edit(DEFAULT_CASE, old, new)
    case = _case(tmp_path, text)
    before = sorted(os.listdir(tmp_path))
    t = time.perf_counter()
    assert_usage_error(run_cli("response", case, cwd=tmp_path), needle, cwd=tmp_path, before=before)
    assert time.perf_counter() - t < 20       # refused up front, not after minutes


@pytest.mark.parametrize("args, needle", [
    (["sweep", SEED, "--speeds", "0:400:99999999999999999999"], "limit of 10000"),
    (["response", SEED, "--x=1e6"], "estimated"),
    (["table", DEFAULT_CASE, "-o", "t.npz", "--dk", "1e-9"], "nodes"),
    (["table", DEFAULT_CASE, "-o", "t.npz", "--band", "1e9"], "nodes"),
    (["table", DEFAULT_CASE, "-o", "t.npz", "--max-speed", "1e6"], "nodes"),
    (["build-fmu", DEFAULT_CASE, "-o", "x.fmu", "--memory", "1e6"], "GiB"),
    (["build-fmu", DEFAULT_CASE, "-o", "x.fmu", "--wheels", ",".join(str(i) for i in range(200))],
     "limit of 64"),
])
def test_unbounded_options_are_refused_with_an_estimate(tmp_path, args, needle):
    before = sorted(os.listdir(tmp_path))
    assert_usage_error(run_cli(*args, cwd=tmp_path), needle, cwd=tmp_path, before=before)


# --------------------------------------------------------------------------- outputs
@pytest.mark.parametrize("cmd", [["table", DEFAULT_CASE], ["build-fmu", DEFAULT_CASE]])
@pytest.mark.parametrize("where, needle", [(".", "is a directory"), ("missing/x", "does not exist"),
                                           ("ro/x", "not writable")])
def test_output_paths_are_checked_before_any_work(tmp_path, cmd, where, needle):
    if where.startswith("ro") and os.geteuid() == 0:
        pytest.skip("root writes anywhere")
    (tmp_path / "ro").mkdir(mode=0o500)
    name = where + (".fmu" if cmd[0] == "build-fmu" and where != "." else ".npz" if where != "." else "")
    before = sorted(os.listdir(tmp_path))
    t = time.perf_counter()
    assert_usage_error(run_cli(*cmd, "-o", name, cwd=tmp_path), needle, cwd=tmp_path, before=before)
    assert time.perf_counter() - t < 20


def test_demo_checks_its_output_folder_and_duration_up_front(tmp_path):
    before = sorted(os.listdir(tmp_path))
    assert_usage_error(run_cli("demo", "--out", "missing/out", cwd=tmp_path), "does not exist",
                       cwd=tmp_path, before=before)
    for d in ("0.2", "0.1", "100"):
        assert_usage_error(run_cli("demo", "--duration", d, cwd=tmp_path), "--duration", "29.3",
                           cwd=tmp_path, before=before)
    help_text = run_cli("demo", "--help").stdout
    assert "0.3 < T" in help_text and "29.3 s" in help_text


def test_demo_rebuilds_a_damaged_cached_fmu(tmp_path, monkeypatch):
    from poro_model import demo

    built = []

    def fake_build(case, out, **kw):   # stands for the 50-90 s build: writes a valid zip
        with zipfile.ZipFile(out, "w") as z:
            z.writestr("modelDescription.xml", "<fmiModelDescription/>")
        built.append(out)
        from poro_model.fmu.build import BuiltFMU
        return BuiltFMU(Path(out), precursor=0.0, seconds=0.0)

    monkeypatch.setattr("poro_model.fmu.build.build_case_fmu", fake_build)
    fmu, reused, _ = demo.ensure_fmu(tmp_path)
    assert not reused and len(built) == 1
    assert demo.ensure_fmu(tmp_path)[1] is True          # a sound cache is reused
    data = fmu.read_bytes()
    fmu.write_bytes(data[: len(data) // 2])              # truncated: BadZipFile
    messages = []
    fmu2, reused, _ = demo.ensure_fmu(tmp_path, log=messages.append)
    assert not reused and len(built) == 2 and "damaged" in " ".join(messages)
    assert zipfile.ZipFile(fmu2).testzip() is None
    assert sorted(p.name for p in (tmp_path / "fmu").iterdir()) == [demo.FMU_NAME, demo.FMU_NAME + ".json"]


def test_demo_recomputes_a_damaged_or_changed_cached_table(tmp_path, monkeypatch):
    """The demo's shared table (an npz) is cached like its FMUs: reused when sound and its
    fingerprint (the envelope among it) matches; a truncated one or another envelope recomputes it."""
    from poro_model import demo

    made = []

    class FakeTable:        # stands for the table's seconds: save() writes an npz with its meta
        def save(self, path):
            with open(path, "wb") as fh:
                np.savez(fh, meta=np.array("{}"))
            return str(path)

    def fake_table(case, envelope, **kw):
        made.append(envelope)
        return FakeTable()

    monkeypatch.setattr("poro_model.fmu.build.case_table", fake_table)
    env = demo.table_envelope(30.0, (20.0, 70.0))
    path, reused, _ = demo.ensure_table(tmp_path, env)
    assert not reused and len(made) == 1 and made[0].max_speed == 70.0 and made[0].offsets == (7.5,)
    assert demo.ensure_table(tmp_path, env)[1] is True
    path.write_bytes(path.read_bytes()[:10])
    messages = []
    assert demo.ensure_table(tmp_path, env, log=messages.append)[1] is False and "damaged" in " ".join(messages)
    assert demo.ensure_table(tmp_path, demo.table_envelope(30.0, (20.0, 100.0)))[1] is False
    assert len(made) == 3 and made[-1].max_speed == 100.0
    assert sorted(p.name for p in (tmp_path / "fmu").iterdir()) == [demo.TABLE_NAME, demo.TABLE_NAME + ".json"]


# --------------------------------------------------------------------------- tables
@pytest.fixture(scope="module")
def table_file(small_table_path):
    return small_table_path


def _corrupt(src: Path, dst: Path, how: str) -> Path:
    z = dict(np.load(src, allow_pickle=False))
    if how == "flipped bit":
        data = bytearray(src.read_bytes())
        data[len(data) // 2] ^= 0x10
        dst.write_bytes(bytes(data))
        return dst
    if how == "missing array":
        z.pop("d_rail")
    elif how == "meta not JSON":
        z["meta"] = np.array("{not json")
    elif how == "object array":
        z["kx"] = np.array([1, "a"], dtype=object)
        np.savez(dst, **z, allow_pickle=True)
        return dst
    elif how == "wrong shape":
        z["d_sleeper"] = z["d_sleeper"][:, :-1]
    np.savez(dst, **z)
    return dst


@pytest.mark.parametrize("how", ["flipped bit", "missing array", "meta not JSON", "object array",
                                 "wrong shape"])
@pytest.mark.parametrize("cmd", ["receptance", "build-fmu"])
def test_corrupt_tables_give_one_line(tmp_path, table_file, how, cmd):
    bad = _corrupt(table_file, tmp_path / "bad.npz", how)
    before = sorted(os.listdir(tmp_path))
    if cmd == "receptance":
        args = ["receptance", bad, "--speed", "10", "--frequency", "5"]
    else:
        args = ["build-fmu", DEFAULT_CASE, "--table", bad, "-o", "x.fmu", "--observers", "30:5"]
    assert_usage_error(run_cli(*args, cwd=tmp_path), "bad.npz", cwd=tmp_path, before=before)


def test_build_fmu_refuses_a_table_of_another_case(tmp_path, table_file):
    other = _case(tmp_path, _edit(DEFAULT_CASE, "pad_stiffness = 60.0e6", "pad_stiffness = 90.0e6"))
    before = sorted(os.listdir(tmp_path))
    proc = run_cli("build-fmu", other, "--table", table_file, "-o", "x.fmu", "--observers", "30:5",
                   cwd=tmp_path)
    assert_usage_error(proc, "track.pad_stiffness", "90000000.0", "60000000.0", "--force",
                       cwd=tmp_path, before=before)


def test_corrupt_kernel_file_is_refused(tmp_path):
    from poro_model.fmu.build import build_fmu
    from poro_model.fmu.kernel_file import KernelFileError

    (tmp_path / "k.npz").write_bytes(b"PK\x03\x04 not a zip")
    with pytest.raises(KernelFileError):
        build_fmu(tmp_path / "k.npz", tmp_path / "k.fmu")
    assert not (tmp_path / "k.fmu").exists()


# --------------------------------------------------------------------------- warnings, cosmetics
def test_maximum_at_the_window_edge_is_warned(tmp_path):
    proc = run_cli("response", DEFAULT_CASE, "--speed", "1e6", "--json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    xs = data["grid"].get("window")
    assert data["warnings"] and "edge of the evaluation window" in data["warnings"][0], (data, xs)
    assert proc.stderr.count("poro-model: warning:") == 1


def test_far_observer_is_warned_before_the_build(tmp_path, monkeypatch, capsys):
    from poro_model import cli

    calls = []

    def fake_build(case, out, **kw):   # stands for the 50-90 s build
        from poro_model.fmu.build import BuiltFMU
        calls.append(out)
        Path(out).write_bytes(b"x")
        return BuiltFMU(Path(out), precursor=0.0, seconds=0.0)

    monkeypatch.setattr("poro_model.fmu.build.build_case_fmu", fake_build)
    code = cli.main(["build-fmu", str(DEFAULT_CASE), "-o", str(tmp_path / "x.fmu"), "--observers",
                     "1e9:7.5", "--json", "--quiet"])
    out, err = capsys.readouterr()
    assert code == 0 and calls
    data = json.loads(out)
    assert any("observer 1 at x = 1e+09 m" in w for w in data["warnings"])
    assert "poro-model: warning: observer 1" in err


def test_waves_text_labels_and_no_negative_zero(tmp_path):
    proc = run_cli("waves", CASES / "seed_4_1_viscoelastic1.toml", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "P_fast" not in proc.stdout and "P_slow" not in proc.stdout
    rows = [line.split() for line in proc.stdout.splitlines() if line.split()[-2:-1] and
            line.split()[-3:-2] in (["P"], ["S"])]
    assert len(rows) == 4, proc.stdout                     # P and S of the layer and the base
    assert all(r[-1] == "0" for r in rows), proc.stdout    # undamped: 0, not -0


# --------------------------------------------------------------------------- signals
_POOL_SCRIPT = """
import sys, time
from poro_model.parallel import parallel_map
def work(i):
    time.sleep(60)
if __name__ == "__main__":
    for _ in parallel_map(work, range(4), workers=2):
        pass
"""


def _children(pid):
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True, text=True).stdout
    return [int(p) for p in out.split()]


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as fh:
        return fh.read().split()[2] != "Z"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG, /proc")
def test_workers_die_with_a_killed_parent(tmp_path):
    script = tmp_path / "pool.py"
    script.write_text(_POOL_SCRIPT)
    env = dict(os.environ, PYTHONPATH=str(REPO))
    parent = subprocess.Popen([sys.executable, str(script)], env=env)
    try:
        for _ in range(100):
            kids = _children(parent.pid)
            if len(kids) >= 2:
                break
            time.sleep(0.1)
        assert len(kids) >= 2, "the pool did not start"
        time.sleep(0.5)
        parent.kill()
        parent.wait(10)
        deadline = time.time() + 5
        while time.time() < deadline and any(_alive(k) for k in kids):
            time.sleep(0.1)
        assert not any(_alive(k) for k in kids), "a worker outlived its parent"
    finally:
        if parent.poll() is None:
            parent.kill()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="process groups, /proc")
def test_ctrl_c_stops_within_a_second_with_one_line_and_130(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(REPO))
    # the command starts with SIGINT's default action, as a foreground program in a terminal: a
    # test run started as a background job of a non-interactive shell inherits SIGINT ignored
    # (POSIX), and a Python started so keeps ignoring it (the sweep then ran to its end, exit 0)
    proc = subprocess.Popen([sys.executable, "-m", "poro_model", "sweep", str(SEED), "--speeds", "0:100:8",
                             "--workers", "2", "--json"], cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        for _ in range(200):
            if len(_children(proc.pid)) >= 2:
                break
            time.sleep(0.1)
        kids = _children(proc.pid)
        assert kids, "the sweep did not start its pool"
        time.sleep(1.0)
        t = time.perf_counter()
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
        elapsed = time.perf_counter() - t
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, (proc.returncode, out[-300:], err)
    assert out == ""
    assert err.splitlines() == ["poro-model: interrupted (nothing was written)"], err
    assert elapsed < 1.5, elapsed      # 1 s, plus the interpreter's exit on a loaded machine
    time.sleep(0.5)
    assert not any(_alive(k) for k in kids)
    assert os.listdir(tmp_path) == []


# --------------------------------------------------------------------------- fuzz
#: option values that no option accepts (or that a stated limit refuses)
_JUNK = ["nan", "inf", "-inf", "", "x", "1,,2", "1e400", "0x", "1:2:3:4", "1e9:1", "0:400:99999999999"]
#: case values that no key accepts
_BAD_VALUES = ["nan", "inf", "-1.0", "1e400", "1" + "0" * 400, "\"x\"", "true", "[]", "{}", "-1e300"]
_KEYS = ["amplitude", "half_length", "half_width", "speed", "frequency", "thickness", "porosity", "mu",
         "lambda0", "permeability", "loss_factor", "E", "pad_stiffness", "ballast_half_width", "rho"]


def _mutated_case(tmp_path, key, value, extra):
    text = DEFAULT_CASE.read_text()
    lines = text.splitlines()
    for i, line in enumerate(lines):
        if line.split("=")[0].strip() == key:
            lines[i] = f"{key} = {value}"
            break
    text = "\n".join(lines) + "\n" + extra
    return _case(tmp_path, text, "fuzz.toml")


_COMMANDS = [
    lambda c, j: ["response", c, "--x", j],
    lambda c, j: ["response", c, "--speed", j],
    lambda c, j: ["sweep", c, "--speeds", j],
    lambda c, j: ["waves", c, "--frequency", j],
    lambda c, j: ["table", c, "-o", "t.npz", "--band", j],
    lambda c, j: ["table", c, "-o", "t.npz", "--dk", j],
    lambda c, j: ["build-fmu", c, "-o", "x.fmu", "--dt", j],
    lambda c, j: ["build-fmu", c, "-o", "x.fmu", "--memory", j],
    lambda c, j: ["build-fmu", c, "-o", "x.fmu", "--wheels", j],
    lambda c, j: ["receptance", c, "--speed", "1", "--frequency", j],
    lambda c, j: ["demo", "--duration", j, "--out", "d"],
    lambda c, j: ["dispersion", c, "--frequencies", j],
    lambda c, j: ["dispersion", c, "--frequencies", "10", "--modes", j],
    lambda c, j: ["critical-speed", c, "--workers", j],
    lambda c, j: ["response", c, "--x=1", "--plot", "missing/" + j + ".png"],
]


def _contract(tmp_path, args):
    before = sorted(os.listdir(tmp_path))
    proc = run_cli(*args, cwd=tmp_path, timeout=60)
    assert_usage_error(proc, cwd=tmp_path, before=before)


_FUZZ = dict(deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)


@settings(max_examples=6, **_FUZZ)
@given(key=st.sampled_from(_KEYS), value=st.sampled_from(_BAD_VALUES),
       extra=st.sampled_from(["", "[numerics]\ntolerance = 1e-300\n", "[numerics]\nnk = 1\n", "[bogus]\n",
                              "x = = 1\n", "[numerics]\nmethod = 'magic'\n"]),
       cmd=st.integers(0, 8))
def test_fuzz_malformed_case_files(tmp_path_factory, key, value, extra, cmd):
    tmp_path = tmp_path_factory.mktemp("fuzz")
    case = _mutated_case(tmp_path, key, value, extra)
    args = _COMMANDS[cmd](case.name, "1")
    if args[0] == "receptance":
        args = ["response", case.name]
    _contract(tmp_path, args)


@settings(max_examples=6, **_FUZZ)
@given(junk=st.sampled_from(_JUNK), cmd=st.integers(0, len(_COMMANDS) - 1))
def test_fuzz_bad_options(tmp_path_factory, junk, cmd):
    tmp_path = tmp_path_factory.mktemp("fuzz")
    (tmp_path / "case.toml").write_text(DEFAULT_CASE.read_text())
    _contract(tmp_path, _COMMANDS[cmd]("case.toml", junk))


@settings(max_examples=4, **_FUZZ)
@given(data=st.binary(min_size=0, max_size=300), prefix=st.sampled_from([b"", b"PK\x03\x04", b"\x93NUMPY"]))
def test_fuzz_table_files(tmp_path_factory, data, prefix):
    tmp_path = tmp_path_factory.mktemp("fuzz")
    (tmp_path / "t.npz").write_bytes(prefix + data)
    _contract(tmp_path, ["receptance", "t.npz", "--speed", "1", "--frequency", "1"])


@pytest.mark.slow
@settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck))
@given(key=st.sampled_from(_KEYS),
       value=st.one_of(st.sampled_from(_BAD_VALUES), st.floats(max_value=-1e-3).map(repr)),
       junk=st.one_of(st.sampled_from(_JUNK), st.text(alphabet="x,:;=", min_size=1, max_size=8)),
       cmd=st.integers(0, len(_COMMANDS) - 1), data=st.binary(max_size=2000))
def test_fuzz_long(tmp_path_factory, key, value, junk, cmd, data):
    tmp_path = tmp_path_factory.mktemp("fuzz")
    case = _mutated_case(tmp_path, key, value, "")
    _contract(tmp_path, ["response", case.name])
    case.write_text(DEFAULT_CASE.read_text())
    _contract(tmp_path, _COMMANDS[cmd](case.name, junk))
    case.unlink()
    (tmp_path / "t.npz").write_bytes(b"PK\x03\x04" + data)
    _contract(tmp_path, ["receptance", "t.npz", "--speed", "1", "--frequency", "1"])


def test_build_fmu_with_a_table_writes_only_the_fmu_and_warns_of_a_coarse_step(tmp_path, table_file):
    proc = run_cli("build-fmu", DEFAULT_CASE, "--table", table_file, "-o", "x.fmu", "--wheels", "0,2.5",
                   "--observers", "30:5", "--dt", "10", "--memory", "20", "--json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert os.listdir(tmp_path) == ["x.fmu"]                 # no part file, no build folder
    assert zipfile.ZipFile(tmp_path / "x.fmu").testzip() is None
    assert data["precursor"] > 0.05
    assert not any(".part" in m for m in data["messages"]), data["messages"]   # the final path only
    assert any("precursor energy fraction" in w and "--dt" in w for w in data["warnings"]), data
    assert "poro-model: warning: the kernels' largest precursor" in proc.stderr


_KILLED_WRITER = """
import sys, time
from pathlib import Path
from poro_model.cli.common import atomic_output
with atomic_output(Path(sys.argv[1])) as tmp:
    tmp.write_text("half")
    print("writing", flush=True)
    time.sleep(60)
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="SIGKILL")
def test_a_killed_writers_part_folder_is_removed_by_the_next_write(tmp_path):
    """SIGKILL cannot be caught, so the writer's clean-up never runs: the next write of the same
    path removes the part folder of the dead writer (and keeps a live writer's)."""
    script, out = tmp_path / "w.py", tmp_path / "out" / "x.csv"
    out.parent.mkdir()
    script.write_text(_KILLED_WRITER)
    env = dict(os.environ, PYTHONPATH=str(REPO))
    procs = [subprocess.Popen([sys.executable, str(script), str(out)], env=env, stdout=subprocess.PIPE,
                              text=True) for _ in range(2)]
    try:
        for p in procs:
            assert p.stdout.readline().strip() == "writing"
        procs[0].kill()
        procs[0].wait(10)
        assert len(list(out.parent.glob(".x.csv.*.part"))) == 2
        with atomic_output(out) as tmp:
            tmp.write_text("done")
        left = list(out.parent.glob(".x.csv.*.part"))
        assert [d.name.split(".")[3] for d in left] == [str(procs[1].pid)]   # the live one's only
        assert out.read_text() == "done"
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()


def _blas_threads(_):
    from threadpoolctl import threadpool_info

    return [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]


def test_workers_use_one_blas_thread():
    """Each pool worker runs its BLAS on one thread (the pool already fills the cores)."""
    from poro_model.parallel import ordered, parallel_map

    out = ordered(parallel_map(_blas_threads, [0, 1], workers=2), 2)
    assert all(out) and all(n == 1 for threads in out for n in threads), out


def test_jobs_in_this_process_use_one_blas_thread():
    """workers=1 runs the jobs here, each on one BLAS thread; the caller's setting returns after."""
    from poro_model.parallel import parallel_map

    before = _blas_threads(None)
    (_, inside), = list(parallel_map(_blas_threads, [0], workers=1))
    assert inside and all(n == 1 for n in inside), inside
    assert _blas_threads(None) == before
