"""The vehicle models: linear vertical multibody models of a four-axle coach.

* :class:`Vehicle`: HALF a vehicle, one rail's share (for a single-rail track FMU): car body
  bounce and pitch, two bogies (bounce, pitch), four wheels; 10 DOFs, 4 contacts.
* :class:`FullVehicle`: the whole vehicle on two rails (for a two-rail track FMU): car body and
  two bogies with bounce, pitch and roll, four wheelsets with bounce and roll, each with a left
  and a right wheel; primary and secondary suspensions per side; 17 DOFs, 8 contacts.

Both are ``M q'' + C q' + K q = f_g + B F`` with B = -P^T, P the contact-point rows
(``z_contact = P q``): a contact force F (wheel on rail, downward positive) pushes its wheel up.

Conventions (SI units): every displacement is DOWNWARD positive; a point at the longitudinal
offset a (a > 0 forward, +x) and the lateral offset y (y > 0 on the LEFT, the side of the left
rail) of a body moves down by ``z + a theta + y phi``: pitch theta positive with the forward
end down, roll phi positive with the left side down. z = 0 with the springs unstressed and the
wheels just touching the undeformed smooth rails.

With left and right equal (symmetric loads and motion) the full vehicle's bounce and pitch are
exactly the half vehicle's (full masses on two sides' suspensions = the half masses on one
side's): the two models agree wheel by wheel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["VehicleParams", "Vehicle", "FullVehicle", "DEFAULT_WHEEL_POSITIONS", "GRAVITY",
           "whole_vehicle_on_one_rail"]

#: wheel positions along the track at t = 0 [m]; the wheels move towards +x, so the wheel with
#: the largest x (wheel 4) leads and wheel 1 trails
DEFAULT_WHEEL_POSITIONS = (0.0, 2.5, 17.5, 20.0)
GRAVITY = 9.81


@dataclass(frozen=True)
class VehicleParams:
    """A passenger coach (full-vehicle values).

    Typical values of a four-axle passenger coach (order of magnitude of the coaches in the
    vehicle-track literature, e.g. Zhai's and Knothe's data sets); OUR CHOICE, not measured.
    Suspension values are per axle box (primary: one wheel, one side) and per bogie side
    (secondary): one side's, never multiplied by ``share``. The half :class:`Vehicle` takes
    ``share`` of the masses and inertias; the :class:`FullVehicle` takes them whole and uses the
    roll inertias and the lateral half-distances (not used by the half vehicle).

    Parameters
    ----------
    car_mass, bogie_mass, wheelset_mass : float
        [kg]; the wheelset is unsprung.
    car_pitch_inertia, bogie_pitch_inertia : float
        [kg m^2].
    car_roll_inertia, bogie_roll_inertia, wheelset_roll_inertia : float
        [kg m^2] (full vehicle only).
    k1, c1 : float
        Primary stiffness [N/m] and damping [N s/m] per axle box.
    k2, c2 : float
        Secondary stiffness [N/m] and damping [N s/m] per bogie side.
    hertz_constant : float
        C_H [N/m^1.5] of one wheel-rail contact.
    share : float
        The half vehicle's share of the masses and inertias, in (0, 1].
    contact_half_distance : float
        Lateral distance of a wheel-rail contact from the vehicle's centre line [m] (full
        vehicle; 0.75 m: standard gauge, rail centres 1.5 m apart).
    primary_half_distance, secondary_half_distance : float
        Lateral distance of the primary (axle-box) and secondary springs from the centre line [m].
    gravity : float
        [m/s^2].
    """
    car_mass: float = 40.0e3
    car_pitch_inertia: float = 2.0e6      # ~ M L^2 / 12, L ~ 24 m
    bogie_mass: float = 2.6e3
    bogie_pitch_inertia: float = 1.5e3
    wheelset_mass: float = 1.5e3
    k1: float = 1.2e6
    c1: float = 10.0e3
    k2: float = 0.6e6
    c2: float = 30.0e3
    hertz_constant: float = 9.4e10        # wheel radius ~0.46 m, UIC60 rail, steel
    share: float = 0.5
    gravity: float = GRAVITY
    car_roll_inertia: float = 6.0e4       # ~ M (w^2 + h^2) / 12, w ~ h ~ 3 m
    bogie_roll_inertia: float = 1.0e3     # ~ m w^2 / 12, w ~ 2 m
    wheelset_roll_inertia: float = 800.0  # axle 2 m, wheels at its ends
    contact_half_distance: float = 0.75
    primary_half_distance: float = 1.0
    secondary_half_distance: float = 1.0

    def __post_init__(self):
        for name in ("car_mass", "car_pitch_inertia", "bogie_mass", "bogie_pitch_inertia", "wheelset_mass",
                     "k1", "k2", "hertz_constant", "gravity", "car_roll_inertia", "bogie_roll_inertia",
                     "wheelset_roll_inertia", "contact_half_distance", "primary_half_distance",
                     "secondary_half_distance"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"VehicleParams.{name} = {value!r} must be finite and > 0")
        for name in ("c1", "c2"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"VehicleParams.{name} = {value!r} must be finite and >= 0")
        if not 0 < self.share <= 1:
            raise ValueError(f"VehicleParams.share = {self.share!r} must be in (0, 1]")


def whole_vehicle_on_one_rail(p: VehicleParams | None = None) -> VehicleParams:
    """Params of the half :class:`Vehicle` that is the whole vehicle on a single-rail model of
    the WHOLE track (``poro_model.track.whole_track``): all of the masses (share 1), both sides'
    suspensions (2 k1, 2 c1, 2 k2, 2 c2) and an axle's two contacts in parallel (2 C_H); its
    contact force is an axle's (the sum of the left and right wheel forces)."""
    from dataclasses import replace
    p = p or VehicleParams()
    return replace(p, share=1.0, k1=2 * p.k1, c1=2 * p.c1, k2=2 * p.k2, c2=2 * p.c2,
                   hertz_constant=2 * p.hertz_constant)


