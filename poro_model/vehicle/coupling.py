"""The co-simulation loop: the vehicle and the track FMU, one doStep per communication step.

The vehicle's linear ODE ``M q'' + C q' + K q = f_g - P^T F`` is integrated exactly over each
step for contact forces held over the step (zero-order hold, matrix exponential), the same
hold as the FMU's kernels. Contact compression ``delta = P q - w_rail - r(x_contact)``. Couplings:

* ``explicit``: F of step n from the state at the start of the step (vehicle state, the FMU's
  rail_displacement of the previous step, roughness at the start-of-step positions);
* ``implicit``: F of step n satisfies the contact law at the END of the step, with the rail
  displacement predicted by the FMU's own outputs, ``w = rail_free_displacement +
  rail_compliance @ F`` (the full nc x nc compliance: on two rails 2 nw x 2 nw, left and right
  coupled through the sleeper and the ground), and the vehicle's end-of-step contact
  displacement ``z = z_free + D F``: a small Newton solve per step, no FMU iteration;
* ``iterated``: the same end-of-step contact law, solved by iterating doStep itself with
  getFMUstate/setFMUstate rollback until the contact residual (from the FMU's actual outputs)
  vanishes. For verification of ``implicit`` (they agree to round-off for the linear FMU).

The vehicle follows the FMU: a single-rail FMU gets the half :class:`~.car.Vehicle`, a two-rail
FMU the :class:`~.car.FullVehicle`. Speed: a fixed-speed FMU's own, or (variable-speed FMU) a
speed history held over each step; the wheels are at ``wheel_position + s(t)`` with s the
integrated speed (the FMU's ``train_position``), and the roughness is read there.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .car import FullVehicle, Vehicle, VehicleParams
from .contact import ContactLaw, _solve, solve_contact
from .roughness import NoRoughness, roughness_at
from .track_fmu import TrackFMU

__all__ = ["COUPLINGS", "SimResult", "simulate", "speed_history"]

COUPLINGS = ("explicit", "implicit", "iterated")


@dataclass
class SimResult:
    """A run's time series (nc contacts: the FMU's contact order) and its ``summary``."""
    coupling: str
    contact: str
    roughness: dict
    dt: float
    speed: float                   # the speed [m/s] if constant, else NaN (see ``speeds``)
    t: np.ndarray                  # (n,) end-of-step times [s]
    forces: np.ndarray             # (n, nc) contact force held over step [N]
    rail: np.ndarray               # (n, nc) rail displacement at the end of the step [m]
    ballast: np.ndarray            # (n, nc)
    soil: np.ndarray               # (n, no)
    wheel: np.ndarray              # (n, nc) contact-point displacement of the wheel, end of step [m]
    wheel_x: np.ndarray            # (n, nc) contact position at the end of the step [m]
    roughness_at_wheels: np.ndarray  # (n, nc) r at the contacts (as used by the coupling, faded in)
    static_loads: np.ndarray       # (nc,) [N]
    n_settle: int                  # steps of the held-static-load phase
    observer_x: np.ndarray
    observer_y: np.ndarray
    wheel_positions: np.ndarray    # (nw,) wheel(set) positions at t = 0 [m]
    rails: int = 1
    contact_side: np.ndarray = field(default_factory=lambda: np.zeros(0, int))  # (nc,) 0 left, 1 right
    speeds: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (n,) speed held over each step
    train_position: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (n,) FMU output [m]
    summary: dict = field(default_factory=dict)


def _fade(t, t0, ramp):
    if ramp <= 0:
        return (t >= t0).astype(float)
    s = np.clip((t - t0) / ramp, 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * s)


def speed_history(n_steps, dt, speed) -> np.ndarray:
    """(n_steps,) speeds held over each step [m/s] from ``speed``: a number, an array of n_steps
    values, or a callable c(t) [m/s] of the time t [s], evaluated at each step's mid-time."""
    if callable(speed):
        c = np.array([float(speed(t)) for t in (np.arange(n_steps) + 0.5) * dt])
    else:
        c = np.broadcast_to(np.asarray(speed, dtype=float), (n_steps,)).copy()
    if not np.all(np.isfinite(c)) or np.any(c < 0):
        raise ValueError("the speed history must be finite and >= 0")
    return c


