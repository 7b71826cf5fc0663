"""Four-axle vehicle on the track-ground FMU: vertical dynamics, Hertzian contact, rail roughness.

Importable module (``poro_model.vehicle``, used by ``poro-model demo``) and script
(``python -m poro_model.vehicle --help``, ``examples/vehicle/run_vehicle.py``). The model, the
parameters, the sign conventions and the coupling schemes are described in the example's
README (``examples/vehicle/README.md``).

Summary of the conventions (all SI units):

* every displacement z, every rail displacement w and the roughness r are DOWNWARD positive;
  a pitch angle theta is positive when the forward (+x) end of the body moves down: a point at
  the longitudinal offset a (a > 0 forward) of a body moves down by ``z + a * theta``;
* r(x) is the vertical deviation of the rail running surface from its nominal level, downward
  positive (a dip has r > 0, a bump of height h has r = -h);
* contact compression ``delta = z_wheel - w_rail - r(x_wheel)``; Hertz ``F = C_H delta^1.5`` for
  delta > 0, F = 0 otherwise (loss of contact). F is the force of the wheel on the rail, downward
  positive (= the FMU's ``wheel_force_<i>``); it pushes the wheel upward;
* z = 0 is the position of every body with the springs unstressed and the wheels just touching
  the undeformed smooth rail (so the static state has z_wheel = w_static + delta_0);
* the model is HALF a vehicle, the share of ONE rail (the FMU's track is one rail): half the
  masses and inertias, the suspension of one side. A wheel force is the force of one wheel on
  one rail (half an axle load).

The vehicle's linear ODE ``M q'' + C q' + K q = f_g - B F`` is integrated exactly over each
communication step for a force held over the step (zero-order hold, matrix exponential), the
same hold as the FMU's kernels. Couplings (one FMU doStep per step in all of them):

* ``explicit``: F of step n from the state at the start of the step (vehicle state, the FMU's
  rail_displacement of the previous step, roughness at the wheels' start-of-step positions);
* ``implicit``: F of step n satisfies the contact law at the END of the step, with the rail
  displacement predicted by the FMU's own outputs, ``w = rail_free_displacement +
  rail_compliance @ F``, and the vehicle's end-of-step wheel displacement ``z = z_free + D F``:
  a small Newton solve per step, no FMU iteration;
* ``iterated``: the same end-of-step contact law, solved by iterating doStep itself with
  getFMUstate/setFMUstate rollback until the contact residual (from the FMU's actual outputs)
  vanishes. For verification of ``implicit`` (they agree to round-off for the linear FMU).
"""

from __future__ import annotations

import argparse
import ctypes
import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .fmu.variables import fmu_variables

__all__ = [
    "VehicleParams", "Vehicle", "SineRoughness", "RandomRoughness", "NoRoughness", "TrackFMU",
    "simulate", "SimResult", "run_example", "write_plots", "synthetic_track_kernels",
    "frequency_domain_force", "COUPLINGS", "DEFAULT_WHEEL_POSITIONS",
]

COUPLINGS = ("explicit", "implicit", "iterated")
#: wheel positions along the track at t = 0 [m]; the wheels move towards +x, so the wheel with
#: the largest x (wheel 4) leads and wheel 1 trails
DEFAULT_WHEEL_POSITIONS = (0.0, 2.5, 17.5, 20.0)
GRAVITY = 9.81


# ================================================================================== vehicle
@dataclass(frozen=True)
class VehicleParams:
    """A passenger coach (full-vehicle values; the model takes ``share`` of each, see below).

    Typical values of a four-axle passenger coach (order of magnitude of the coaches in the
    vehicle-track literature, e.g. Zhai's and Knothe's data sets); OUR CHOICE, not measured.
    Suspension values are per axle box (primary: one wheel, one side) and per bogie side
    (secondary), i.e. already one side's share: they are NOT multiplied by ``share``.
    """
    car_mass: float = 40.0e3              # car body [kg]
    car_pitch_inertia: float = 2.0e6      # car body pitch [kg m^2] (~ M L^2 / 12, L ~ 24 m)
    bogie_mass: float = 2.6e3             # one bogie frame [kg]
    bogie_pitch_inertia: float = 1.5e3    # one bogie frame pitch [kg m^2]
    wheelset_mass: float = 1.5e3          # one wheelset [kg] (unsprung)
    k1: float = 1.2e6                     # primary stiffness per axle box [N/m]
    c1: float = 10.0e3                    # primary damping per axle box [N s/m]
    k2: float = 0.6e6                     # secondary stiffness per bogie side [N/m]
    c2: float = 30.0e3                    # secondary damping per bogie side [N s/m]
    hertz_constant: float = 9.4e10        # C_H [N/m^1.5] (wheel radius ~0.46 m, UIC60 rail, steel)
    share: float = 0.5                    # the rail's share of the masses and inertias (1 rail)
    gravity: float = GRAVITY              # [m/s^2]


