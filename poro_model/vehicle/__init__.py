"""The four-axle vehicle on the track-ground FMU: vertical dynamics, Hertzian contact, rail roughness.

Importable package (``poro_model.vehicle``, used by ``poro-model demo``) and script
(``python -m poro_model.vehicle --help``, ``examples/vehicle/run_vehicle.py``). The models, the
parameters, the sign conventions and the coupling schemes are described in the example's
README (``examples/vehicle/README.md``). One concept per module:

* :mod:`.car`: the vehicle models: the half :class:`Vehicle` (one rail's share: car body and
  bogies with bounce and pitch, four wheels) for a single-rail FMU and the :class:`FullVehicle`
  (car body and bogies with bounce, pitch and roll, four wheelsets with a left and a right
  wheel) for a two-rail FMU;
* :mod:`.contact`: the Hertz contact law and the implicit contact solve;
* :mod:`.roughness`: rail profiles (sine, random; :class:`RailProfiles` for two rails);
* :mod:`.track_fmu`: the FMU through fmpy, its variables addressed through the variable table;
* :mod:`.coupling`: the co-simulation loop (explicit, implicit, iterated), fixed or variable speed;
* :mod:`.frequency`: the steady frequency-domain solution (the coupling's independent check);
* :mod:`.synthetic`: synthetic track kernels (tests, trials);
* :mod:`.plots`, :mod:`.example`: plots, the example runs and the command line.

Summary of the conventions (all SI units): every displacement z, every rail displacement w and
the roughness r are DOWNWARD positive; contact compression ``delta = z_contact - w_rail -
r(x_contact)``; Hertz ``F = C_H delta^1.5`` for delta > 0, F = 0 otherwise (loss of contact). F
is the force of a wheel on its rail, downward positive (= the FMU's ``wheel_force_<i>``, or
``wheel_force_left_<i>`` / ``_right_<i>`` on two rails). On a single-rail FMU the model is HALF
a vehicle (a wheel force is one wheel's force on one rail, half an axle load); on a two-rail FMU
it is the whole vehicle, each wheel on its own rail.
"""

from __future__ import annotations

from .car import DEFAULT_WHEEL_POSITIONS, GRAVITY, FullVehicle, Vehicle, VehicleParams, whole_vehicle_on_one_rail
from .contact import ContactLaw, solve_contact
from .coupling import COUPLINGS, SimResult, simulate, speed_history
from .example import default_roughness_cases, format_summary, main, ramp_speed, run_accelerating, run_example
from .frequency import frequency_domain_force
from .plots import write_plots, write_speed_plots, write_two_rail_plots
from .roughness import NoRoughness, RailProfiles, RandomRoughness, SineRoughness, roughness_at
from .synthetic import synthetic_track_kernels
from .track_fmu import TrackFMU

__all__ = [
    "VehicleParams", "Vehicle", "FullVehicle", "whole_vehicle_on_one_rail", "SineRoughness", "RandomRoughness",
    "NoRoughness", "RailProfiles", "roughness_at", "TrackFMU", "simulate", "speed_history", "SimResult",
    "run_example", "run_accelerating", "ramp_speed", "write_plots", "write_two_rail_plots", "write_speed_plots",
    "synthetic_track_kernels", "frequency_domain_force", "default_roughness_cases", "format_summary", "main",
    "ContactLaw", "solve_contact", "COUPLINGS", "DEFAULT_WHEEL_POSITIONS", "GRAVITY",
]