def simulate(fmu, *, coupling="implicit", duration=2.0, roughness=None, contact="hertz",
             params: VehicleParams | None = None, settle=0.2, ramp=0.1, diverge_factor=20.0,
             iter_tol=1e-11, max_iter=30, speed=None, vehicle=None) -> dict:
    """Run the vehicle on the FMU; returns a :class:`SimResult` (with ``summary``).

    fmu: path of the track FMU, or a :class:`TrackFMU` (not initialized yet; closed by the caller).
    duration: simulated time [s] in total, from t = 0 (FMU time), the settling phase included.
    roughness: a profile (single rail, or both rails alike) or a
        :class:`~.roughness.RailProfiles` (two rails); default smooth.
    params: vehicle parameters; vehicle: a vehicle model to use instead of the FMU's default
        (half vehicle on one rail, full vehicle on two); its contacts must match the FMU's.
    settle: the first ``settle`` seconds the wheels press the rail with their static loads (held;
        the FMU starts deflected under them, its ``wheel_preload``; an FMU built without it: the
        loads rise smoothly over the first half; the vehicle itself rests, uncoupled); then the
        vehicle starts from its static equilibrium on the displaced rail and the coupling begins.
    ramp: the roughness is faded in (half cosine) over ``ramp`` seconds after the settling.
    diverge_factor: the run stops (summary "diverged") when a contact force exceeds this factor
        times the static load or is not finite (an unstable explicit coupling).
    iter_tol: ``iterated`` coupling: convergence when max |F - F(delta)| <= iter_tol * F0.
    speed: None (the FMU's speed) or, for a variable-speed FMU, the speed history
        (:func:`speed_history`: a number, an array per step or c(t), t from 0, the settling
        phase included).
    """
    if coupling not in COUPLINGS:
        raise ValueError(f"coupling must be one of {COUPLINGS}, got {coupling!r}")
    roughness = roughness or NoRoughness()
    own = not isinstance(fmu, TrackFMU)
    track = TrackFMU(fmu) if own else fmu
    try:
        return _simulate(track, coupling, duration, roughness, contact, params, settle, ramp,
                         diverge_factor, iter_tol, max_iter, speed, vehicle)
    finally:
        if own:
            track.close()


