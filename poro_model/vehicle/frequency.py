"""The steady contact forces of a linear vehicle-track system under a sinusoidal roughness
(frequency domain): the independent check of the time-domain coupling."""

from __future__ import annotations

import numpy as np

__all__ = ["frequency_domain_force"]


def frequency_domain_force(kernels_rail, dt, vehicle, k_H, wheel_positions, speed,
                           amplitude, wavelength, phase=0.0, discrete=True) -> np.ndarray:
    """Steady contact-force phasors (nc,) [N] for r_i(x) = amplitude_i sin(2 pi x / wavelength +
    phase_i) with the linearised contact F - F0 = k_H (z - w - r).

    ``F(t) - F0 = Re(F_hat exp(i omega t))``, omega = 2 pi speed / wavelength. Solution of
    ``(I / k_H + R(omega) - V(omega)) F_hat = -r_hat`` with r_hat_i = -i amplitude_i
    exp(i (k x0_i + phase_i)) (r_i(t) = Re(r_hat_i e^{i omega t})), V the vehicle's contact
    receptance (negative: the force pushes the wheel up), R the track's moving-frame rail
    receptance over the nc contacts (``wheel_positions``: the contacts' positions at t = 0;
    ``amplitude`` and ``phase`` scalars or per contact, e.g. different on the two rails):

    * discrete=True: exactly the sampled-data system of the implicit coupling: R = sum_l rail[l]
      e^{-i omega l dt} (end-of-step rail per force held over the step), V = e^{i omega dt}
      P (e^{i omega dt} I - Phi)^{-1} G_F (ZOH vehicle, end-of-step contact point); the phasor
      refers to the samples t_{n+1} = (n + 1) dt;
    * discrete=False: continuous time: R(omega) = sum_l rail[l] e^{-i omega (l+1) dt} i omega dt /
      (1 - e^{-i omega dt}) (the kernels read as ZOH step responses of a continuous system), V the
      vehicle's continuous receptance.
    """
    rail = np.asarray(kernels_rail)
    nc = rail.shape[1]
    omega = 2 * np.pi * speed / wavelength
    kx = 2 * np.pi / wavelength
    x0 = np.asarray(wheel_positions, dtype=float)
    amp = np.broadcast_to(np.asarray(amplitude, dtype=float), (nc,))
    ph = np.broadcast_to(np.asarray(phase, dtype=float), (nc,))
    r_hat = -1j * amp * np.exp(1j * (kx * x0 + ph))
    lags = np.arange(rail.shape[0])
    z = np.exp(1j * omega * dt)
    if discrete:
        R = np.tensordot(np.exp(-1j * omega * lags * dt), rail, axes=(0, 0))
        Phi, GF, _ = vehicle.zoh(dt)
        n = vehicle.ndof
        V = z * vehicle.P @ np.linalg.solve(z * np.eye(Phi.shape[0]) - Phi, GF)[:n]
    else:
        R = np.tensordot(np.exp(-1j * omega * (lags + 1) * dt), rail, axes=(0, 0)) \
            * (1j * omega * dt / (1 - np.exp(-1j * omega * dt)))
        V = vehicle.contact_receptance(omega)
    A = np.diag(1.0 / np.broadcast_to(np.asarray(k_H, dtype=float), (nc,))) + R - V
    return np.linalg.solve(A, -r_hat)
