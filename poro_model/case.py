"""Case files: one TOML file describes one ground (+ optional track) and one load.

The format is a contract with users' files (README, "Case file"); SI units.
Tables:

``[load]``
    ``amplitude`` Q0 [N] (> 0, downward), ``half_length`` a [m] (> 0, along x),
    ``half_width`` b [m] (> 0, across), ``frequency`` f [Hz] (>= 0, default 0),
    ``speed`` c [m/s] (>= 0, default 0), ``rails`` (two-rail tracks only: ``"both"``,
    the default, ``"left"`` or ``"right"``: the rails that carry the load, each the whole
    amplitude).
``[[layers]]``
    Zero or more layers, top first. ``model = "biot"``: ``thickness``, ``lambda0``, ``mu``,
    ``rho_s``, ``rho_f``, ``porosity``, ``beta``, ``m``, ``tortuosity``, ``permeability``,
    optional ``loss_factor``. ``model = "elastic"``: ``thickness``, ``lambda``, ``mu``,
    ``rho``, optional ``loss_factor``. Both: optional ``damping`` (``"hysteretic"``, default,
    or ``"constant-loss"``), ``damping_band`` ([f_min, f_max] [Hz], default [1, 100]) and
    ``damping_frequency`` [Hz] (default 64), the loss law of the frame moduli.
``[base]``
    ``model = "elastic"`` or ``"biot"`` (the keys of a layer of that model, without
    ``thickness``), or ``"rigid"`` (no other keys).
``[track]`` (optional)
    ``E``, ``I``, ``rail_mass``, ``pad_stiffness``, ``sleeper_mass``, ``ballast_mass``,
    ``ballast_stiffness``, ``ballast_half_width``; optional ``pad_loss``, ``ballast_loss``
    (default 0), ``damping`` (``"hysteretic"``, default, ``"viscous"`` or
    ``"constant-loss"``), ``damping_frequency`` [Hz] (default 64), ``damping_band``
    ([f_min, f_max] [Hz], default [1, 100]), ``rails`` (1 or 2, default 1). With
    ``rails = 2`` (the whole track: rail and pad keys per rail, sleeper and ballast keys for
    the whole track) ``rail_spacing`` [m] (required, 0 < s < 2L) and optional
    ``sleeper_roll_inertia`` [kg m2/m] (default sleeper_mass L^2/3); without it these two
    keys are an error.
``[numerics]`` (optional)
    ``kmax`` [rad/m] (> 0), ``nk`` (integer >= 2), ``method`` (``"auto"``, ``"line"``,
    ``"fft2"``), ``ky_nodes`` (integer >= 1), ``tolerance`` (> 0). Defaults are the solver's.

Limits (stated, checked before any work): ``numerics.tolerance`` in [1e-10, 0.5) (the quadrature
and the sinc-tail rule kmax = sqrt(0.6/tol)/a grow without bound as tol -> 0), ``numerics.nk``
<= 16384 (one nk x nk complex grid is 16 nk^2 bytes: 4 GiB at 16384), ``numerics.ky_nodes`` <=
100000, numbers that fit a float. The size of the solve itself (kx nodes of the line path, grid
of the 2-D FFT) is estimated by :func:`solve_size` and capped by :func:`check_solve_size`.

Every problem raises :class:`CaseError` with one line naming the offending key: unknown keys
(typos must not pass silently), missing required keys, wrong types, values out of range
(from the dataclasses' :class:`~poro_model.ground.materials.ParameterError`, with the key's path
prepended, e.g. ``layers[1].porosity = 1.3 is outside the allowed range (0, 1)``). Layers are
numbered from 0 (``layers[0]`` is the top layer).
"""

from __future__ import annotations

import math
import os
import tomllib
from dataclasses import dataclass, field, replace
from typing import Any, Mapping

from .ground.damping import DEFAULT_BAND, DEFAULT_REFERENCE
from .ground.layers import Ground, Layer, Rigid
from .ground.materials import BiotMedium, ElasticMedium, ParameterError
from .loads import RectangularLoad
from .track import Track

__all__ = ["Case", "CaseError", "load_case", "NUMERICS_METHODS", "LOAD_RAILS"]


class CaseError(ValueError):
    """A case file (or case dictionary) is invalid. The message is one line naming the key."""


NUMERICS_METHODS = ("auto", "line", "fft2")
LOAD_RAILS = ("both", "left", "right")

_TOP_KEYS = ("load", "layers", "base", "track", "numerics")

