"""dispersion, critical-speed, plots, and studies (local and on a real local Dask cluster)."""

import csv
import json
import os
import textwrap

import pytest

from poro_model.cli import main

CASES = "examples/cases"

CASE = """
[load]
amplitude = 1.0
half_length = 0.5
half_width = 0.5
frequency = 10.0
speed = 0.0
[[layers]]
model = "elastic"
thickness = 5.0
lambda = 2.0e8
mu = 1.0e8
rho = 1800.0
loss_factor = 0.05
[base]
model = "elastic"
lambda = 8.0e8
mu = 4.0e8
rho = 2000.0
loss_factor = 0.05
[numerics]
tolerance = 1e-2
"""

STUDY = """
case = "case.toml"
command = "response"
[grid]
speed = [0, 50]
"layers[0].mu" = [1.0e8, 1.5e8]
"""


def _run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_dispersion_json_and_plot(tmp_path, capsys):
    png = tmp_path / "d.png"
    rc, out, _ = _run(capsys, "dispersion", f"{CASES}/seed_4_2_track_K1e-9.toml", "--frequencies", "20:120:3",
                      "--modes", "2", "--track", "--plot", str(png), "--json")
    assert rc == 0
    d = json.loads(out)
    assert d["frequency"] == [20.0, 70.0, 120.0]
    assert len(d["phase_velocity"]) == 3 and all(len(r) == 2 for r in d["phase_velocity"])
    # the saturated layer's fundamental lies between its drained and undrained Rayleigh speeds
    assert all(242.0 < r[0] < 248.0 for r in d["phase_velocity"])
    assert d["track_phase_velocity"][0] is None and d["track_phase_velocity"][2] > 0  # below / on the branch
    assert png.stat().st_size > 10000


@pytest.mark.parametrize("argv, word", [
    (["--frequencies", "0,10"], "> 0"),
    (["--frequencies", "10", "--track"], "no [track]"),
    (["--frequencies", "10", "--plot", "/nonexistent/d.png"], "does not exist"),
])
def test_dispersion_bad_input(argv, word, capsys):
    rc, out, err = _run(capsys, "dispersion", f"{CASES}/seed_4_1_K1e-9.toml", *argv)
    assert rc == 2 and out == "" and word in err and err.count("\n") == 1


@pytest.mark.slow
def test_critical_speed_seed_track(tmp_path, capsys):
    png = tmp_path / "c.png"
    rc, out, _ = _run(capsys, "critical-speed", f"{CASES}/seed_4_2_track_K1e-9.toml", "--json",
                      "--plot", str(png), "--workers", "2")
    d = json.loads(out)
    di, mp = d["dispersion_intersection"], d["moving_load_peak"]
    assert rc == 0 and 240 < di["speed"] < 250 and 106 < di["frequency"] < 127
    assert 0.9 * di["speed"] < mp["speed"] < di["speed"] and mp["amplification"] > 1.0


def _study(tmp_path, text=STUDY):
    (tmp_path / "case.toml").write_text(CASE)
    (tmp_path / "study.toml").write_text(textwrap.dedent(text))
    return str(tmp_path / "study.toml")


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.reader(fh))


def test_study_local_and_resume(tmp_path, capsys):
    study = _study(tmp_path)
    out = tmp_path / "r.csv"
    rc, _, err = _run(capsys, "study", study, "-o", str(out), "--workers", "1")
    rows = _rows(out)
    assert rc == 0 and len(rows) == 5 and rows[0][:3] == ["task", "speed", "layers[0].mu"]
    assert all(r[-1] == "ok" for r in rows[1:]) and "4/4 tasks done" in err
    # the grid values reached the solver: a stiffer layer deflects less
    u = {(r[1], r[2]): float(r[3]) for r in rows[1:]}
    assert u[("0", "150000000.0")] < u[("0", "100000000.0")]
    # interrupted after two rows: a rerun computes only the other two and gives the same file
    with open(out, "w", newline="") as fh:
        csv.writer(fh).writerows(rows[:3])
    rc, js, err = _run(capsys, "study", study, "-o", str(out), "--workers", "1", "--json")
    s = json.loads(js)
    assert rc == 0 and s["computed"] == 2 and s["resumed"] == 2 and "resuming" in err
    assert _rows(out) == rows


