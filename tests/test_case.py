"""Case files: the examples parse to the seed paper's values; every kind of bad input is a
CaseError whose one-line message names the offending key."""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path

import pytest

from poro_model.case import Case, CaseError, load_case
from poro_model.ground.layers import Ground, Layer, Rigid
from poro_model.ground.materials import BiotMedium, ElasticMedium
from poro_model.loads import RectangularLoad
from poro_model.track import Track

CASES_DIR = Path(__file__).resolve().parent.parent / "examples" / "cases"

EXPECTED_CASES = {
    "seed_4_1_K1e-9.toml", "seed_4_1_K1e-7.toml",
    "seed_4_1_viscoelastic1.toml", "seed_4_1_viscoelastic2.toml",
    "seed_4_2_no_track_K1e-9.toml", "seed_4_2_no_track_K1e-7.toml",
    "seed_4_2_track_K1e-9.toml", "seed_4_2_track_K1e-7.toml",
}


def _doc(name="seed_4_2_track_K1e-9.toml") -> dict:
    with open(CASES_DIR / name, "rb") as fh:
        return tomllib.load(fh)


def _error(data) -> str:
    with pytest.raises(CaseError) as info:
        load_case(data)
    msg = str(info.value)
    assert "\n" not in msg, "error messages are one line"
    return msg


# --- the example cases -----------------------------------------------------------------------

def test_all_expected_examples_exist(example_cases):
    assert EXPECTED_CASES <= {p.name for p in example_cases}


@pytest.mark.parametrize("name", sorted(EXPECTED_CASES))
def test_example_parses(name):
    case = load_case(CASES_DIR / name)
    assert isinstance(case, Case)
    assert isinstance(case.ground, Ground)
    assert isinstance(case.load, RectangularLoad)
    assert case.source.endswith(name)
    assert len(case.ground.layers) == 1
    layer = case.ground.layers[0]
    assert isinstance(layer, Layer) and layer.thickness == 18.0
    base = case.ground.base
    assert isinstance(base, ElasticMedium)
    assert (base.lam, base.mu, base.rho) == (2.33e11, 1.0e11, 2000.0)
    load = case.load
    assert (load.amplitude, load.half_length, load.frequency, load.speed) == (1.0, 0.15, 64.0, 0.0)
    assert load.half_width == (0.15 if name.startswith("seed_4_1") else 0.8)
    assert (case.track is not None) == name.startswith("seed_4_2_track")
    assert case.numerics == {}


@pytest.mark.parametrize("K", ["1e-9", "1e-7"])
def test_seed_4_1_biot_soil(K):
    med = load_case(CASES_DIR / f"seed_4_1_K{K}.toml").ground.layers[0].medium
    assert isinstance(med, BiotMedium)
    assert (med.lambda0, med.mu, med.rho_s, med.rho_f) == (2.33e8, 1.0e8, 1816.0, 1000.0)
    assert (med.porosity, med.beta, med.m, med.tortuosity) == (0.4, 1.0, 5.56e9, 1.0)
    assert med.permeability == float(K)
    assert med.loss_factor == 0.0
    assert abs(med.shear_speed - 260.0) < 1.5  # the paper's v_S = 260 m/s for phi = 0.4


@pytest.mark.parametrize("v, rho, vs", [(1, 1816.0, 235), (2, 1490.0, 259)])
def test_viscoelastic_soils(v, rho, vs):
    med = load_case(CASES_DIR / f"seed_4_1_viscoelastic{v}.toml").ground.layers[0].medium
    assert isinstance(med, ElasticMedium)
    assert (med.lam, med.mu, med.rho) == (2.33e8, 1.0e8, rho)
    assert round(med.shear_speed) == vs  # the speeds the paper quotes in section 4.1.2


@pytest.mark.parametrize("K", ["1e-9", "1e-7"])
def test_seed_4_2_cases(K):
    no_track = load_case(CASES_DIR / f"seed_4_2_no_track_K{K}.toml")
    track = load_case(CASES_DIR / f"seed_4_2_track_K{K}.toml")
    assert no_track.ground == track.ground == load_case(CASES_DIR / f"seed_4_1_K{K}.toml").ground
    assert no_track.load == track.load
    assert track.track == Track(
        E=2.11e11, I=3.055e-5, rail_mass=60.34, pad_stiffness=60.0e6,
        sleeper_mass=191.0, ballast_mass=1200.0, ballast_stiffness=3.15e8,
        ballast_half_width=0.8, pad_loss=0.2, ballast_loss=1.0,
    )


def test_load_case_accepts_dict_and_path_str():
    a = load_case(_doc())
    b = load_case(str(CASES_DIR / "seed_4_2_track_K1e-9.toml"))
    assert a.ground == b.ground and a.load == b.load and a.track == b.track
    assert a.source is None


