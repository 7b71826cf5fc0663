"""The command line: bad input gives one line on stderr and exit code 2; --help works; the
output (JSON and tables) follows the README's usage contract.

Three groups:
- subprocess runs (``python -m poro_model``) for --help and bad input, which never reach a solver;
- in-process runs with stand-in solver modules, checking how the CLI passes options and shapes
  its output;
- subprocess runs with the real solvers, skipped only while poro_model.response / .waves do not
  exist yet.
"""

from __future__ import annotations

import json
import math
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from poro_model import cli
from poro_model.cli import common
from poro_model.response import MovingLoadResponse, SweepResult

CASES = Path(__file__).resolve().parent.parent / "examples" / "cases"
SEED = CASES / "seed_4_1_K1e-9.toml"
TRACK = CASES / "seed_4_2_track_K1e-9.toml"



def _case_text(**edits) -> str:
    """The seed case's text with 'key = value' lines replaced (first occurrence of each key)."""
    lines = SEED.read_text().splitlines()
    for key, new in edits.items():
        for i, line in enumerate(lines):
            if line.split("=")[0].strip() == key:
                lines[i] = new
                break
        else:
            raise KeyError(key)
    return "\n".join(lines) + "\n"


@pytest.fixture
def bad_case(tmp_path):
    def make(text: str) -> Path:
        p = tmp_path / "case.toml"
        p.write_text(text)
        return p
    return make


def _assert_usage_error(proc, *needles):
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert proc.stdout == ""
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("poro-model: error: ")
    for n in needles:
        assert n in lines[0], (n, lines[0])


# --- help ------------------------------------------------------------------------------------

@pytest.mark.parametrize("sub", [None, "response", "sweep", "waves"])
def test_help(cli, sub):
    proc = cli(*([sub] if sub else []), "--help")
    assert proc.returncode == 0, proc.stderr
    assert "usage: poro-model" in proc.stdout
    assert proc.stderr == ""
    if sub == "response":
        for opt in ("--speed", "--frequency", "--x", "--json", "--method"):
            assert opt in proc.stdout
    if sub == "sweep":
        assert "--speeds" in proc.stdout and "START:STOP:N" in proc.stdout


def test_version(cli):
    proc = cli("--version")
    assert proc.returncode == 0 and proc.stdout.startswith("poro-model ")


# --- bad input: subprocess ------------------------------------------------------------------

@pytest.mark.parametrize("edit, needles", [
    ({"porosity": "porosty = 0.4"}, ["porosty", "allowed keys"]),
    ({"porosity": "porosity = 1.3"}, ["layers[0].porosity = 1.3", "(0, 1)"]),
    ({"permeability": "# no permeability"}, ["'permeability'", "missing"]),
    ({"amplitude": "amplitude = \"1 N\""}, ["load.amplitude must be a number", "string"]),
    ({"half_width": "half_width = -0.15"}, ["load.half_width"]),
    ({"mu": "mu = 0.0"}, ["layers[0].mu"]),
    ({"model": "model = \"biott\""}, ["layers[0].model", "biott"]),
])
def test_bad_case_file(cli, bad_case, edit, needles):
    _assert_usage_error(cli("response", bad_case(_case_text(**edit)), "--json"), *needles)


def test_bad_case_file_in_every_subcommand(cli, bad_case):
    path = bad_case(_case_text(porosity="porosity = 1.3"))
    for args in (["response", path], ["sweep", path, "--speeds", "0:100:3"], ["waves", path, "--json"]):
        _assert_usage_error(cli(*args), "layers[0].porosity")


def test_rigid_base_without_layers(cli, bad_case):
    text = '[load]\namplitude = 1.0\nhalf_length = 0.15\nhalf_width = 0.15\n[base]\nmodel = "rigid"\n'
    _assert_usage_error(cli("response", bad_case(text)), "rigid base with no layers needs a [track]")


def test_invalid_toml(cli, bad_case):
    _assert_usage_error(cli("waves", bad_case("[load\n")), "not valid TOML")


def test_missing_file(cli, tmp_path):
    _assert_usage_error(cli("response", tmp_path / "nope.toml"), "nope.toml", "does not exist")