def _geometry(wheel_positions):
    """Sorted wheel order, bogie of each wheel, bogie centres and the car body's centre."""
    x = np.asarray(wheel_positions, dtype=float)
    if x.shape != (4,):
        raise ValueError(f"the vehicle has 4 wheel(set)s, got {x.size} wheel position(s)")
    order = np.argsort(x, kind="stable")
    xs = x[order]
    if not (xs[1] > xs[0] and xs[3] > xs[2] and xs[2] > xs[1]):
        raise ValueError(f"wheel positions must be 4 distinct values, got {x.tolist()}")
    bogie = np.empty(4, dtype=int)
    bogie[order] = (0, 0, 1, 1)                       # rear bogie b1 = 0, front bogie b2 = 1
    xb = np.array([0.5 * (xs[0] + xs[1]), 0.5 * (xs[2] + xs[3])])
    return x, order, bogie, xb, 0.5 * (xb[0] + xb[1]), np.array([xs[1] - xs[0], xs[3] - xs[2]])


class _LinearVehicle:
    """The common algebra: ``M q'' + C q' + K q = f_g - P^T F`` with the first ``n_s`` DOFs
    suspended (car body, bogies) and the others unsprung, ``P = [0 | P_u]``, P_u invertible.

    Subclasses call ``_start`` (parameters and geometry), set masses, K, C, f_gravity, P, n_s,
    contact_positions and call ``_finish``.
    """

    def _start(self, wheel_positions, params):
        """Parameters and the geometry along the track (:func:`_geometry`): (params, wheel
        positions, bogie of each wheel, bogie centres, car body centre)."""
        p = params or VehicleParams()
        self.params = p
        x, _, bogie, xb, xc, wheelbase = _geometry(wheel_positions)
        self.wheel_positions = x
        self.wheel_bogie = bogie
        self.bogie_wheelbase = wheelbase
        self.bogie_distance = float(xb[1] - xb[0])
        return p, x, bogie, xb, xc

    def _finish(self):
        self.ndof = self.masses.size
        self.nc = self.P.shape[0]
        self.M = np.diag(self.masses)
        self.B = -self.P.T.copy()
        s = slice(0, self.n_s)
        self._Kss_inv = np.linalg.inv(self.K[s, s])
        self._Pu = self.P[:, self.n_s:]
        if self._Pu.shape != (self.nc, self.nc):
            raise ValueError("the contacts must determine the unsprung DOFs")
        #: static contact forces on the undeformed level rails [N], contact order
        self.static_loads = self.static_forces(np.zeros(self.nc))
        trans = self.f_gravity != 0
        self.total_weight = float(np.sum(self.masses[trans]) * self.params.gravity)

    def static_state(self, contact_displacements) -> np.ndarray:
        """q of the static equilibrium with the contacts at the given displacements [m]
        (the unsprung DOFs from ``P_u q_u = z``, the suspended ones from their equilibrium)."""
        z = np.asarray(contact_displacements, dtype=float)
        q = np.empty(self.ndof)
        ns = self.n_s
        q[ns:] = np.linalg.solve(self._Pu, z)
        q[:ns] = self._Kss_inv @ (self.f_gravity[:ns] - self.K[:ns, ns:] @ q[ns:])
        return q

    def static_forces(self, contact_displacements) -> np.ndarray:
        """The contact forces [N] that hold :meth:`static_state` in equilibrium
        (``P_u^T F = f_u - K_u q``)."""
        q = self.static_state(contact_displacements)
        ns = self.n_s
        return np.linalg.solve(self._Pu.T, self.f_gravity[ns:] - self.K[ns:] @ q)

    def zoh(self, dt) -> tuple:
        """Exact discretization for inputs held over a step: x+ = Phi x + G_F F + g_g.

        State x = [q, q']; returns (Phi (2n, 2n), G_F (2n, nc), g_g (2n,)).
        """
        from scipy.linalg import expm
        n, nc = self.ndof, self.nc
        Minv = np.diag(1.0 / self.masses)
        A = np.zeros((2 * n + nc + 1, 2 * n + nc + 1))
        A[:n, n:2 * n] = np.eye(n)
        A[n:2 * n, :n] = -Minv @ self.K
        A[n:2 * n, n:2 * n] = -Minv @ self.C
        A[n:2 * n, 2 * n:2 * n + nc] = Minv @ self.B
        A[n:2 * n, 2 * n + nc] = Minv @ self.f_gravity
        E = expm(A * dt)
        return (np.ascontiguousarray(E[:2 * n, :2 * n]), np.ascontiguousarray(E[:2 * n, 2 * n:2 * n + nc]),
                np.ascontiguousarray(E[:2 * n, 2 * n + nc]))

    def contact_receptance(self, omega) -> np.ndarray:
        """Continuous-time (nc, nc) receptance of the contact points to the contact forces
        (negative at low frequency: a force pushes its wheel up)."""
        Z = self.K - omega ** 2 * self.M + 1j * omega * self.C
        return self.P @ np.linalg.solve(Z, self.B)

    wheel_receptance = contact_receptance