def test_optional_keys_default():
    doc = _doc()
    for k in ("frequency", "speed"):
        del doc["load"][k]
    del doc["layers"][0]["loss_factor"]
    del doc["track"]["pad_loss"], doc["track"]["ballast_loss"]
    case = load_case(doc)
    assert case.load.frequency == 0.0 and case.load.speed == 0.0
    assert case.ground.layers[0].medium.loss_factor == 0.0
    assert case.track.pad_loss == 0.0 and case.track.ballast_loss == 0.0


def test_integers_are_accepted_as_numbers():
    doc = _doc()
    doc["load"]["amplitude"] = 2
    doc["layers"][0]["thickness"] = 18
    case = load_case(doc)
    assert case.load.amplitude == 2.0 and isinstance(case.load.amplitude, float)


def test_numerics_table():
    doc = _doc()
    doc["numerics"] = {"kmax": 120.0, "nk": 2048, "method": "fft2", "ky_nodes": 64, "tolerance": 1e-4}
    assert load_case(doc).numerics == doc["numerics"]
    doc["numerics"] = {}
    assert load_case(doc).numerics == {}


def test_case_is_frozen():
    case = load_case(_doc())
    with pytest.raises(dataclasses.FrozenInstanceError):
        case.load = None


def test_with_load_overrides_and_validates():
    case = load_case(_doc())
    faster = case.with_load(speed=120.0, frequency=0.0)
    assert faster.load.speed == 120.0 and faster.load.frequency == 0.0
    assert case.load.speed == 0.0
    with pytest.raises(CaseError, match="speed"):
        case.with_load(speed=-1.0)


# --- layers and bases ----------------------------------------------------------------------

def test_zero_layers_half_space():
    doc = _doc("seed_4_1_K1e-9.toml")
    doc["layers"] = []
    case = load_case(doc)
    assert case.ground.layers == ()
    del doc["layers"]
    assert load_case(doc).ground.layers == ()


def test_biot_base_and_several_layers():
    doc = _doc("seed_4_1_K1e-9.toml")
    biot = dict(doc["layers"][0])
    elastic = _doc("seed_4_1_viscoelastic1.toml")["layers"][0]
    doc["layers"] = [biot, elastic, biot]
    base = {k: v for k, v in biot.items() if k != "thickness"}
    doc["base"] = base
    case = load_case(doc)
    assert [type(l.medium) for l in case.ground.layers] == [BiotMedium, ElasticMedium, BiotMedium]
    assert isinstance(case.ground.base, BiotMedium)


def test_rigid_base_with_layers():
    doc = _doc("seed_4_1_K1e-9.toml")
    doc["base"] = {"model": "rigid"}
    assert isinstance(load_case(doc).ground.base, Rigid)


def test_rigid_base_without_layers_needs_track():
    doc = _doc("seed_4_1_K1e-9.toml")
    doc["base"] = {"model": "rigid"}
    doc["layers"] = []
    msg = _error(doc)
    assert "rigid base with no layers needs a [track]" in msg
    doc["track"] = _doc()["track"]
    case = load_case(doc)
    assert isinstance(case.ground.base, Rigid) and case.track is not None


def test_rigid_base_takes_no_other_keys():
    doc = _doc()
    doc["base"] = {"model": "rigid", "lambda": 2.33e11}
    msg = _error(doc)
    assert "'lambda'" in msg and "rigid" in msg


# --- unknown keys ----------------------------------------------------------------------------

@pytest.mark.parametrize("where", ["top", "load", "layers", "base", "track", "numerics"])
def test_unknown_key_is_named_with_allowed_keys(where):
    doc = _doc()
    doc["numerics"] = {}
    table = {"top": doc, "load": doc["load"], "layers": doc["layers"][0], "base": doc["base"],
             "track": doc["track"], "numerics": doc["numerics"]}[where]
    table["porosty"] = 0.4
    msg = _error(doc)
    assert "unknown key 'porosty'" in msg
    assert "allowed keys" in msg
    if where == "layers":
        assert "layers[0]" in msg and "porosity" in msg and "permeability" in msg
    if where == "load":
        assert "half_length" in msg
    if where == "track":
        assert "ballast_half_width" in msg
    if where == "numerics":
        assert "kmax" in msg


def test_key_of_other_model_is_unknown():
    doc = _doc()
    doc["layers"][0]["rho"] = 1800.0  # an elastic key in a Biot layer
    msg = _error(doc)
    assert "unknown key 'rho'" in msg and "biot" in msg
    doc = _doc()
    doc["base"]["lambda0"] = 1.0  # a Biot key in an elastic base
    msg = _error(doc)
    assert "unknown key 'lambda0'" in msg and "[base]" in msg