class Vehicle:
    """Half (one rail's share of) a four-axle vehicle: 10 vertical DOFs, linear suspensions.

    DOFs q = [z_c, th_c, z_b1, th_b1, z_b2, th_b2, z_w(wheel 1..4)] (down positive, pitch positive
    with the forward end down). The wheels are the FMU's wheels, in the FMU's order; the geometry
    comes from their positions: sorted by x, the two rear wheels form the rear bogie (b1), the two
    front ones the front bogie (b2); a bogie's centre is midway between its wheels, the car body's
    centre midway between the bogie centres.
    """

    ndof = 10

    def __init__(self, wheel_positions=DEFAULT_WHEEL_POSITIONS, params: VehicleParams | None = None):
        p = params or VehicleParams()
        self.params = p
        x = np.asarray(wheel_positions, dtype=float)
        if x.shape != (4,):
            raise ValueError(f"the vehicle has 4 wheels, got {x.size} wheel position(s)")
        order = np.argsort(x, kind="stable")
        xs = x[order]
        if not (xs[1] > xs[0] and xs[3] > xs[2] and xs[2] > xs[1]):
            raise ValueError(f"wheel positions must be 4 distinct values, got {x.tolist()}")
        self.wheel_positions = x
        xb = np.array([0.5 * (xs[0] + xs[1]), 0.5 * (xs[2] + xs[3])])
        xc = 0.5 * (xb[0] + xb[1])
        self.bogie_wheelbase = np.array([xs[1] - xs[0], xs[3] - xs[2]])
        self.bogie_distance = float(xb[1] - xb[0])
        s = p.share
        mw = s * p.wheelset_mass
        self.masses = np.array([s * p.car_mass, s * p.car_pitch_inertia,
                                s * p.bogie_mass, s * p.bogie_pitch_inertia,
                                s * p.bogie_mass, s * p.bogie_pitch_inertia, mw, mw, mw, mw])
        n = self.ndof
        K = np.zeros((n, n))
        C = np.zeros((n, n))

        def point(body, offset):  # displacement of a point of a body (down): z + a theta
            v = np.zeros(n)
            v[2 * body] = 1.0
            v[2 * body + 1] = offset
            return v

        # secondary: car body point above bogie b minus the bogie centre
        for b in range(2):
            d = point(0, xb[b] - xc) - point(1 + b, 0.0)
            K += p.k2 * np.outer(d, d)
            C += p.c2 * np.outer(d, d)
        # primary: bogie point above wheel i minus the wheel
        self.wheel_bogie = np.empty(4, dtype=int)
        for rank, i in enumerate(order):
            b = 0 if rank < 2 else 1
            self.wheel_bogie[i] = b
            d = point(1 + b, x[i] - xb[b])
            d[6 + i] -= 1.0
            K += p.k1 * np.outer(d, d)
            C += p.c1 * np.outer(d, d)
        self.K, self.C = K, C
        self.M = np.diag(self.masses)
        trans = np.array([1, 0, 1, 0, 1, 0, 1, 1, 1, 1], dtype=float)
        self.f_gravity = self.masses * trans * p.gravity     # generalized gravity forces
        self.B = np.zeros((n, 4))                             # contact force F_i acts up on wheel i
        self.B[6:, :] = -np.eye(4)
        # static wheel loads (statically determinate: independent of the wheel displacements)
        Kss, Ksw = K[:6, :6], K[:6, 6:]
        Kws = K[6:, :6]
        self._Kss_inv = np.linalg.inv(Kss)
        self._Ksw = Ksw
        qs = self._Kss_inv @ self.f_gravity[:6]
        self.static_loads = self.f_gravity[6:] - Kws @ qs     # F0 [N], wheel order
        self.total_weight = float(np.sum(self.masses * trans) * p.gravity)

    def static_state(self, wheel_displacements):
        """q of the static equilibrium with the wheels at the given displacements [m]."""
        zw = np.asarray(wheel_displacements, dtype=float)
        q = np.empty(self.ndof)
        q[:6] = self._Kss_inv @ (self.f_gravity[:6] - self._Ksw @ zw)
        q[6:] = zw
        return q

    def zoh(self, dt):
        """Exact discretization for inputs held over a step: x+ = Phi x + G_F F + g_g.

        State x = [q, q']; returns (Phi (20, 20), G_F (20, 4), g_g (20,)).
        """
        from scipy.linalg import expm
        n = self.ndof
        Minv = np.diag(1.0 / self.masses)
        A = np.zeros((2 * n + 5, 2 * n + 5))
        A[:n, n:2 * n] = np.eye(n)
        A[n:2 * n, :n] = -Minv @ self.K
        A[n:2 * n, n:2 * n] = -Minv @ self.C
        A[n:2 * n, 2 * n:2 * n + 4] = Minv @ self.B
        A[n:2 * n, 2 * n + 4] = Minv @ self.f_gravity
        E = expm(A * dt)
        return (np.ascontiguousarray(E[:2 * n, :2 * n]), np.ascontiguousarray(E[:2 * n, 2 * n:2 * n + 4]),
                np.ascontiguousarray(E[:2 * n, 2 * n + 4]))

    def wheel_receptance(self, omega):
        """Continuous-time (4, 4) receptance of the wheels to the contact forces (up = -)."""
        Z = self.K - omega ** 2 * self.M + 1j * omega * self.C
        return np.linalg.solve(Z, self.B)[6:, :]

    def describe(self):
        p = self.params
        return {
            "share": p.share, "car_mass_kg": p.share * p.car_mass,
            "car_pitch_inertia_kgm2": p.share * p.car_pitch_inertia,
            "bogie_mass_kg": p.share * p.bogie_mass,
            "bogie_pitch_inertia_kgm2": p.share * p.bogie_pitch_inertia,
            "wheel_mass_kg": p.share * p.wheelset_mass, "k1_N_per_m": p.k1, "c1_Ns_per_m": p.c1,
            "k2_N_per_m": p.k2, "c2_Ns_per_m": p.c2, "hertz_constant": p.hertz_constant,
            "bogie_wheelbase_m": self.bogie_wheelbase.tolist(), "bogie_distance_m": self.bogie_distance,
            "static_wheel_loads_N": self.static_loads.tolist(),
        }