_LOAD_REQUIRED = ("amplitude", "half_length", "half_width")
_LOAD_OPTIONAL = {"frequency": 0.0, "speed": 0.0}

# key in the case file -> keyword of the medium dataclass
_BIOT_KEYS = {
    "lambda0": "lambda0", "mu": "mu", "rho_s": "rho_s", "rho_f": "rho_f",
    "porosity": "porosity", "beta": "beta", "m": "m", "tortuosity": "tortuosity",
    "permeability": "permeability",
}
_ELASTIC_KEYS = {"lambda": "lam", "mu": "mu", "rho": "rho"}
_MEDIUM_OPTIONAL = {"loss_factor": 0.0, "damping": "hysteretic", "damping_band": DEFAULT_BAND,
                    "damping_frequency": DEFAULT_REFERENCE}
_LAYER_MODELS = ("biot", "elastic")
_BASE_MODELS = ("elastic", "biot", "rigid")

_TRACK_REQUIRED = ("E", "I", "rail_mass", "pad_stiffness", "sleeper_mass", "ballast_mass",
                   "ballast_stiffness", "ballast_half_width")
_TRACK_OPTIONAL = {"pad_loss": 0.0, "ballast_loss": 0.0, "damping": "hysteretic",
                   "damping_frequency": DEFAULT_REFERENCE, "damping_band": DEFAULT_BAND}
_TRACK_TWO_RAIL = ("rails", "rail_spacing", "sleeper_roll_inertia")

_NUMERICS_KEYS = ("kmax", "nk", "method", "ky_nodes", "tolerance")

#: stated limits (README, 'Error contract')
MIN_TOLERANCE, MAX_TOLERANCE = 1e-10, 0.5
MAX_NK = 16384
MAX_KY_NODES = 100000
#: kx nodes of the line path / points of the 2-D FFT grid above which a solve is refused unless
#: the limit is lifted (the default case needs ~4e4 and ~1e5; 1e6 nodes take ~20 s here)
MAX_SOLVE_NODES = 5e6
#: points of the 2-D FFT grid above which a solve is refused (8192^2: 1 GiB per complex array)
MAX_FFT2_POINTS = 8192.0 ** 2


@dataclass(frozen=True)
class Case:
    """A validated case.

    Attributes
    ----------
    ground : layers.Ground
        Layers (top first) over the base.
    load : loads.RectangularLoad
        The moving harmonic rectangular load.
    track : track.Track or None
        The validated ``[track]`` (optional losses filled in), or None when the load acts on
        the ground surface.
    numerics : dict
        The ``[numerics]`` keys that were given (possibly empty); the solver supplies defaults.
    load_rails : {'both', 'left', 'right'}
        The rails of a two-rail track that carry the load (``[load] rails``; 'both' otherwise).
    source : str or None
        The file the case was read from, if any.
    """

    ground: Ground
    load: RectangularLoad
    track: Track | None = None
    numerics: dict = field(default_factory=dict)
    source: str | None = None
    load_rails: str = "both"

    def with_load(self, **changes) -> "Case":
        """A copy with load fields replaced (validated; raises CaseError on bad values)."""
        try:
            load = replace(self.load, **changes)
        except ParameterError as exc:
            raise CaseError(f"load.{exc}") from None
        return replace(self, load=load)


# --- helpers -------------------------------------------------------------------------------

def _type_name(value: Any) -> str:
    if isinstance(value, bool):
        return "boolean"
    if isinstance(value, str):
        return "string"
    if isinstance(value, Mapping):
        return "table"
    if isinstance(value, list):
        return "array"
    return type(value).__name__


def _check_keys(table: Mapping, where: str, required, optional=(), note: str = "") -> None:
    allowed = list(required) + [k for k in optional if k not in required]
    for key in table:
        if key not in allowed:
            listing = ", ".join(allowed) if allowed else "none"
            raise CaseError(f"unknown key '{key}' in {where}{note} (allowed keys: {listing})")
    for key in required:
        if key not in table:
            raise CaseError(f"missing required key '{key}' in {where}{note}")


def _number(table: Mapping, key: str, where: str) -> float:
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise CaseError(f"{where}.{key} must be a number, got {_type_name(value)} {value!r}")
    try:
        value = float(value)
    except OverflowError:
        raise CaseError(f"{where}.{key} = {str(value)[:12]}... ({len(str(value))} digits) is too large "
                        "for a float (at most ~1.8e308)") from None
    if not math.isfinite(value):
        raise CaseError(f"{where}.{key} must be a finite number, got {value!r}")
    return value