def _spring(K, C, d, k, c):
    K += k * np.outer(d, d)
    C += c * np.outer(d, d)


class Vehicle(_LinearVehicle):
    """Half (one rail's share of) a four-axle vehicle: 10 vertical DOFs, linear suspensions.

    DOFs q = [z_c, th_c, z_b1, th_b1, z_b2, th_b2, z_w(wheel 1..4)]. The wheels are the FMU's
    wheels, in the FMU's order; the geometry comes from their positions: sorted by x, the two
    rear wheels form the rear bogie (b1), the two front ones the front bogie (b2); a bogie's
    centre is midway between its wheels, the car body's centre midway between the bogie centres.
    The half vehicle is statically determinate: its static contact forces do not depend on the
    rail displacements.
    """

    rails = 1

    def __init__(self, wheel_positions=DEFAULT_WHEEL_POSITIONS, params: VehicleParams | None = None):
        p, x, bogie, xb, xc = self._start(wheel_positions, params)
        self.contact_positions = x.copy()
        s = p.share
        mw = s * p.wheelset_mass
        self.masses = np.array([s * p.car_mass, s * p.car_pitch_inertia,
                                s * p.bogie_mass, s * p.bogie_pitch_inertia,
                                s * p.bogie_mass, s * p.bogie_pitch_inertia, mw, mw, mw, mw])
        n = 10
        K, C = np.zeros((n, n)), np.zeros((n, n))

        def point(body, offset):  # displacement of a point of a body (down): z + a theta
            v = np.zeros(n)
            v[2 * body] = 1.0
            v[2 * body + 1] = offset
            return v

        for b in range(2):         # secondary: car body point above bogie b minus the bogie centre
            _spring(K, C, point(0, xb[b] - xc) - point(1 + b, 0.0), p.k2, p.c2)
        for i in range(4):         # primary: bogie point above wheel i minus the wheel
            d = point(1 + bogie[i], x[i] - xb[bogie[i]])
            d[6 + i] -= 1.0
            _spring(K, C, d, p.k1, p.c1)
        self.K, self.C = K, C
        trans = np.array([1, 0, 1, 0, 1, 0, 1, 1, 1, 1], dtype=float)
        self.f_gravity = self.masses * trans * p.gravity
        self.P = np.zeros((4, n))
        self.P[:, 6:] = np.eye(4)
        self.n_s = 6
        self._finish()

    def describe(self) -> dict:
        p = self.params
        return {
            "model": "half vehicle (one rail)", "share": p.share, "car_mass_kg": p.share * p.car_mass,
            "car_pitch_inertia_kgm2": p.share * p.car_pitch_inertia,
            "bogie_mass_kg": p.share * p.bogie_mass,
            "bogie_pitch_inertia_kgm2": p.share * p.bogie_pitch_inertia,
            "wheel_mass_kg": p.share * p.wheelset_mass, "k1_N_per_m": p.k1, "c1_Ns_per_m": p.c1,
            "k2_N_per_m": p.k2, "c2_Ns_per_m": p.c2, "hertz_constant": p.hertz_constant,
            "bogie_wheelbase_m": self.bogie_wheelbase.tolist(), "bogie_distance_m": self.bogie_distance,
            "static_wheel_loads_N": self.static_loads.tolist(),
        }