# ================================================================================== contact
class ContactLaw:
    """Hertz ``F = C_H max(delta, 0)^1.5`` or its linearisation about the static load F0:
    ``F = max(F0 + k_H (delta - delta_0), 0)``, ``k_H = 1.5 C_H^(2/3) F0^(1/3)``,
    ``delta_0 = (F0 / C_H)^(2/3)``."""

    def __init__(self, kind, hertz_constant, static_loads):
        if kind not in ("hertz", "linear"):
            raise ValueError(f"contact must be 'hertz' or 'linear', got {kind!r}")
        self.kind = kind
        self.CH = float(hertz_constant)
        F0 = np.asarray(static_loads, dtype=float)
        self.F0 = F0
        self.delta0 = (F0 / self.CH) ** (2.0 / 3.0)
        self.kH = 1.5 * self.CH ** (2.0 / 3.0) * F0 ** (1.0 / 3.0)

    def __call__(self, delta):
        """(F, dF/ddelta) for an array of compressions."""
        if self.kind == "hertz":
            d = np.maximum(delta, 0.0)
            s = np.sqrt(d)
            return self.CH * d * s, 1.5 * self.CH * s
        F = self.F0 + self.kH * (delta - self.delta0)
        on = F > 0.0
        return np.where(on, F, 0.0), np.where(on, self.kH, 0.0)


def _lapack_solve():
    try:
        from scipy.linalg.lapack import dgesv
    except ImportError:  # pragma: no cover
        return np.linalg.solve

    def solve(A, b):
        x, info = dgesv(A, b)[2:]
        if info != 0:
            raise np.linalg.LinAlgError("singular contact Jacobian")
        return x
    return solve


_solve = _lapack_solve()   # small dense solves: LAPACK directly (numpy's solve costs ~15 us)


def solve_contact(law, a, S, guess, tol=1e-13, max_iter=60):
    """Solve ``delta + S F(delta) = a`` for the compressions (Newton from ``guess``).

    Converged when the residual is below ``tol * max(delta_0)``; returns (delta, F, iterations).
    """
    d = guess.copy()
    eye = np.eye(a.size)
    scale = tol * float(np.max(law.delta0))
    for it in range(max_iter):
        F, dF = law(d)
        g = d + S @ F - a
        if np.max(np.abs(g)) <= scale:
            return d, F, it
        d -= _solve(eye + S * dF, g)
    raise RuntimeError(f"contact Newton did not converge in {max_iter} iterations (residual "
                       f"{np.max(np.abs(g)):.3g} m)")


# ================================================================================== roughness
class NoRoughness:
    """A smooth rail."""
    label = "smooth rail"

    def __call__(self, x):
        return np.zeros_like(np.asarray(x, dtype=float))

    def describe(self):
        return {"kind": "none"}


class SineRoughness:
    """r(x) = amplitude * sin(2 pi x / wavelength + phase) [m], downward positive."""

    def __init__(self, amplitude=0.1e-3, wavelength=1.0, phase=0.0):
        self.amplitude, self.wavelength, self.phase = float(amplitude), float(wavelength), float(phase)
        self.label = f"sinusoid {amplitude * 1e3:g} mm, wavelength {wavelength:g} m"

    def __call__(self, x):
        return self.amplitude * np.sin(2 * np.pi * np.asarray(x, dtype=float) / self.wavelength + self.phase)

    def describe(self):
        return {"kind": "sine", "amplitude_m": self.amplitude, "wavelength_m": self.wavelength,
                "phase_rad": self.phase}