def _simulate(track, coupling, duration, roughness, contact, params, settle, ramp, diverge_factor,
              iter_tol, max_iter, speed, veh):
    if track.nw != 4:
        raise ValueError(f"the vehicle needs an FMU with 4 wheels on each rail, this one has {track.nw}")
    dt = track.dt
    if veh is None:
        veh = (Vehicle if track.rails == 1 else FullVehicle)(track.wheel_positions, params)
    if veh.nc != track.nc or not np.allclose(veh.contact_positions, track.contact_positions):
        raise ValueError(f"the vehicle's {veh.nc} contacts at {veh.contact_positions.tolist()} m do not "
                         f"match the FMU's {track.nc} at {track.contact_positions.tolist()} m")
    law = ContactLaw(contact, veh.params.hertz_constant, veh.static_loads)
    F0 = veh.static_loads
    Phi, GF, gg = veh.zoh(dt)
    nd = veh.ndof
    P = veh.P
    n_steps = int(round(duration / dt))
    n_settle = min(int(round(settle / dt)), n_steps)
    nc, no = track.nc, track.no
    c = speed_history(n_steps, dt, track.speed if speed is None else speed)
    if not track.variable_speed and np.any(c != track.speed):
        raise ValueError(f"this FMU is built for {track.speed:g} m/s only (speed is a parameter); "
                         "a speed history needs a variable-speed FMU")
    # positions (integrated speed) and roughness at the step ends (n+1) and starts (n)
    s_end = np.cumsum(c) * dt
    t_end = (np.arange(n_steps) + 1) * dt
    x0 = track.contact_positions
    x_end = x0[None, :] + s_end[:, None]
    x_start = x_end - (c * dt)[:, None]
    t_c = n_settle * dt
    sides = track.contact_side if track.rails == 2 else None
    r_end = roughness_at(roughness, x_end, sides) * _fade(t_end, t_c, ramp)[:, None]
    r_start = roughness_at(roughness, x_start, sides) * _fade(t_end - dt, t_c, ramp)[:, None]
    r_used = r_start if coupling == "explicit" else r_end

    forces = np.zeros((n_steps, nc))
    rail = np.zeros((n_steps, nc))
    ballast = np.zeros((n_steps, nc))
    soil = np.zeros((n_steps, no))
    wheel = np.zeros((n_steps, nc))
    train_position = np.full(n_steps, np.nan)

    if track.variable_speed and n_steps:
        track.inputs[track.nc] = c[0]
    track.initialize(preload=F0)
    # ---- settling: static loads held, vehicle at rest on the rail
    t_wall0 = time.perf_counter()
    # an FMU with wheel_preload starts deflected under the static loads; without it the loads
    # rise smoothly (half cosine) over the first half of the phase: a sudden load would send a
    # wave transient through the ground
    n_rise = 0 if track.has_preload else n_settle // 2
    for n in range(n_settle):
        Fn = F0 * (0.5 - 0.5 * math.cos(math.pi * (n + 1) / n_rise)) if n < n_rise else F0
        if track.variable_speed:
            track.set_speed(c[n])
        track.step(Fn)
        rail[n], ballast[n], soil[n] = track.rail, track.ballast, track.soil
        train_position[n] = track.train_position
        forces[n] = Fn
        wheel[n] = track.rail + (Fn / law.CH) ** (2.0 / 3.0)
    wall_settle = time.perf_counter() - t_wall0
    # ---- vehicle at its static equilibrium on the rail as it is now
    x = np.zeros(2 * nd)
    x[:nd] = veh.static_state(track.rail + law.delta0)
    Pz = np.zeros((nc, 2 * nd))
    Pz[:, :nd] = P                    # contact displacements from the state x = [q, q']
    D = Pz @ GF                       # end-of-step contact displacement per contact force (< 0)
    delta = law.delta0.copy()
    delta_prev = delta
    Fmax = diverge_factor * float(np.max(F0))
    diverged_at = None
    iterations = 0
    max_residual = 0.0
    if track.variable_speed and n_settle < n_steps:
        track.set_speed(c[n_settle])
    comp = track.compliance.copy()
    S = comp - D
    t_wall = time.perf_counter()
    for n in range(n_settle, n_steps):
        if track.variable_speed and n > n_settle:
            track.set_speed(c[n])    # free displacement and compliance now refer to this step's speed
        if coupling == "explicit":
            d = Pz @ x - track.rail - r_used[n]
            F, _ = law(d)
            if not (np.all(np.isfinite(F)) and np.max(F) <= Fmax):
                diverged_at = n
                break
            track.step(F)
            x = Phi @ x + GF @ F + gg
        else:
            xf = Phi @ x + gg
            if not np.array_equal(track.compliance, comp):
                comp = track.compliance.copy()
                S = comp - D
            a = Pz @ xf - track.free - r_used[n]
            delta_prev, (delta, F, it) = delta, solve_contact(law, a, S, 2.0 * delta - delta_prev)
            iterations += it
            if coupling == "implicit":
                track.step(F)
            else:   # iterated: rollback + doStep until the contact law holds on the FMU's outputs
                saved = track.get_state()
                try:
                    for k in range(max_iter + 1):
                        track.step(F, no_rollback=False)
                        d = Pz @ xf + D @ F - track.rail - r_used[n]
                        Fd, dF = law(d)
                        res = F - Fd
                        err = float(np.max(np.abs(res)))
                        if err <= iter_tol * float(np.max(F0)):
                            break
                        if k == max_iter:
                            raise RuntimeError(f"iterated coupling: no convergence at step {n} "
                                               f"(residual {err:.3g} N)")
                        J = np.eye(nc) + dF[:, None] * S
                        F = F - _solve(J, res)
                        track.set_state(saved)
                    max_residual = max(max_residual, err)
                    iterations += k
                finally:
                    track.free_state(saved)
            x = xf + GF @ F
        forces[n] = F
        rail[n], ballast[n], soil[n] = track.rail, track.ballast, track.soil
        train_position[n] = track.train_position
        wheel[n] = Pz @ x
    wall = time.perf_counter() - t_wall
    n_done = n_steps if diverged_at is None else diverged_at
    sl = slice(0, n_done)
    constant = bool(n_steps and np.all(c == c[0]))
    res = SimResult(
        coupling=coupling, contact=contact, roughness=roughness.describe(), dt=dt,
        speed=float(c[0]) if constant else float("nan"),
        t=t_end[sl], forces=forces[sl], rail=rail[sl], ballast=ballast[sl], soil=soil[sl],
        wheel=wheel[sl], wheel_x=x_end[sl], roughness_at_wheels=r_used[sl], static_loads=F0.copy(),
        n_settle=n_settle, observer_x=track.observer_x, observer_y=track.observer_y,
        wheel_positions=track.wheel_positions.copy(), rails=track.rails,
        contact_side=track.contact_side.copy(), speeds=c[sl].copy(), train_position=train_position[sl])
    res.summary = _summary(res, law, S, n_done, wall + wall_settle, wall, iterations, max_residual,
                           diverged_at, roughness, s_end[sl])
    return res