@pytest.mark.parametrize("args, needles", [
    (["response", SEED, "--speed", "abc"], ["--speed", "'abc'"]),
    (["response", SEED, "--speed", "-5"], ["--speed", ">= 0"]),
    (["response", SEED, "--speed", "inf"], ["--speed", "finite"]),
    (["response", SEED, "--frequency", "-1"], ["--frequency", ">= 0"]),
    (["response", SEED, "--frequency", "nan"], ["--frequency"]),
    (["response", SEED, "--x", "1,,2"], ["--x"]),
    (["response", SEED, "--x", "1,a"], ["--x", "'a'"]),
    (["response", SEED, "--method", "fft"], ["--method", "fft2"]),
    (["response", SEED, "--bogus"], ["--bogus"]),
    (["response"], ["CASE"]),
    (["sweep", SEED], ["--speeds"]),
    (["sweep", SEED, "--speeds", "0:100"], ["--speeds", "START:STOP:N"]),
    (["sweep", SEED, "--speeds", "0:100:3:4"], ["--speeds", "START:STOP:N"]),
    (["sweep", SEED, "--speeds", "0:100:0"], ["--speeds", "N must be an integer >= 1"]),
    (["sweep", SEED, "--speeds", "0:100:2.5"], ["--speeds", "N must be an integer >= 1"]),
    (["sweep", SEED, "--speeds", "0:100:-3"], ["--speeds", "N must be an integer >= 1"]),
    (["sweep", SEED, "--speeds", "100:0:3"], ["--speeds", "START must be <= STOP"]),
    (["sweep", SEED, "--speeds=-10:100:3"], ["--speeds", ">= 0"]),
    (["sweep", SEED, "--speeds", "a:100:3"], ["--speeds"]),
    (["sweep", SEED, "--speeds", "0:100:1"], ["--speeds", "N = 1"]),
    (["waves", SEED, "--speed", "3"], ["--speed"]),
    (["nosuch", SEED], ["nosuch", "response"]),
    ([], ["SUBCOMMAND"]),
])
def test_bad_options(cli, args, needles):
    _assert_usage_error(cli(*args), *needles)


# --- option parsing (in process) ----------------------------------------------------------------

def test_speeds_parsing():
    assert common.speeds_option("0:300:4") == [0.0, 100.0, 200.0, 300.0]
    assert common.speeds_option("50:50:1") == [50.0]
    s = common.speeds_option("0:1:11")
    assert len(s) == 11 and s[0] == 0.0 and s[-1] == 1.0


def test_x_parsing():
    assert common.number_list("-5, 0,2.5") == [-5.0, 0.0, 2.5]


# --- output shape with stand-in solvers (in process) ---------------------------------------------

class _Recorder:
    def __init__(self):
        self.calls = []


@pytest.fixture
def fake_solvers(monkeypatch):
    """Stand-in poro_model.response and poro_model.ground.waves modules recording their calls."""
    rec = _Recorder()
    resp = types.ModuleType("poro_model.response")

    def moving_load_response(ground, load, *, method="auto", x=None, numerics=None, track=None):
        rec.calls.append(("response", load, method, x, numerics, track))
        xs = np.asarray(x if x is not None else np.linspace(-10, 10, 5), dtype=float)
        u = (1e-9 + 2e-10j) * np.exp(-xs ** 2)
        lines = {q: 2 * u for q in ("rail", "sleeper", "ballast")} if track is not None else {}
        return MovingLoadResponse(x=xs, u_z=u, y=0.0, speed=load.speed, frequency=load.frequency,
                                  omega=load.omega, method="line",
                                  grid={"nk": np.int64(64), "kmax": np.float64(40.0)},
                                  u_origin=complex(1e-9, 2e-10), **lines)

    def sweep(ground, load, speeds, *, method="auto", numerics=None, track=None, workers=None,
              progress=None):
        rec.calls.append(("sweep", load, method, list(speeds), numerics))
        speeds = np.asarray(speeds, dtype=float)
        u = 2e-9 * (1 + speeds / 100.0)
        return SweepResult(speed=speeds, u_max=u, u_max_normalized=u / 2e-9, frequency=load.frequency,
                           u_max_at_zero_speed=2e-9, method=method)

    resp.moving_load_response = moving_load_response
    resp.sweep = sweep
    waves = types.ModuleType("poro_model.ground.waves")

    def media_waves(ground, frequency):
        rec.calls.append(("waves", frequency))
        w = lambda s, a: {"speed": s, "attenuation": a}  # noqa: E731
        return [{"model": "biot", "P_fast": w(2006.0, 1e-3), "P_slow": w(19.0, 5.0), "S": w(260.0, 1e-4),
                 "rayleigh": {"speed": 243.0}},
                {"model": "elastic", "P_fast": w(2.0e4, 0.0), "S": w(7000.0, 0.0), "rayleigh": {"speed": 6500.0}}]

    waves.media_waves = media_waves
    monkeypatch.setitem(sys.modules, "poro_model.response", resp)
    monkeypatch.setitem(sys.modules, "poro_model.ground.waves", waves)
    return rec


def _run(capsys, *args):
    code = cli.main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def test_response_json_with_overrides(fake_solvers, capsys):
    code, out, err = _run(capsys, "response", SEED, "--speed", "120", "--frequency", "0",
                          "--method", "fft2", "--x=-1,0,1", "--json")
    assert code == 0 and err == ""
    data = json.loads(out)
    assert out.count("\n") == 1  # one JSON object on one line
    for key in ("u_max", "x_at_max", "u_origin", "speed", "frequency", "line"):
        assert key in data
    assert data["speed"] == 120.0 and data["frequency"] == 0.0
    assert data["u_origin"] == [1e-9, 2e-10]
    assert data["line"]["x"] == [-1.0, 0.0, 1.0]
    assert len(data["line"]["u_z"]) == 3 and all(len(v) == 2 for v in data["line"]["u_z"])
    assert data["grid"] == {"nk": 64, "kmax": 40.0}
    _, load, method, x, numerics, track = fake_solvers.calls[-1]
    assert (load.speed, load.frequency, method, x, numerics, track) == \
        (120.0, 0.0, "fft2", [-1.0, 0.0, 1.0], {}, None)