class RandomRoughness:
    """Band-limited stationary Gaussian profile with the one-sided PSD (in wavenumber k [rad/m])

        S(k) = S0 (k / k0)^(-w)   [m^2/(rad/m)],  2 pi / lambda_max <= k <= 2 pi / lambda_min,

    defaults S0 = 1e-8 m^3, k0 = 1 rad/m, w = 3.5 (the power-law form used for track
    unevenness in railway ground-vibration studies, e.g. Lombaert et al.; the values are OUR
    CHOICE, a track in good condition), wavelengths 0.2-20 m (rms ~ 0.27 mm). Spectral
    representation: sum of cosines on the wavenumber grid 2 pi j / L of a profile of length
    ``length`` starting at ``x_start`` with independent uniform random phases (seeded), evaluated
    by one inverse FFT on a grid of spacing ``dx`` and linear interpolation between grid points.
    The variance is the integral of S over the band (the sum of S(k_j) dk).
    """

    def __init__(self, S0=1e-8, k0=1.0, w=3.5, lambda_min=0.2, lambda_max=20.0, seed=1,
                 x_start=-100.0, length=1000.0, dx=5e-3):
        if not (0 < lambda_min < lambda_max):
            raise ValueError("need 0 < lambda_min < lambda_max")
        self.S0, self.k0, self.w = float(S0), float(k0), float(w)
        self.lambda_min, self.lambda_max, self.seed = float(lambda_min), float(lambda_max), seed
        n = int(round(length / dx))
        n += n % 2
        self.x_start, self.dx, self.n = float(x_start), length / n, n
        L = self.dx * n
        j = np.arange(n // 2 + 1)
        k = 2 * np.pi * j / L
        dk = 2 * np.pi / L
        band = (k >= 2 * np.pi / lambda_max) & (k <= 2 * np.pi / lambda_min)
        S = np.zeros_like(k)
        S[band] = self.S0 * (k[band] / self.k0) ** (-self.w)
        amp = np.sqrt(2.0 * S * dk)
        phase = np.random.default_rng(seed).uniform(0.0, 2 * np.pi, size=k.size)
        X = 0.5 * n * amp * np.exp(1j * phase)
        X[0] = 0.0
        X[-1] = 0.0
        self.profile = np.fft.irfft(X, n=n)
        self.rms_theory = float(np.sqrt(np.sum(S * dk)))
        self.label = (f"random, PSD {S0:g} (k/{k0:g})^-{w:g} m^3, {lambda_min:g}-{lambda_max:g} m, "
                      f"rms {self.rms_theory * 1e3:.2f} mm, seed {seed}")

    def __call__(self, x):
        x = np.asarray(x, dtype=float)
        u = (x - self.x_start) / self.dx
        if np.any(u < 0) or np.any(u > self.n - 1):
            raise ValueError(f"random roughness defined on [{self.x_start}, "
                             f"{self.x_start + (self.n - 1) * self.dx}] m only")
        return np.interp(u, np.arange(self.n, dtype=float), self.profile)

    def describe(self):
        return {"kind": "random", "S0_m3": self.S0, "k0_rad_per_m": self.k0, "w": self.w,
                "lambda_min_m": self.lambda_min, "lambda_max_m": self.lambda_max, "seed": self.seed,
                "rms_m": self.rms_theory}


# ================================================================================== FMU access
class TrackFMU:
    """One instance of the track-ground FMU through fmpy's FMU2Slave (fast raw get/set arrays)."""

    def __init__(self, fmu_path, unzipdir=None, instance_name="track"):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave
        self.fmu_path = str(fmu_path)
        md = read_model_description(self.fmu_path)
        self.md = md
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        start = {v.name: v.start for v in md.modelVariables}
        self.nw = sum(1 for n in self.vr if n.startswith("wheel_force_"))
        self.no = sum(1 for n in self.vr if n.startswith("soil_displacement_"))
        table = fmu_variables(self.nw, self.no)

        def names(*groups):
            return [v.name for g in groups for v in table if v.group == g]

        self.dt = float(md.defaultExperiment.stepSize)
        self.speed = float(start["speed"])
        self.wheel_positions = np.array([float(start[n]) for n in names("wheel_position")])
        self.observer_x = np.array([float(start[n]) for n in names("observer_x")])
        self.observer_y = np.array([float(start[n]) for n in names("observer_y")])
        self._own_unzipdir = unzipdir is None
        self.unzipdir = extract(self.fmu_path) if unzipdir is None else str(unzipdir)
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self.unzipdir,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=instance_name)
        self.fmu.instantiate()
        nw, no = self.nw, self.no
        vr_in = [self.vr[n] for n in names("wheel_force")]
        vr_out = [self.vr[n] for n in names("rail_displacement", "ballast_displacement", "soil_displacement",
                                            "rail_free_displacement", "rail_compliance")]
        self._vr_in = (ctypes.c_uint * nw)(*vr_in)
        self._vr_out = (ctypes.c_uint * len(vr_out))(*vr_out)
        self._n_out = len(vr_out)
        self._in = (ctypes.c_double * nw)()
        self._out = (ctypes.c_double * len(vr_out))()
        self.inputs = np.ctypeslib.as_array(self._in)
        out = np.ctypeslib.as_array(self._out)
        self.outputs = out
        self.rail = out[:nw]
        self.ballast = out[nw:2 * nw]
        self.soil = out[2 * nw:2 * nw + no]
        self.free = out[2 * nw + no:3 * nw + no]
        self.compliance = out[3 * nw + no:].reshape(nw, nw)
        self.t = 0.0
        self.n = 0

    def initialize(self):
        f = self.fmu
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        f.exitInitializationMode()
        self.t, self.n = 0.0, 0
        self.read()

    def read(self):
        self.fmu.fmi2GetReal(self.fmu.component, self._vr_out, self._n_out, self._out)

    def step(self, forces, no_rollback=True):
        """One communication step with the forces held over it; refreshes the output views."""
        self.inputs[:] = forces
        f = self.fmu
        f.fmi2SetReal(f.component, self._vr_in, self.nw, self._in)
        f.fmi2DoStep(f.component, self.t, self.dt, 1 if no_rollback else 0)
        f.fmi2GetReal(f.component, self._vr_out, self._n_out, self._out)
        self.n += 1
        self.t = self.n * self.dt

    def get_state(self):
        return self.fmu.getFMUstate(), self.n

    def set_state(self, saved):
        state, n = saved
        self.fmu.setFMUstate(state)
        self.n, self.t = n, n * self.dt

    def free_state(self, saved):
        self.fmu.freeFMUstate(saved[0])

    def close(self):
        try:
            self.fmu.terminate()
        finally:
            self.fmu.freeInstance()
            if self._own_unzipdir:
                import shutil
                shutil.rmtree(self.unzipdir, ignore_errors=True)


# ================================================================================== simulation
@dataclass
class SimResult:
    coupling: str
    contact: str
    roughness: dict
    dt: float
    speed: float
    t: np.ndarray                  # (n,) end-of-step times [s]
    forces: np.ndarray             # (n, 4) contact force held over step [N]
    rail: np.ndarray               # (n, 4) rail displacement at the end of the step [m]
    ballast: np.ndarray            # (n, 4)
    soil: np.ndarray               # (n, no)
    wheel: np.ndarray              # (n, 4) wheel displacement at the end of the step [m]
    wheel_x: np.ndarray            # (n, 4) wheel position at the end of the step [m]
    roughness_at_wheels: np.ndarray  # (n, 4) r at the wheels (as used by the coupling, faded in)
    static_loads: np.ndarray       # (4,) [N]
    n_settle: int                  # steps of the held-static-load phase
    observer_x: np.ndarray
    observer_y: np.ndarray
    wheel_positions: np.ndarray
    summary: dict = field(default_factory=dict)


def _fade(t, t0, ramp):
    if ramp <= 0:
        return (t >= t0).astype(float)
    s = np.clip((t - t0) / ramp, 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * s)


def simulate(fmu, *, coupling="implicit", duration=2.0, roughness=None, contact="hertz",
             params: VehicleParams | None = None, settle=0.2, ramp=0.1, diverge_factor=20.0,
             iter_tol=1e-11, max_iter=30):
    """Run the vehicle on the FMU; returns a :class:`SimResult` (with ``summary``).

    fmu: path of the track FMU, or a :class:`TrackFMU` (not initialized yet; closed by the caller).
    duration: simulated time [s] in total, from t = 0 (FMU time), the settling phase included.
    settle: the first ``settle`` seconds the wheels press the rail with their static loads (rising
        smoothly over the first half, then held; the vehicle itself rests, uncoupled); then the
        vehicle starts from its static equilibrium on the displaced rail (z_wheel = w_rail +
        delta_0) and the coupling begins.
    ramp: the roughness is faded in (half cosine) over ``ramp`` seconds after the settling.
    diverge_factor: the run stops (summary "diverged") when a contact force exceeds this factor
        times the static load or is not finite (an unstable explicit coupling).
    iter_tol: ``iterated`` coupling: convergence when max |F - F(delta)| <= iter_tol * F0.
    """
    if coupling not in COUPLINGS:
        raise ValueError(f"coupling must be one of {COUPLINGS}, got {coupling!r}")
    roughness = roughness or NoRoughness()
    own = not isinstance(fmu, TrackFMU)
    track = TrackFMU(fmu) if own else fmu
    try:
        return _simulate(track, coupling, duration, roughness, contact, params, settle, ramp,
                         diverge_factor, iter_tol, max_iter)
    finally:
        if own:
            track.close()