def _summary(r, law, S, n_done, wall_total, wall, iterations, max_residual, diverged_at, roughness, s_end):
    n_settle, F0 = r.n_settle, r.static_loads
    n_coupled = n_done - n_settle
    cf = r.forces[n_settle:]
    coupled = n_coupled > 0
    s = {
        "coupling": r.coupling, "contact": r.contact, "roughness": getattr(roughness, "label", "?"),
        "rails": r.rails, "dt_s": r.dt, "speed_m_per_s": r.speed if math.isfinite(r.speed) else None,
        "steps": int(n_done),
        "coupled_steps": int(n_coupled), "settle_s": n_settle * r.dt,
        "static_wheel_load_N": float(np.mean(F0)), "k_H_N_per_m": float(np.mean(law.kH)),
        "explicit_stability_number": float(np.max(law.kH * np.diag(S))),
        "max_contact_force_N": float(cf.max()) if cf.size else float("nan"),
        "min_contact_force_N": float(cf.min()) if cf.size else float("nan"),
        "dynamic_factor": float(np.max(cf / F0)) if cf.size else float("nan"),
        "loss_of_contact_steps": int(np.sum(cf <= 0.0)),
        "max_rail_displacement_m": float(np.max(np.abs(r.rail[n_settle:]))) if coupled else 0.0,
        "max_soil_displacement_m": float(np.max(np.abs(r.soil[n_settle:])))
        if (coupled and r.soil.shape[1]) else 0.0,
        "wall_time_s": wall_total,
        "us_per_step": 1e6 * wall / max(n_coupled, 1),
        "diverged": diverged_at is not None,
    }
    if n_settle:   # the rail under the static loads at the end of the settling (a preloaded FMU: from t = 0)
        s["static_rail_displacement_m"] = r.rail[n_settle - 1].tolist()
    if r.rails == 2 and cf.size:
        nw = cf.shape[1] // 2
        diff = cf[:, :nw] - cf[:, nw:]
        s["max_left_right_force_difference_N"] = float(np.max(np.abs(diff)))
        s["max_rail_left_right_difference_m"] = float(np.max(np.abs(r.rail[n_settle:, :nw] -
                                                                    r.rail[n_settle:, nw:])))
    if r.speeds.size and not np.all(r.speeds == r.speeds[0]):
        s["speed_range_m_per_s"] = [float(r.speeds.min()), float(r.speeds.max())]
        s["distance_m"] = float(s_end[-1]) if s_end.size else 0.0
    if np.all(np.isfinite(r.train_position)) and r.train_position.size:
        s["max_train_position_error_m"] = float(np.max(np.abs(r.train_position - s_end)))
    if diverged_at is not None:
        s["diverged_at_s"] = float(diverged_at * r.dt)
    if r.coupling != "explicit":
        s["newton_iterations_per_step"] = iterations / max(n_coupled, 1)
    if r.coupling == "iterated":
        s["max_contact_residual_N"] = max_residual
    return s
