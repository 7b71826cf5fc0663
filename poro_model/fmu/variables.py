"""The FMU's variable table: every variable's name, value reference, causality, unit and
description, defined once for a layout of ``nw`` wheels and ``no`` ground observers.

The builder writes it into each FMU (``resources/variables.json`` and the modelDescription);
the Python runtime registers its variables from that file in its order; the C runtime follows
the same order (value reference = position in the table, groups in the order of ``GROUPS``);
the vehicle example and the tests address variables by these names.

Conventions: SI units; forces and displacements downward positive; positions along the track
x (the wheels move towards +x), y across it. Indices i, k of wheels and j of observers start
at 1.

Two-rail layout (``rails = 2``, ``nw`` wheels on each rail): every per-wheel group has the
left wheels then the right wheels, named ``<group>_left_<i>`` and ``<group>_right_<i>``
(e.g. ``wheel_force_left_1``), and the compliances between every pair of the 2 nw contacts
are ``rail_compliance_<side><i>_<side><k>`` (e.g. ``rail_compliance_left1_right2``: the left
rail at wheel 1 per unit force of the right wheel 2), row-major over the contacts in that
order. Observers' y is measured from the track centre line, y > 0 on the left rail's side.
The runtimes see 2 nw contacts in this order (value reference = position, as for one rail).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Literal

__all__ = ["Variable", "UNITS", "GROUPS", "fmu_variables", "value_references", "rail_compliance_name"]

Causality = Literal["parameter", "input", "output"]

#: unit definitions: name -> SI base exponents (kg, m, s)
UNITS = {"m": (0, 1, 0), "N": (1, 1, -2), "m/s": (0, 1, -1), "m/N": (-1, 0, 2)}


@dataclass(frozen=True)
class Variable:
    """One FMU variable (all are Real).

    Parameters
    ----------
    name : str
    value_reference : int
        Position in the table (0-based).
    causality : {'parameter', 'input', 'output'}
    variability : {'fixed', 'continuous'}
        Parameters are fixed (set before initialization), inputs and outputs continuous.
    unit : str
        One of :data:`UNITS`.
    description : str
    group : str
        The variable's group in :data:`GROUPS`.
    """

    name: str
    value_reference: int
    causality: Causality
    variability: Literal["fixed", "continuous"]
    unit: str
    description: str
    group: str

    def as_dict(self) -> dict:
        return asdict(self)


def rail_compliance_name(i, k) -> str:
    """Name of the compliance of wheel i's rail displacement to wheel k's force (1-based; two
    rails: contact labels such as 'left1', 'right2')."""
    return f"rail_compliance_{i}_{k}"


def _contacts(nw: int, rails: int):
    """(label for names, {'i', 'side'} for descriptions) of each contact in layout order."""
    if rails == 1:
        return [(str(i), {"i": i, "side": ""}) for i in range(1, nw + 1)]
    return [(f"{side}{i}", {"i": i, "side": side + " "}) for side in ("left", "right")
            for i in range(1, nw + 1)]


#: (group, causality, unit) in layout order; a group has 1, nw, no or nw*nw variables
GROUPS = (
    ("speed", "parameter", "m/s"),
    ("wheel_position", "parameter", "m"),
    ("observer_x", "parameter", "m"),
    ("observer_y", "parameter", "m"),
    ("wheel_force", "input", "N"),
    ("rail_displacement", "output", "m"),
    ("ballast_displacement", "output", "m"),
    ("soil_displacement", "output", "m"),
    ("rail_free_displacement", "output", "m"),
    ("rail_compliance", "output", "m/N"),
    ("train_position", "output", "m"),
    ("wheel_preload", "parameter", "N"),
)

_DESCRIPTIONS = {
    "speed": "train speed [m/s]; the wheels move towards +x; must equal the build value",
    "speed_input": "train speed [m/s], held over the step like the forces; the wheels move towards +x "
                   "by the integrated speed; must lie in the build's speed range",
    "train_position": "distance travelled by the train since t = 0 at the end of the step [m] (the "
                      "integrated speed; the wheels are at wheel_position_<i> + train_position)",
    "wheel_position": "position of {side}wheel {i} along the track at t = 0 [m]",
    "wheel_preload": "static force of {side}wheel {i} on the rail [N], downward positive, taken to have "
                     "acted at the train's speed since long before the start: the track and the ground "
                     "start deflected under it (default 0: an undeformed start)",
    "observer_x": "x of ground-surface observer {j} (fixed point) [m]",
    "observer_y": "y (distance across the track) of ground-surface observer {j} [m]",
    "wheel_force": "force of {side}wheel {i} on the rail [N], downward positive, held over the step",
    "rail_displacement": "rail displacement at {side}wheel {i} at the end of the step [m], "
                         "downward positive",
    "ballast_displacement": "ballast displacement under {side}wheel {i} at the end of the step [m], "
                            "downward positive",
    "soil_displacement": "ground-surface displacement at observer {j} at the end of the step [m], "
                         "downward positive",
    "rail_free_displacement": "rail displacement at {side}wheel {i} at the end of the next step if "
                              "all wheel forces are zero over it [m], downward positive",
    "rail_compliance": "end-of-step rail displacement at {side}wheel {i} per unit force at "
                       "{kside}wheel {k} held over one step [m/N]; rail_displacement = "
                       "rail_free_displacement + sum_k rail_compliance_i_k * wheel_force_k",
}


def _names(group: str, nw: int, no: int, rails: int = 1):
    if group in ("speed", "train_position"):
        return [(group, {})]
    contacts = _contacts(nw, rails)
    if group == "rail_compliance":
        return [(rail_compliance_name(a, b), {**ia, "k": ib["i"], "kside": ib["side"]})
                for a, ia in contacts for b, ib in contacts]
    if group.startswith(("observer", "soil")):
        return [(f"{group}_{j}", {"j": j}) for j in range(1, no + 1)]
    if rails == 1:
        return [(f"{group}_{i}", idx) for i, idx in contacts]
    return [(f"{group}_{idx['side'].strip()}_{idx['i']}", idx) for _, idx in contacts]


def fmu_variables(nw: int, no: int, rails: int = 1, speed_input: bool = False) -> list[Variable]:
    """The variable table for ``nw`` >= 1 wheels (on each rail) and ``no`` >= 0 observers;
    ``rails`` = 2: the two-rail layout (module doc). ``speed_input``: ``speed`` is an input
    (causality input, variability continuous; a variable-speed FMU), else a fixed parameter.
    ``train_position`` (an output of every FMU, = speed x t at a fixed speed) and the
    parameters ``wheel_preload_<i>`` come last, so that the older variables keep their value
    references."""
    if int(nw) < 1 or int(no) < 0:
        raise ValueError(f"an FMU needs nw >= 1 wheels and no >= 0 observers, got {nw}, {no}")
    if rails not in (1, 2):
        raise ValueError(f"rails = {rails!r} must be 1 or 2")
    out: list[Variable] = []
    for group, causality, unit in GROUPS:
        key = group
        if group == "speed" and speed_input:
            causality, key = "input", "speed_input"
        for name, idx in _names(group, int(nw), int(no), rails):
            out.append(Variable(name, len(out), causality,
                                "fixed" if causality == "parameter" else "continuous", unit,
                                _DESCRIPTIONS[key].format(**idx), group))
    return out


def value_references(nw: int, no: int, rails: int = 1, speed_input: bool = False) -> dict[str, int]:
    """name -> value reference."""
    return {v.name: v.value_reference for v in fmu_variables(nw, no, rails, speed_input)}