def _simulate(track, coupling, duration, roughness, contact, params, settle, ramp, diverge_factor,
              iter_tol, max_iter):
    if track.nw != 4:
        raise ValueError(f"the vehicle needs an FMU with 4 wheels, this one has {track.nw}")
    dt, v = track.dt, track.speed
    veh = Vehicle(track.wheel_positions, params)
    law = ContactLaw(contact, veh.params.hertz_constant, veh.static_loads)
    F0 = veh.static_loads
    Phi, GF, gg = veh.zoh(dt)
    n_steps = int(round(duration / dt))
    n_settle = min(int(round(settle / dt)), n_steps)
    nw, no = 4, track.no
    # positions and roughness at the step ends (n+1) and starts (n)
    t_end = (np.arange(n_steps) + 1) * dt
    x0 = track.wheel_positions
    x_end = x0[None, :] + v * t_end[:, None]
    x_start = x_end - v * dt
    t_c = n_settle * dt
    r_end = roughness(x_end) * _fade(t_end, t_c, ramp)[:, None]
    r_start = roughness(x_start) * _fade(t_end - dt, t_c, ramp)[:, None]
    r_used = r_start if coupling == "explicit" else r_end

    forces = np.zeros((n_steps, nw))
    rail = np.zeros((n_steps, nw))
    ballast = np.zeros((n_steps, nw))
    soil = np.zeros((n_steps, no))
    wheel = np.zeros((n_steps, nw))

    track.initialize()
    # ---- settling: static loads held, vehicle at rest on the rail
    t_wall0 = time.perf_counter()
    # the loads rise smoothly (half cosine) over the first half of the phase: a sudden load
    # would send a wave transient through the ground
    n_rise = n_settle // 2
    for n in range(n_settle):
        Fn = F0 * (0.5 - 0.5 * math.cos(math.pi * (n + 1) / n_rise)) if n < n_rise else F0
        track.step(Fn)
        rail[n], ballast[n], soil[n] = track.rail, track.ballast, track.soil
        forces[n] = Fn
        wheel[n] = track.rail + (Fn / law.CH) ** (2.0 / 3.0)
    wall_settle = time.perf_counter() - t_wall0
    # ---- vehicle at its static equilibrium on the rail as it is now
    x = np.zeros(2 * veh.ndof)
    x[:veh.ndof] = veh.static_state(track.rail + law.delta0)
    W = slice(6, 10)
    D = GF[6:10]                      # end-of-step wheel displacement per contact force (< 0)
    delta = law.delta0.copy()
    delta_prev = delta
    Fmax = diverge_factor * float(np.max(F0))
    diverged_at = None
    iterations = 0
    max_residual = 0.0
    comp = track.compliance.copy()
    S = comp - D
    t_wall = time.perf_counter()
    for n in range(n_settle, n_steps):
        if coupling == "explicit":
            d = x[W] - track.rail - r_used[n]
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
            a = xf[W] - track.free - r_used[n]
            delta_prev, (delta, F, it) = delta, solve_contact(law, a, S, 2.0 * delta - delta_prev)
            iterations += it
            if coupling == "implicit":
                track.step(F)
            else:   # iterated: rollback + doStep until the contact law holds on the FMU's outputs
                saved = track.get_state()
                try:
                    for k in range(max_iter + 1):
                        track.step(F, no_rollback=False)
                        d = xf[W] + D @ F - track.rail - r_used[n]
                        Fd, dF = law(d)
                        res = F - Fd
                        err = float(np.max(np.abs(res)))
                        if err <= iter_tol * float(np.max(F0)):
                            break
                        if k == max_iter:
                            raise RuntimeError(f"iterated coupling: no convergence at step {n} "
                                               f"(residual {err:.3g} N)")
                        J = np.eye(nw) + dF[:, None] * S
                        F = F - _solve(J, res)
                        track.set_state(saved)
                    max_residual = max(max_residual, err)
                    iterations += k
                finally:
                    track.free_state(saved)
            x = xf + GF @ F
        forces[n] = F
        rail[n], ballast[n], soil[n] = track.rail, track.ballast, track.soil
        wheel[n] = x[W]
    wall = time.perf_counter() - t_wall
    n_done = n_steps if diverged_at is None else diverged_at
    n_coupled = n_done - n_settle
    sl = slice(0, n_done)
    res = SimResult(
        coupling=coupling, contact=contact, roughness=roughness.describe(), dt=dt, speed=v,
        t=t_end[sl], forces=forces[sl], rail=rail[sl], ballast=ballast[sl], soil=soil[sl],
        wheel=wheel[sl], wheel_x=x_end[sl], roughness_at_wheels=r_used[sl], static_loads=F0.copy(),
        n_settle=n_settle, observer_x=track.observer_x, observer_y=track.observer_y,
        wheel_positions=x0.copy())
    cf = forces[n_settle:n_done]
    summary = {
        "coupling": coupling, "contact": contact, "roughness": getattr(roughness, "label", "?"),
        "dt_s": dt, "speed_m_per_s": v, "steps": int(n_done), "coupled_steps": int(n_coupled),
        "settle_s": n_settle * dt, "static_wheel_load_N": float(np.mean(F0)),
        "k_H_N_per_m": float(np.mean(law.kH)),
        "explicit_stability_number": float(np.max(law.kH * np.diag(S))),
        "max_contact_force_N": float(cf.max()) if cf.size else float("nan"),
        "min_contact_force_N": float(cf.min()) if cf.size else float("nan"),
        "dynamic_factor": float(np.max(cf / F0)) if cf.size else float("nan"),
        "loss_of_contact_steps": int(np.sum(cf <= 0.0)),
        "max_rail_displacement_m": float(np.max(np.abs(rail[n_settle:n_done]))) if n_coupled > 0 else 0.0,
        "max_soil_displacement_m": float(np.max(np.abs(soil[n_settle:n_done])))
        if (n_coupled > 0 and no) else 0.0,
        "wall_time_s": wall + wall_settle,
        "us_per_step": 1e6 * wall / max(n_coupled, 1),
        "diverged": diverged_at is not None,
    }
    if diverged_at is not None:
        summary["diverged_at_s"] = float(diverged_at * dt)
    if coupling != "explicit":
        summary["newton_iterations_per_step"] = iterations / max(n_coupled, 1)
    if coupling == "iterated":
        summary["max_contact_residual_N"] = max_residual
    res.summary = summary
    return res