def _integer(table: Mapping, key: str, where: str) -> int:
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, int):
        raise CaseError(f"{where}.{key} must be an integer, got {_type_name(value)} {value!r}")
    return value


def _damping(table: Mapping, where: str) -> dict:
    """The given damping keys of a table, type-checked: ``damping`` (a string),
    ``damping_band`` (an array of two numbers [Hz]) and ``damping_frequency`` (a number [Hz]);
    the allowed laws and ranges are the dataclasses' (stated once, in their __post_init__)."""
    out: dict = {}
    if "damping" in table:
        law = table["damping"]
        if not isinstance(law, str):
            raise CaseError(f"{where}.damping must be a string, got {_type_name(law)} {law!r}")
        out["damping"] = law
    if "damping_band" in table:
        band = table["damping_band"]
        if (not isinstance(band, list) or len(band) != 2
                or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in band)):
            raise CaseError(f"{where}.damping_band must be an array of two numbers [f_min, f_max] [Hz], "
                            f"got {_type_name(band)} {band!r}")
        out["damping_band"] = tuple(float(v) for v in band)
    if "damping_frequency" in table:
        out["damping_frequency"] = _number(table, "damping_frequency", where)
    return out


def _table(value: Any, where: str) -> Mapping:
    if not isinstance(value, Mapping):
        raise CaseError(f"{where} must be a table, got {_type_name(value)} {value!r}")
    return value


def _wrap(exc: ParameterError, where: str, keys) -> CaseError:
    """Prefix a ParameterError message with the path of its table."""
    msg = str(exc)
    first = msg.split(" ", 1)[0]
    if first in keys:
        return CaseError(f"{where}.{msg}")
    return CaseError(f"{where}: {msg}")


def _model(table: Mapping, where: str, models) -> str:
    if "model" not in table:
        raise CaseError(f"missing required key 'model' in {where} (one of: {', '.join(models)})")
    model = table["model"]
    if not isinstance(model, str):
        raise CaseError(f"{where}.model must be a string, got {_type_name(model)} {model!r}")
    if model not in models:
        raise CaseError(f"{where}.model = {model!r} is not one of: {', '.join(models)}")
    return model


# --- tables --------------------------------------------------------------------------------

def _parse_load(raw: Any) -> RectangularLoad:
    where = "load"
    table = _table(raw, "[load]")
    _check_keys(table, "[load]", _LOAD_REQUIRED, _LOAD_OPTIONAL)
    values = {k: _number(table, k, where) for k in table}
    for k, v in _LOAD_OPTIONAL.items():
        values.setdefault(k, v)
    try:
        return RectangularLoad(**values)
    except ParameterError as exc:
        raise _wrap(exc, where, table.keys() | _LOAD_OPTIONAL.keys()) from None


def _parse_medium(table: Mapping, where: str, model: str, with_thickness: bool):
    keys = _BIOT_KEYS if model == "biot" else _ELASTIC_KEYS
    required = ["model"] + (["thickness"] if with_thickness else []) + list(keys)
    label = where if with_thickness else "[base]"
    _check_keys(table, label, required, _MEDIUM_OPTIONAL, note=f" (model '{model}')")
    law = _damping(table, where)
    values = {k: _number(table, k, where) for k in table if k != "model" and k not in law}
    kwargs = {keys[k]: values[k] for k in keys}
    kwargs["loss_factor"] = values.get("loss_factor", _MEDIUM_OPTIONAL["loss_factor"])
    kwargs.update(law)
    allowed = set(required) | set(_MEDIUM_OPTIONAL)
    try:
        medium = (BiotMedium if model == "biot" else ElasticMedium)(**kwargs)
        if with_thickness:
            return Layer(medium, values["thickness"])
        return medium
    except ParameterError as exc:
        raise _wrap(exc, where, allowed) from None


def _parse_layers(raw: Any) -> tuple:
    if not isinstance(raw, list):
        raise CaseError(f"layers must be an array of tables ([[layers]]), got {_type_name(raw)}")
    layers = []
    for i, entry in enumerate(raw):
        where = f"layers[{i}]"
        table = _table(entry, where)
        model = _model(table, where, _LAYER_MODELS)
        layers.append(_parse_medium(table, where, model, with_thickness=True))
    return tuple(layers)


def _parse_base(raw: Any):
    where = "base"
    table = _table(raw, "[base]")
    model = _model(table, where, _BASE_MODELS)
    if model == "rigid":
        _check_keys(table, "[base]", ["model"],
                    note=" (model 'rigid': a rigid base takes no other keys)")
        return Rigid()
    return _parse_medium(table, where, model, with_thickness=False)