@pytest.mark.parametrize("text, word", [
    ('case = "case.toml"\ncommand = "response"\n[grid]\nspeed = []\n', "non-empty"),
    ('case = "case.toml"\ncommand = "response"\n[grid]\n', "at least one key"),
    ('case = "case.toml"\ncommand = "response"\ncolour = 1\n[grid]\nspeed = [0]\n', "unknown key 'colour'"),
    ('case = "case.toml"\ncommand = "response"\n[grid]\n"layers[0].muu" = [1e8]\n', "unknown key 'muu'"),
    ('case = "case.toml"\ncommand = "response"\n[grid]\n"layers[3].mu" = [1e8]\n', "no layers[3]"),
    ('case = "case.toml"\ncommand = "respond"\n[grid]\nspeed = [0]\n', "not one of"),
    ('case = "case.toml"\ncommand = "response"\n[grid]\nspeed = [-1]\n', "speed"),
    ('case = "case.toml"\ncommand = "sweep"\n[grid]\nspeed = [0]\n', "speeds"),
])
def test_bad_study_files(tmp_path, capsys, text, word):
    rc, out, err = _run(capsys, "study", _study(tmp_path, text), "-o", str(tmp_path / "r.csv"))
    assert rc == 2 and out == "" and word in err and err.count("\n") == 1
    assert not (tmp_path / "r.csv").exists()


def test_study_on_a_local_dask_cluster_equals_the_local_run(tmp_path, capsys):
    distributed = pytest.importorskip("distributed")   # the [cluster] extra (in [test])
    study = _study(tmp_path)
    _run(capsys, "study", study, "-o", str(tmp_path / "local.csv"), "--workers", "1")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        rc, js, err = _run(capsys, "study", study, "-o", str(tmp_path / "dask.csv"),
                           "--scheduler", cluster.scheduler_address, "--json")
        workers = len(cluster.scheduler_info["workers"])
    assert rc == 0 and json.loads(js)["where"].startswith("tcp://127.0.0.1") and workers == 2
    assert _rows(tmp_path / "dask.csv") == _rows(tmp_path / "local.csv")


def test_plots_on_response_and_sweep(tmp_path, capsys):
    (tmp_path / "case.toml").write_text(CASE)
    case = str(tmp_path / "case.toml")
    rc, _, _ = _run(capsys, "response", case, "--x=-5,0,5", "--plot", str(tmp_path / "p.png"))
    assert rc == 0 and os.path.getsize(tmp_path / "p.png") > 10000
    # the map: a coarse 2-D FFT grid keeps the test fast (a ResolutionWarning says so on stderr)
    (tmp_path / "coarse.toml").write_text(CASE + 'nk = 128\nkmax = 8.0\nmethod = "line"\n')
    rc, _, _ = _run(capsys, "response", str(tmp_path / "coarse.toml"), "--speed", "50",
                    "--map", str(tmp_path / "m.png"))
    assert rc == 0 and os.path.getsize(tmp_path / "m.png") > 10000
    rc, _, _ = _run(capsys, "sweep", case, "--speeds", "0:50:2", "--workers", "1", "--plot", str(tmp_path / "s.png"))
    assert rc == 0 and os.path.getsize(tmp_path / "s.png") > 10000
    rc, _, err = _run(capsys, "response", case, "--plot", str(tmp_path / "q.png"))
    assert rc == 2 and "--x" in err


def test_receptance_plot_and_frequency_range(small_table_path, tmp_path, capsys):
    png = tmp_path / "r.png"
    rc, out, _ = _run(capsys, "receptance", str(small_table_path), "--speed", "20", "--frequency", "0:60:7",
                      "--plot", str(png), "--json")
    d = json.loads(out)
    assert rc == 0 and d["frequency"] == [0, 10, 20, 30, 40, 50, 60] and len(d["rail"]) == 7
    assert png.stat().st_size > 10000


def test_study_failed_task_is_retried_then_reported(tmp_path, capsys, monkeypatch):
    import poro_model.study as st

    real, calls = st.run_task, []

    def flaky(task):   # task 1 fails once, task 3 always (workers=1 runs in this process)
        i = len(calls)
        calls.append(task[0]["load"]["speed"])
        mu = task[0]["layers"][0]["mu"]
        if (task[0]["load"]["speed"], mu) == (0, 1.5e8) and calls.count(0) <= 2:
            raise RuntimeError(f"transient {i}")
        if (task[0]["load"]["speed"], mu) == (50, 1.5e8):
            raise RuntimeError("permanent")
        return real(task)

    monkeypatch.setattr(st, "run_task", flaky)
    study = _study(tmp_path)
    rc, js, err = _run(capsys, "study", study, "-o", str(tmp_path / "r.csv"), "--workers", "1", "--json")
    rows = {r[0]: r for r in _rows(tmp_path / "r.csv")[1:]}
    assert rc == 0 and json.loads(js)["failed"] == 1 and "task 3 error" in err
    assert rows["1"][-1] == "ok" and rows["3"][-1].startswith("error: RuntimeError: permanent (after 2 retries)")
    assert len(rows) == 4   # never dropped