# ================================================================================== frequency domain
def frequency_domain_force(kernels_rail, dt, vehicle: Vehicle, k_H, wheel_positions, speed,
                           amplitude, wavelength, phase=0.0, discrete=True):
    """Steady contact-force phasors (4,) [N] for r(x) = amplitude sin(2 pi x / wavelength + phase)
    with the linearised contact F - F0 = k_H (z - w - r).

    ``F(t) - F0 = Re(F_hat exp(i omega t))``, omega = 2 pi speed / wavelength. Solution of
    ``(I / k_H + R(omega) - V(omega)) F_hat = -r_hat`` with r_hat_i = -i amplitude
    exp(i (k x0_i + phase)) (r_i(t) = Re(r_hat_i e^{i omega t})), V the vehicle's wheel receptance
    (negative: the force pushes the wheel up), R the track's moving-frame rail receptance:

    * discrete=True: exactly the sampled-data system of the implicit coupling: R = sum_l rail[l]
      e^{-i omega l dt} (end-of-step rail per force held over the step), V = e^{i omega dt}
      C (e^{i omega dt} I - Phi)^{-1} G_F (ZOH vehicle, end-of-step wheel), phasors at the step
      ends; the phasor refers to the samples t_{n+1} = (n + 1) dt;
    * discrete=False: continuous time: R(omega) = sum_l rail[l] e^{-i omega (l+1) dt} i omega dt /
      (1 - e^{-i omega dt}) (the kernels read as ZOH step responses of a continuous system), V the
      vehicle's continuous receptance.
    """
    rail = np.asarray(kernels_rail)
    omega = 2 * np.pi * speed / wavelength
    kx = 2 * np.pi / wavelength
    x0 = np.asarray(wheel_positions, dtype=float)
    r_hat = -1j * amplitude * np.exp(1j * (kx * x0 + phase))
    lags = np.arange(rail.shape[0])
    z = np.exp(1j * omega * dt)
    if discrete:
        R = np.tensordot(np.exp(-1j * omega * lags * dt), rail, axes=(0, 0))
        Phi, GF, _ = vehicle.zoh(dt)
        V = z * np.linalg.solve(z * np.eye(Phi.shape[0]) - Phi, GF)[6:10]
    else:
        R = np.tensordot(np.exp(-1j * omega * (lags + 1) * dt), rail, axes=(0, 0)) \
            * (1j * omega * dt / (1 - np.exp(-1j * omega * dt)))
        V = vehicle.wheel_receptance(omega)
    A = np.diag(1.0 / np.broadcast_to(np.asarray(k_H, dtype=float), (4,))) + R - V
    return np.linalg.solve(A, -r_hat)


# ================================================================================== synthetic track
def synthetic_track_kernels(path, *, dt=1e-3, speed=25.0, wheel_positions=DEFAULT_WHEEL_POSITIONS,
                            observer_x=(30.0, 45.0), observer_y=(0.0, 5.0), memory=0.3,
                            rail_mass=150.0, track_stiffness=80e6, damping_ratio=0.5,
                            coupling_stiffness=10e6, soil_ratio=0.1):
    """Write a kernel file (format v1) of a SYNTHETIC track (for tests and trials, not physics).

    One rail mass per wheel on a spring-damper to the ground (m_t, k_t, c_t = 2 zeta sqrt(k_t m_t)),
    the two masses of each bogie joined by a spring k_c: a 4-DOF LTI system whose exact ZOH step
    responses (force held over one step, displacement at the end of step n + l) are the rail
    kernels; ballast = 0.5 rail; soil: a Gaussian in xi (width 3 m) times the rail kernel of a
    wheel, times ``soil_ratio``. Returns (kernels dict, (M, C, K) of the track).
    """
    from scipy.linalg import expm
    x0 = np.asarray(wheel_positions, dtype=float)
    nw = x0.size
    order = np.argsort(x0)
    M = np.eye(nw) * rail_mass
    K = np.eye(nw) * track_stiffness
    C = np.eye(nw) * 2 * damping_ratio * math.sqrt(track_stiffness * rail_mass)
    for a, b in ((order[0], order[1]), (order[2], order[3])) if nw == 4 else ():
        K[a, a] += coupling_stiffness
        K[b, b] += coupling_stiffness
        K[a, b] -= coupling_stiffness
        K[b, a] -= coupling_stiffness
    n = nw
    A = np.zeros((2 * n + n, 2 * n + n))
    A[:n, n:2 * n] = np.eye(n)
    A[n:2 * n, :n] = -np.linalg.solve(M, K)
    A[n:2 * n, n:2 * n] = -np.linalg.solve(M, C)
    A[n:2 * n, 2 * n:] = np.linalg.inv(M)
    E = expm(A * dt)
    Phi, G = E[:2 * n, :2 * n], E[:2 * n, 2 * n:]
    n_mem = int(round(memory / dt))
    rail = np.empty((n_mem, n, n))
    Y = G.copy()
    for l in range(n_mem):
        rail[l] = Y[:n]
        Y = Phi @ Y
    xi = np.linspace(-10.0, 10.0, 81)
    w1 = rail[:, order[0], order[0]]
    no = len(observer_x)
    soil = np.stack([soil_ratio / (1 + 0.5 * j) * np.exp(-(xi[:, None] / 3.0) ** 2) * w1[None, :]
                     for j in range(no)]) if no else np.zeros((0, xi.size, n_mem))
    from .fmu.kernel_file import KERNEL_FORMAT_VERSION, load_kernels, write_kernel_file
    data = dict(format_version=KERNEL_FORMAT_VERSION, dt=dt, speed=speed, n_mem=n_mem, wheel_position=x0,
                observer_x=np.asarray(observer_x, float), observer_y=np.asarray(observer_y, float),
                rail=rail, ballast=0.5 * rail, soil_xi=xi, soil=soil)
    write_kernel_file(path, data)
    stored = load_kernels(path)     # the kernels the FMU computes with (float32, trimmed)
    data.update(rail=stored.rail, ballast=stored.ballast, soil_xi=stored.soil_xi, soil=stored.soil)
    return data, (M, C, K)