def test_second_layer_is_numbered():
    doc = _doc()
    doc["layers"].append(dict(doc["layers"][0], extra=1.0))
    assert "layers[1]" in _error(doc)


# --- missing keys ------------------------------------------------------------------------------

@pytest.mark.parametrize("table, key", [
    ("load", "amplitude"), ("load", "half_length"), ("load", "half_width"),
    ("layers", "thickness"), ("layers", "permeability"), ("layers", "model"), ("layers", "m"),
    ("base", "mu"), ("base", "model"), ("track", "E"), ("track", "ballast_half_width"),
])
def test_missing_required_key_is_named(table, key):
    doc = _doc()
    t = doc["layers"][0] if table == "layers" else doc[table]
    del t[key]
    msg = _error(doc)
    assert f"'{key}'" in msg and "missing" in msg


@pytest.mark.parametrize("table", ["load", "base"])
def test_missing_required_table(table):
    doc = _doc()
    del doc[table]
    msg = _error(doc)
    assert f"'{table}'" in msg and "missing" in msg


def test_missing_elastic_key():
    doc = _doc("seed_4_1_viscoelastic1.toml")
    del doc["layers"][0]["lambda"]
    assert "'lambda'" in _error(doc)


# --- values out of range (from the dataclasses) -------------------------------------------------

def test_porosity_out_of_range():
    doc = _doc()
    doc["layers"].append(dict(doc["layers"][0]))
    doc["layers"][1]["porosity"] = 1.3
    msg = _error(doc)
    assert msg == "layers[1].porosity = 1.3 is outside the allowed range (0, 1)"


@pytest.mark.parametrize("table, key, value", [
    ("load", "amplitude", 0.0), ("load", "amplitude", -1.0), ("load", "half_length", 0.0),
    ("load", "half_width", -0.8), ("load", "frequency", -1.0), ("load", "speed", -10.0),
    ("layers", "thickness", 0.0), ("layers", "permeability", 0.0), ("layers", "mu", -1.0),
    ("layers", "beta", 0.2), ("layers", "tortuosity", 0.5), ("layers", "loss_factor", 1.5),
    ("base", "rho", 0.0), ("base", "mu", 0.0),
    ("track", "E", 0.0), ("track", "pad_loss", -0.1), ("track", "ballast_half_width", 0.0),
    ("track", "sleeper_mass", -1.0),
])
def test_out_of_range_is_named_with_its_path(table, key, value):
    doc = _doc()
    t = doc["layers"][0] if table == "layers" else doc[table]
    t[key] = value
    msg = _error(doc)
    path = "layers[0]" if table == "layers" else table
    assert msg.startswith(f"{path}.{key}"), msg


def test_elastic_lambda_out_of_range_is_named():
    doc = _doc("seed_4_1_viscoelastic1.toml")
    doc["layers"][0]["lambda"] = -1.0e8
    assert _error(doc).startswith("layers[0].lambda")


def test_non_finite_is_rejected():
    doc = _doc()
    doc["load"]["half_width"] = math.inf
    assert "load.half_width" in _error(doc)
    doc = _doc()
    doc["layers"][0]["mu"] = math.nan
    assert "layers[0].mu" in _error(doc)


# --- wrong types ------------------------------------------------------------------------------

@pytest.mark.parametrize("table, key, value, kind", [
    ("load", "amplitude", "1.0", "string"), ("layers", "porosity", "0.4", "string"),
    ("base", "lambda", True, "boolean"), ("track", "I", [1.0], "array"),
    ("layers", "model", 1, "int"), ("load", "speed", {"a": 1}, "table"),
])
def test_type_errors_are_named(table, key, value, kind):
    doc = _doc()
    t = doc["layers"][0] if table == "layers" else doc[table]
    t[key] = value
    msg = _error(doc)
    path = "layers[0]" if table == "layers" else table
    assert f"{path}.{key} must be a" in msg and kind in msg


def test_unknown_model_is_named():
    doc = _doc()
    doc["layers"][0]["model"] = "biott"
    msg = _error(doc)
    assert "layers[0].model" in msg and "'biott'" in msg and "elastic" in msg
    doc = _doc()
    doc["base"]["model"] = "granite"
    assert "base.model" in _error(doc)


@pytest.mark.parametrize("value", [{"model": "biot"}, 3, "x"])
def test_layers_must_be_array_of_tables(value):
    doc = _doc()
    doc["layers"] = value
    assert "layers" in _error(doc)


def test_table_must_be_table():
    doc = _doc()
    doc["load"] = 1.0
    assert "[load] must be a table" in _error(doc)