def _parse_track(raw: Any) -> Track:
    where = "track"
    table = _table(raw, "[track]")
    _check_keys(table, "[track]", _TRACK_REQUIRED, tuple(_TRACK_OPTIONAL) + _TRACK_TWO_RAIL)
    two = _parse_two_rail(table)
    law = _damping(table, where)
    track = {k: _number(table, k, where) for k in table if k not in law and k not in two}
    track.update(law)
    for k, v in _TRACK_OPTIONAL.items():
        track.setdefault(k, v)
    try:   # the ranges are the Track's (stated once, in Track.__post_init__)
        return Track(**{k: track[k] for k in _TRACK_REQUIRED + tuple(_TRACK_OPTIONAL)}, **two)
    except ParameterError as exc:
        raise _wrap(exc, where, set(_TRACK_REQUIRED) | set(_TRACK_OPTIONAL) | set(_TRACK_TWO_RAIL)) from None


def _parse_two_rail(table: Mapping) -> dict:
    """rails (1 | 2), and with rails = 2 rail_spacing and sleeper_roll_inertia (validated by Track)."""
    out = {}
    if "rails" in table:
        rails = table["rails"]
        if isinstance(rails, bool) or rails not in (1, 2):
            raise CaseError(f"track.rails = {rails!r} must be 1 or 2")
        out["rails"] = int(rails)
    for key in _TRACK_TWO_RAIL[1:]:
        if key in table:
            if out.get("rails", 1) != 2:
                raise CaseError(f"track.{key} needs rails = 2 (a two-rail track)")
            out[key] = _number(table, key, "track")
    if out.get("rails", 1) == 2 and "rail_spacing" not in out:
        raise CaseError("track.rail_spacing is required with rails = 2 (distance between the "
                        "rail centres [m], 0 < rail_spacing < 2 ballast_half_width)")
    return out


def _parse_numerics(raw: Any) -> dict:
    where = "numerics"
    table = _table(raw, "[numerics]")
    _check_keys(table, "[numerics]", (), _NUMERICS_KEYS)
    out: dict = {}
    if "kmax" in table:
        out["kmax"] = _number(table, "kmax", where)
        if out["kmax"] <= 0:
            raise CaseError(f"numerics.kmax = {out['kmax']!r} must be > 0 [rad/m]")
    if "tolerance" in table:
        out["tolerance"] = _number(table, "tolerance", where)
        if not MIN_TOLERANCE <= out["tolerance"] < MAX_TOLERANCE:
            raise CaseError(f"numerics.tolerance = {out['tolerance']!r} is outside the supported range "
                            f"[{MIN_TOLERANCE:g}, {MAX_TOLERANCE:g}) (the work grows like tol^-1/2 "
                            "and faster; 1e-4 is the default)")
    if "nk" in table:
        out["nk"] = _integer(table, "nk", where)
        if out["nk"] < 2:
            raise CaseError(f"numerics.nk = {out['nk']!r} must be an integer >= 2")
        if out["nk"] > MAX_NK:
            nk = out["nk"]
            size = f"{16.0 * nk * nk / 2**30:.3g} GiB" if nk < 10**100 else f"about 10^{2 * len(str(nk)) - 1} bytes"
            raise CaseError(f"numerics.nk = {_short_int(nk)} exceeds the limit {MAX_NK}: one nk x nk complex "
                            f"grid would need {size}")
    if "ky_nodes" in table:
        out["ky_nodes"] = _integer(table, "ky_nodes", where)
        if not 1 <= out["ky_nodes"] <= MAX_KY_NODES:
            raise CaseError(f"numerics.ky_nodes = {_short_int(out['ky_nodes'])} must be an integer in "
                            f"[1, {MAX_KY_NODES}]")
    if "method" in table:
        method = table["method"]
        if not isinstance(method, str):
            raise CaseError(f"numerics.method must be a string, got {_type_name(method)} {method!r}")
        if method not in NUMERICS_METHODS:
            raise CaseError(f"numerics.method = {method!r} is not one of: {', '.join(NUMERICS_METHODS)}")
        out["method"] = method
    return out


def _short_int(n: int) -> str:
    text = str(n)
    return text if len(text) <= 15 else f"{text[:6]}...({len(text)} digits)"


# --- size of a solve -----------------------------------------------------------------------