# ================================================================================== plots
def write_plots(results, out_dir, prefix=""):
    """contact forces (vs time and vs wheel position), rail displacement under each wheel, soil
    displacement at the observers; one PNG each; ``results``: SimResults of one roughness case
    (several couplings). Returns the written paths."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    styles = {"implicit": dict(lw=1.2), "explicit": dict(lw=0.9, ls="--"),
              "iterated": dict(lw=0.8, ls=":")}
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    ref = next((r for r in results if r.coupling == "implicit"), results[0])
    title = f"{ref.summary['roughness']}; v = {ref.speed:g} m/s, dt = {ref.dt * 1e3:g} ms, {ref.contact} contact"
    paths = []

    def finish(fig, name):
        fig.suptitle(title, fontsize=9)
        fig.tight_layout()
        p = out_dir / f"{prefix}{name}.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)

    def ylim_from_ref(ax, data, pad=0.15):
        lo, hi = float(np.min(data)), float(np.max(data))
        span = hi - lo or abs(hi) or 1.0
        ax.set_ylim(lo - pad * span, hi + pad * span)

    t_settle = ref.n_settle * ref.dt
    from matplotlib.lines import Line2D
    # contact forces
    fig, axes = plt.subplots(2, 1, figsize=(9, 7))
    for r in results:
        diverged = bool(r.summary.get("diverged"))
        for i in range(4):
            kw = dict(styles.get(r.coupling, {}), color=colors[i % len(colors)])
            if diverged:
                kw["alpha"] = 0.5
            axes[0].plot(r.t, r.forces[:, i] / 1e3, **kw)
            if not diverged:   # (a diverged run would only clutter the position panel)
                c = slice(r.n_settle, None)
                axes[1].plot(r.wheel_x[c, i], r.forces[c, i] / 1e3, **kw)
        if diverged:
            axes[0].axvline(r.summary["diverged_at_s"], color="r", lw=0.8)
            axes[0].text(r.summary["diverged_at_s"], 0.02, f" {r.coupling} coupling diverged",
                         color="r", fontsize=8, transform=axes[0].get_xaxis_transform())
    ylim_from_ref(axes[0], ref.forces[ref.n_settle:] / 1e3)   # coupled phase (the rise is clipped)
    ylim_from_ref(axes[1], ref.forces[ref.n_settle:] / 1e3)
    axes[0].axvspan(0, t_settle, color="0.9", zorder=0)
    axes[0].text(0.5 * t_settle, 0.95, "static load\nramped, held", ha="center", va="top", fontsize=7,
                 transform=axes[0].get_xaxis_transform())
    axes[0].set_xlabel("time t [s]")
    axes[1].set_xlabel("wheel position x [m] (each wheel at its own position; coupled phase)")
    for ax in axes:
        ax.set_ylabel("contact force [kN]")
        ax.grid(alpha=0.3)
    handles = [Line2D([], [], color=colors[i % len(colors)], label=f"wheel {i + 1}") for i in range(4)]
    handles += [Line2D([], [], color="k", label=r.coupling, **styles.get(r.coupling, {})) for r in results]
    axes[0].legend(handles=handles, fontsize=7, ncol=len(handles), loc="lower right")
    finish(fig, "contact_forces")
    # rail
    fig, axes = plt.subplots(4, 1, figsize=(9, 8), sharex=True)
    for i, ax in enumerate(axes):
        for r in results:
            ax.plot(r.t, r.rail[:, i] * 1e3, label=r.coupling, **styles.get(r.coupling, {}))
        ylim_from_ref(ax, ref.rail[ref.n_settle:, i] * 1e3, pad=0.3)
        ax.axvspan(0, t_settle, color="0.9", zorder=0)
        ax.set_ylabel(f"wheel {i + 1}\n[mm]")
        ax.grid(alpha=0.3)
    axes[0].set_title("rail displacement under each wheel (down +); axes scaled to the coupled "
                      "phase (shaded: static load held)", fontsize=9)
    axes[0].legend(fontsize=7, ncol=4)
    axes[-1].set_xlabel("time t [s]")
    finish(fig, "rail_displacement")
    # soil
    no = ref.soil.shape[1]
    fig, axes = plt.subplots(max(no, 1), 1, figsize=(9, 2.2 * max(no, 1) + 1), sharex=True, squeeze=False)
    axes = axes[:, 0]
    for j in range(no):
        ax = axes[j]
        for r in results:
            ax.plot(r.t, r.soil[:, j] * 1e6, label=r.coupling, **styles.get(r.coupling, {}))
        ylim_from_ref(ax, ref.soil[:, j] * 1e6)
        # times at which the wheels pass the observer
        for i in range(4):
            tp = (ref.observer_x[j] - ref.wheel_positions[i]) / ref.speed if ref.speed > 0 else np.nan
            if ref.t[0] <= tp <= ref.t[-1]:
                ax.axvline(tp, color="0.7", lw=0.6, ls=":")
        ax.set_ylabel(f"observer {j + 1}\n[um]")
        ax.set_title(f"x = {ref.observer_x[j]:g} m, y = {ref.observer_y[j]:g} m", fontsize=8)
        ax.grid(alpha=0.3)
    if no == 0:
        axes[0].text(0.5, 0.5, "no observers in this FMU", ha="center", transform=axes[0].transAxes)
    else:
        axes[0].legend(fontsize=7)
    axes[-1].set_xlabel("time t [s] (dotted: a wheel passes x_observer)")
    finish(fig, "soil_displacement")
    return paths


# ================================================================================== example
def default_roughness_cases(seed=1):
    return {"sine": SineRoughness(0.1e-3, 1.0), "random": RandomRoughness(seed=seed)}


def run_example(fmu_path, out_dir, *, duration=2.0, couplings=("explicit", "implicit"),
                cases=None, contact="hertz", settle=0.2, ramp=0.1, seed=1, plots=True,
                verbose=True):
    """Run the vehicle on the FMU for each roughness case and coupling; write plots and
    ``summary.json`` to out_dir. Returns {"cases": {case: {coupling: summary}}, "files": [...]}."""
    from fmpy import extract
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cases = cases or default_roughness_cases(seed)
    unzipdir = extract(str(fmu_path))
    report = {"fmu": str(fmu_path), "cases": {}, "files": []}
    try:
        for name, rough in cases.items():
            results = []
            for coupling in couplings:
                track = TrackFMU(fmu_path, unzipdir=unzipdir, instance_name=f"{name}_{coupling}")
                try:
                    r = simulate(track, coupling=coupling, duration=duration, roughness=rough,
                                 contact=contact, settle=settle, ramp=ramp)
                finally:
                    track.close()
                results.append(r)
                report["cases"].setdefault(name, {})[coupling] = r.summary
                if verbose:
                    print(format_summary(r.summary, f"{name} / {coupling}"), file=sys.stderr, flush=True)
            if plots:
                report["files"] += [str(p) for p in write_plots(results, out_dir, prefix=f"{name}_")]
        if results:
            report["vehicle"] = Vehicle(results[0].wheel_positions).describe()
    finally:
        import shutil
        shutil.rmtree(unzipdir, ignore_errors=True)
    (out_dir / "summary.json").write_text(json.dumps(report, indent=2))
    report["files"].append(str(out_dir / "summary.json"))
    return report


def format_summary(s, title=""):
    lines = [f"{title}:" if title else ""]
    if s.get("diverged"):
        lines.append(f"  DIVERGED at t = {s['diverged_at_s']:.4f} s (explicit stability number "
                     f"k_H*(c_ii - d_ii) = {s['explicit_stability_number']:.3g}; the explicit "
                     "coupling needs a smaller step)")
    lines += [
        f"  contact force      max {s['max_contact_force_N'] / 1e3:9.2f} kN   min "
        f"{s['min_contact_force_N'] / 1e3:9.2f} kN   static {s['static_wheel_load_N'] / 1e3:.2f} kN",
        f"  dynamic factor     {s['dynamic_factor']:.4f}    loss of contact: {s['loss_of_contact_steps']} "
        "wheel-steps",
        f"  max |rail| {s['max_rail_displacement_m'] * 1e3:.4f} mm   max |soil| "
        f"{s['max_soil_displacement_m'] * 1e6:.3f} um",
        f"  {s['steps']} steps ({s['coupled_steps']} coupled)   wall {s['wall_time_s']:.2f} s   "
        f"{s['us_per_step']:.1f} us/step",
    ]
    return "\n".join(l for l in lines if l)


def _parser():
    p = argparse.ArgumentParser(description="Four-axle vehicle on the track-ground FMU "
                                "(Hertzian contact, rail roughness; explicit/implicit coupling).")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("fmu", nargs="?", help="track FMU (.fmu) with 4 wheels")
    src.add_argument("--synthetic", action="store_true",
                     help="build and use an FMU of a synthetic track (no soil physics)")
    p.add_argument("--out", default="vehicle-output", help="output folder (default %(default)s)")
    p.add_argument("--duration", type=float, default=2.0, help="simulated time [s]")
    p.add_argument("--couplings", default="explicit,implicit",
                   help="comma-separated: explicit, implicit, iterated (default %(default)s)")
    p.add_argument("--contact", choices=("hertz", "linear"), default="hertz")
    p.add_argument("--settle", type=float, default=0.2, help="static-load phase [s]")
    p.add_argument("--seed", type=int, default=1, help="seed of the random roughness")
    return p


def main(argv=None):
    args = _parser().parse_args(argv)
    couplings = tuple(c.strip() for c in args.couplings.split(",") if c.strip())
    bad = [c for c in couplings if c not in COUPLINGS]
    if bad:
        raise SystemExit(f"unknown coupling(s) {bad}; choose from {COUPLINGS}")
    fmu = args.fmu
    if args.synthetic:
        from .fmu.build import build_fmu
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        synthetic_track_kernels(out / "synthetic_kernels.npz")
        fmu = build_fmu(out / "synthetic_kernels.npz", out / "synthetic_track.fmu", model_name="SynthTrack")
    report = run_example(fmu, args.out, duration=args.duration, couplings=couplings,
                         contact=args.contact, settle=args.settle, seed=args.seed)
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