class FullVehicle(_LinearVehicle):
    """The whole four-axle vehicle on two rails: 17 vertical DOFs, linear suspensions per side.

    DOFs q = [z_c, th_c, ph_c, z_b1, th_b1, ph_b1, z_b2, th_b2, ph_b2, (z_w, ph_w) of wheelset
    1..4] (bounce, pitch, roll; module conventions). Geometry along the track as for the half
    :class:`Vehicle` (wheelset i at ``wheel_positions[i]``); across it: the secondary springs
    (k2, c2) of each bogie at y = +-``secondary_half_distance`` between the car body and the
    bogie, the primary springs (k1, c1) of each wheelset at y = +-``primary_half_distance``
    between the bogie and the wheelset, the contacts at y = +-``contact_half_distance``.
    Contacts (the two-rail FMU's order): the left wheels of wheelsets 1..4, then the right ones;
    z_contact = z_w +- b0 ph_w.

    Statically indeterminate (four springs under each three-DOF body): the static contact
    forces depend on the rail displacements through the twist (warp) of the supports; on level,
    equally deflected rails they are the weight's eighths.
    """

    rails = 2

    def __init__(self, wheel_positions=DEFAULT_WHEEL_POSITIONS, params: VehicleParams | None = None):
        p, x, bogie, xb, xc = self._start(wheel_positions, params)
        self.contact_positions = np.concatenate([x, x])
        self.contact_side = np.repeat([0, 1], 4)
        mw, Jw = p.wheelset_mass, p.wheelset_roll_inertia
        self.masses = np.array([p.car_mass, p.car_pitch_inertia, p.car_roll_inertia,
                                p.bogie_mass, p.bogie_pitch_inertia, p.bogie_roll_inertia,
                                p.bogie_mass, p.bogie_pitch_inertia, p.bogie_roll_inertia,
                                mw, Jw, mw, Jw, mw, Jw, mw, Jw])
        n = 17
        K, C = np.zeros((n, n)), np.zeros((n, n))

        def point(body, a, y):   # body 0 car, 1-2 bogies: z + a theta + y phi
            v = np.zeros(n)
            v[3 * body:3 * body + 3] = (1.0, a, y)
            return v

        def wheelset(i, y):      # wheelset i: z_w + y phi_w
            v = np.zeros(n)
            v[9 + 2 * i:11 + 2 * i] = (1.0, y)
            return v

        b0, b1, b2 = p.contact_half_distance, p.primary_half_distance, p.secondary_half_distance
        for side in (1.0, -1.0):
            for b in range(2):
                _spring(K, C, point(0, xb[b] - xc, side * b2) - point(1 + b, 0.0, side * b2), p.k2, p.c2)
            for i in range(4):
                d = point(1 + bogie[i], x[i] - xb[bogie[i]], side * b1) - wheelset(i, side * b1)
                _spring(K, C, d, p.k1, p.c1)
        self.K, self.C = K, C
        trans = np.zeros(n)
        trans[[0, 3, 6, 9, 11, 13, 15]] = 1.0
        self.f_gravity = self.masses * trans * p.gravity
        self.P = np.stack([wheelset(i, side * b0) for side in (1.0, -1.0) for i in range(4)])
        self.n_s = 9
        self._finish()

    def describe(self) -> dict:
        p = self.params
        return {
            "model": "full vehicle (two rails)", "car_mass_kg": p.car_mass,
            "car_pitch_inertia_kgm2": p.car_pitch_inertia, "car_roll_inertia_kgm2": p.car_roll_inertia,
            "bogie_mass_kg": p.bogie_mass, "bogie_pitch_inertia_kgm2": p.bogie_pitch_inertia,
            "bogie_roll_inertia_kgm2": p.bogie_roll_inertia, "wheelset_mass_kg": p.wheelset_mass,
            "wheelset_roll_inertia_kgm2": p.wheelset_roll_inertia,
            "wheel_mass_kg": 0.5 * p.wheelset_mass,
            "k1_N_per_m": p.k1, "c1_Ns_per_m": p.c1, "k2_N_per_m": p.k2, "c2_Ns_per_m": p.c2,
            "hertz_constant": p.hertz_constant, "contact_half_distance_m": p.contact_half_distance,
            "primary_half_distance_m": p.primary_half_distance,
            "secondary_half_distance_m": p.secondary_half_distance,
            "bogie_wheelbase_m": self.bogie_wheelbase.tolist(), "bogie_distance_m": self.bogie_distance,
            "static_wheel_loads_N": self.static_loads.tolist(),
        }