def solve_size(case: "Case", method: str = "auto", x=None) -> tuple[str, float, str]:
    """(method, estimated nodes, how) of the moving-load solve of ``case``, before any work.

    line path: kx panels of width hx = min(6/X, pi/(2a)) up to kmax = N/a (N = sqrt(0.6/tol),
    >= 20) with 15 nodes each, X the x window (default <= 60 m, or max|x| of the requested
    points): an upper estimate (the solver samples the smooth range above the dynamic kx range
    more coarsely); fft2: nk^2 grid points (nk given, or the automatic grid).
    """
    from . import transforms as T

    num = case.numerics
    if method == "auto":
        method = num.get("method", "auto")
    method = "line" if method == "auto" else method
    tol = float(num.get("tolerance", T.DEFAULT_TOLERANCE))
    load = case.load
    N = T._truncation_number(tol)
    if method == "fft2":
        n = float(num["nk"]) if "nk" in num else float(T.auto_fft2_grid(case.ground, load, tol)[0])
        return method, n * n, f"a {n:.6g} x {n:.6g} FFT grid, {16 * n * n / 2**30:.3g} GiB per complex array"
    kmax = float(num.get("kmax", N / load.half_length))
    X = T.default_window(case.ground, load)
    if x is not None and len(x):
        X = max(X, max(abs(float(v)) for v in x))
    hx = min(6.0 / X, math.pi / (2 * load.half_length))
    nodes = 15.0 * kmax / hx
    return method, nodes, f"kx up to {kmax:.3g} rad/m in panels of {hx:.3g} rad/m (x window {X:.3g} m)"


def check_solve_size(case: "Case", method: str = "auto", x=None) -> None:
    """Raise CaseError when the solve of ``case`` is estimated above MAX_SOLVE_NODES kx nodes
    (line path) or MAX_FFT2_POINTS grid points (fft2)."""
    method, nodes, how = solve_size(case, method, x)
    limit = MAX_FFT2_POINTS if method == "fft2" else MAX_SOLVE_NODES
    if nodes > limit:
        raise CaseError(f"the {method} solve needs an estimated {nodes:.2g} nodes ({how}), above the "
                        f"limit of {limit:.2g}; check load.half_length/half_width, numerics and --x, or lift the limit "
                        "with --allow-large")


# --- entry point ---------------------------------------------------------------------------

def parse_case(data: Mapping, source: str | None = None) -> Case:
    """Validate a case given as a dictionary (the parsed TOML document)."""
    data = _table(data, "the case")
    _check_keys(data, "the case file", ("load", "base"), _TOP_KEYS)
    load_table = dict(_table(data["load"], "[load]"))
    rails = load_table.pop("rails", None)
    load = _parse_load(load_table)
    layers = _parse_layers(data.get("layers", []))
    base = _parse_base(data["base"])
    track = _parse_track(data["track"]) if "track" in data else None
    if rails is not None:
        if track is None or track.rails != 2:
            raise CaseError("load.rails needs a two-rail track ([track] rails = 2)")
        if rails not in LOAD_RAILS:
            raise CaseError(f"load.rails = {rails!r} is not one of: {', '.join(map(repr, LOAD_RAILS))}")
    numerics = _parse_numerics(data["numerics"]) if "numerics" in data else {}
    if not layers and isinstance(base, Rigid) and track is None:
        raise CaseError("a rigid base with no layers needs a [track] (there is no ground to load)")
    try:
        ground = Ground(layers, base)
    except ParameterError as exc:
        raise CaseError(f"ground: {exc}") from None
    return Case(ground=ground, load=load, track=track, numerics=numerics, source=source,
                load_rails=rails or "both")


def load_case(path_or_dict: str | os.PathLike | Mapping) -> Case:
    """Read and validate a case from a TOML file path, or from an already parsed dictionary.

    Raises
    ------
    CaseError
        The file cannot be read, is not valid TOML, or its content is invalid. The message
        is one line naming the problem.
    """
    if isinstance(path_or_dict, Mapping):
        return parse_case(path_or_dict)
    path = os.fspath(path_or_dict)
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise CaseError(f"case file '{path}' does not exist") from None
    except IsADirectoryError:
        raise CaseError(f"case file '{path}' is a directory") from None
    except OSError as exc:
        raise CaseError(f"cannot read case file '{path}': {exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise CaseError(f"case file '{path}' is not valid TOML: {exc}") from None
    except UnicodeDecodeError as exc:
        raise CaseError(f"case file '{path}' is not valid UTF-8 TOML: {exc}") from None
    return parse_case(data, source=path)