def test_response_defaults_from_case(fake_solvers, capsys, bad_case):
    path = bad_case(SEED.read_text() + '\n[numerics]\nmethod = "line"\nnk = 256\n')
    code, out, _ = _run(capsys, "response", path, "--json")
    assert code == 0
    data = json.loads(out)
    assert "line" not in data
    _, load, method, x, numerics, _ = fake_solvers.calls[-1]
    assert (load.speed, load.frequency, method, x) == (0.0, 64.0, "line", None)
    assert numerics == {"method": "line", "nk": 256}


def test_response_table(fake_solvers, capsys):
    code, out, err = _run(capsys, "response", SEED, "--x", "0,2")
    assert code == 0 and err == ""
    assert "u_max" in out and "x_at_max" in out and "u_origin" in out
    assert "Re u_z" in out and out.count("\n") >= 9


def test_sweep_normalises_by_zero_speed(fake_solvers, capsys):
    code, out, _ = _run(capsys, "sweep", SEED, "--speeds", "100:300:3", "--json")
    assert code == 0
    data = json.loads(out)
    assert data["speed"] == [100.0, 200.0, 300.0]
    assert data["u_max"] == pytest.approx([4e-9, 6e-9, 8e-9])
    assert data["u_max_normalized"] == pytest.approx([2.0, 3.0, 4.0])
    assert fake_solvers.calls[-1][3] == [100.0, 200.0, 300.0]  # the sweep normalises by c = 0
    code, out, _ = _run(capsys, "sweep", SEED, "--speeds", "0:100:2", "--json", "--frequency", "1")
    data = json.loads(out)
    assert data["u_max_normalized"] == pytest.approx([1.0, 2.0]) and data["frequency"] == 1.0
    assert fake_solvers.calls[-1][3] == [0.0, 100.0]
    code, out, _ = _run(capsys, "sweep", SEED, "--speeds", "0:100:2")
    assert code == 0 and "u_max/u_max(c=0)" in out


def test_waves(fake_solvers, capsys):
    code, out, _ = _run(capsys, "waves", SEED, "--json", "--frequency", "1")
    assert code == 0
    data = json.loads(out)
    assert data["frequency"] == 1.0 and len(data["media"]) == 2
    assert fake_solvers.calls[-1] == ("waves", 1.0)
    code, out, _ = _run(capsys, "waves", SEED)
    assert code == 0 and "P_slow" in out and "layers[0]" in out and "base" in out


def test_track_case_passes_the_track(fake_solvers, capsys):
    code, out, err = _run(capsys, "response", TRACK, "--json", "--x", "0,1")
    assert code == 0 and err == ""
    data = json.loads(out)
    assert fake_solvers.calls[-1][-1] is not None
    assert data["rail_max"] == pytest.approx(2 * data["u_max"])
    assert set(data["line"]) == {"x", "u_z", "rail", "sleeper", "ballast"}


def test_json_is_strict():
    assert common.dumps({"a": float("inf"), "b": np.float64(1.5), "c": 1 + 2j}) == \
        '{"a": null, "b": 1.5, "c": [1.0, 2.0]}'


# --- the real solvers --------------------------------------------------------------------------

def test_real_response_json(cli):
    proc = cli("response", SEED, "--json", "--x", "0,1")
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    for key in ("u_max", "x_at_max", "u_origin", "line"):
        assert key in data
    assert math.isfinite(data["u_max"]) and data["u_max"] > 0
    assert math.isfinite(data["x_at_max"])
    assert len(data["u_origin"]) == 2
    assert data["line"]["x"] == [0.0, 1.0] and len(data["line"]["u_z"]) == 2
    assert abs(complex(*data["u_origin"])) <= data["u_max"] * (1 + 1e-3)


def test_real_sweep_json(cli):
    proc = cli("sweep", SEED, "--speeds", "0:100:2", "--json")
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert data["speed"] == [0.0, 100.0]
    assert len(data["u_max"]) == 2 and all(math.isfinite(u) and u > 0 for u in data["u_max"])
    assert data["u_max_normalized"][0] == pytest.approx(1.0)


def test_real_waves_json(cli):
    proc = cli("waves", SEED, "--json")
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert data["frequency"] == 64.0
    layer, base = data["media"]
    assert layer["model"] == "biot" and base["model"] == "elastic"
    for key in ("P_fast", "P_slow", "S"):
        assert layer[key]["speed"] > 0 and "attenuation" in layer[key]
    assert 0 < layer["rayleigh"]["speed"] < layer["S"]["speed"]