@pytest.mark.parametrize("key, value, text", [
    ("nk", 2048.0, "numerics.nk must be an integer"), ("nk", 1, "numerics.nk"),
    ("ky_nodes", 0, "numerics.ky_nodes"), ("kmax", -5.0, "numerics.kmax"),
    ("kmax", "120", "numerics.kmax must be a number"), ("tolerance", 0.0, "numerics.tolerance"),
    ("method", "fft", "numerics.method"), ("method", 2, "numerics.method must be a string"),
])
def test_numerics_validation(key, value, text):
    doc = _doc()
    doc["numerics"] = {key: value}
    assert text in _error(doc)


# --- files -----------------------------------------------------------------------------------

def test_missing_file(tmp_path):
    msg = _error(tmp_path / "nope.toml")
    assert "nope.toml" in msg and "does not exist" in msg


def test_invalid_toml(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("[load]\namplitude = = 1\n")
    msg = _error(p)
    assert "bad.toml" in msg and "not valid TOML" in msg


def test_directory(tmp_path):
    assert "directory" in _error(tmp_path)


# --- damping laws -----------------------------------------------------------------------------

def test_damping_keys_of_track_and_layers():
    doc = _doc()
    doc["track"].update(damping="constant-loss", damping_band=[2, 200.0], damping_frequency=30.0)
    doc["layers"][0].update(loss_factor=0.03, damping="constant-loss", damping_band=[1.0, 150.0],
                            damping_frequency=20)
    case = load_case(doc)
    assert (case.track.damping, case.track.damping_band, case.track.damping_frequency) == \
        ("constant-loss", (2.0, 200.0), 30.0)
    med = case.ground.layers[0].medium
    assert (med.damping, med.damping_band, med.damping_frequency) == ("constant-loss", (1.0, 150.0), 20.0)
    # defaults: the seed's hysteretic law everywhere, band [1, 100] Hz, reference 64 Hz
    plain = load_case(_doc())
    assert plain.track.damping == "hysteretic" and plain.ground.base.damping == "hysteretic"
    assert plain.track.damping_band == (1.0, 100.0) and plain.ground.layers[0].medium.damping_frequency == 64.0


@pytest.mark.parametrize("table, changes, start, text", [
    ("track", {"damping": "coulomb"}, "track.damping", "'constant-loss'"),
    ("track", {"damping_band": [100.0, 1.0]}, "track.damping_band", "0 < f_min < f_max"),
    ("track", {"damping_band": [1.0]}, "track.damping_band", "two numbers"),
    ("track", {"damping_band": "1-100"}, "track.damping_band", "string"),
    ("track", {"damping": "constant-loss", "damping_frequency": 500.0}, "track.damping_frequency",
     "must lie in damping_band [1, 100]"),
    ("track", {"damping": "constant-loss", "ballast_loss": 2.5}, "track.ballast_loss", "[0, 2]"),
    ("track", {"damping": "constant-loss", "ballast_loss": 2.0, "damping_band": [0.001, 1000.0],
               "damping_frequency": 10.0}, "track.ballast_loss", "static stiffness"),
    ("layers", {"damping": "viscous"}, "layers[0].damping", "'hysteretic', 'constant-loss'"),
    ("layers", {"damping": "constant-loss", "damping_frequency": 0.5}, "layers[0].damping_frequency",
     "must lie in damping_band"),
    ("base", {"damping_band": [0.0, 50.0]}, "base.damping_band", "0 < f_min"),
    ("base", {"damping_frequency": "high"}, "base.damping_frequency", "must be a number"),
])
def test_bad_damping_keys_are_named(table, changes, start, text):
    doc = _doc()
    (doc["layers"][0] if table == "layers" else doc[table]).update(changes)
    msg = _error(doc)
    assert msg.startswith(start) and text in msg, msg


def test_constant_loss_example_keeps_the_seed_losses():
    # examples/cases/constant_loss_track.toml: at its 30 Hz reference the springs and the
    # soil's moduli are the hysteretic X (1 + i eta) to the fit's error in eta (< 0.5 %)
    from poro_model.track import track_springs

    case = load_case(CASES_DIR / "constant_loss_track.toml")
    w = 2 * math.pi * 30.0
    kp, kb = track_springs(case.track, w)
    assert kp / case.track.pad_stiffness == pytest.approx(1 + 0.2j, rel=5e-3)
    assert kb / case.track.ballast_stiffness == pytest.approx(1 + 1.0j, rel=5e-3)
    mu = case.ground.layers[0].medium.moduli(w)[1]
    assert mu / 1.0e8 == pytest.approx(1 + 0.03j, rel=5e-3)
    assert case.ground.base.damping == "hysteretic" and case.ground.base.loss_factor == 0.0
