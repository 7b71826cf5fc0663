"""Figures of the command line (``--plot PNG``, ``--map PNG``): matplotlib with the Agg backend.

Each function takes plain arrays with their units, writes one PNG and returns its path. The
command modules only call these.
"""

from __future__ import annotations

import numpy as np

__all__ = ["plot_dispersion", "plot_critical_speed", "plot_receptance", "plot_sweep",
           "plot_profile", "plot_map"]


def _figure(**kw):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt, plt.subplots(**kw)


def _save(plt, fig, path):
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_dispersion(path, frequency, phase_velocity, track_velocity=None, title="") -> str:
    """Phase velocity [m/s] of each mode (columns) against frequency [Hz]; optional track curve."""
    plt, (fig, ax) = _figure(figsize=(6.4, 4.4))
    pv = np.asarray(phase_velocity, float)
    for m in range(pv.shape[1]):
        ax.plot(frequency, pv[:, m], "-", marker=".", ms=3, label=f"ground mode {m}")
    if track_velocity is not None:
        ax.plot(frequency, track_velocity, "k--", label="track on rigid ground")
    ax.set_xlabel("frequency f [Hz]")
    ax.set_ylabel("phase velocity c [m/s]")
    ax.set_title(title or "dispersion curves")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return _save(plt, fig, path)


def plot_critical_speed(path, inter, peak, title="") -> str:
    """Left: the track and ground curves and their intersection; right: rail_max/static vs speed."""
    plt, (fig, (a1, a2)) = _figure(ncols=2, figsize=(11, 4.4))
    a1.plot(inter.curve_frequency, inter.ground_velocity, "-", label="ground, fundamental mode")
    a1.plot(inter.curve_frequency, inter.track_velocity, "k--", label="track on rigid ground")
    if inter.speed is not None:
        a1.plot([inter.frequency], [inter.speed], "ro",
                label=f"intersection {inter.speed:.1f} m/s, {inter.frequency:.1f} Hz")
    finite = np.isfinite(inter.ground_velocity)
    if np.any(finite):
        a1.set_ylim(0, 2.5 * float(np.nanmax(inter.ground_velocity)))
    a1.set_xlabel("frequency f [Hz]")
    a1.set_ylabel("phase velocity c [m/s]")
    a1.set_title("dispersion intersection")
    a1.grid(True, alpha=0.3)
    a1.legend(fontsize=8)
    a2.plot(peak.speeds, peak.rail_max / peak.rail_static, "-o", ms=3, label="coupled model")
    a2.axvline(peak.speed, color="r", lw=0.8, label=f"peak {peak.speed:.1f} m/s (x{peak.amplification:.3g})")
    if inter.speed is not None:
        a2.axvline(inter.speed, color="k", ls="--", lw=0.8, label=f"intersection {inter.speed:.1f} m/s")
    a2.set_xlabel("load speed c [m/s]")
    a2.set_ylabel("rail deflection max|w_R| / static [-]")
    a2.set_title("constant moving load on the rail")
    a2.grid(True, alpha=0.3)
    a2.legend(fontsize=8)
    if title:
        fig.suptitle(title)
    return _save(plt, fig, path)


def plot_receptance(path, frequency, curves: dict, title="") -> str:
    """Magnitude [m/N] (log) and phase [deg] of each receptance in ``curves`` against f [Hz]."""
    plt, (fig, (a1, a2)) = _figure(nrows=2, sharex=True, figsize=(6.4, 6.0))
    for name, values in curves.items():
        v = np.asarray(values, complex)
        a1.semilogy(frequency, np.abs(v), label=name)
        a2.plot(frequency, np.degrees(np.angle(v)), label=name)
    a1.set_ylabel("|receptance| [m/N]")
    a2.set_ylabel("phase [deg]")
    a2.set_xlabel("frequency f [Hz]")
    a1.set_title(title or "receptance")
    for a in (a1, a2):
        a.grid(True, alpha=0.3)
        a.legend(fontsize=8)
    return _save(plt, fig, path)


def plot_sweep(path, speed, u_max, title="") -> str:
    """u_max [m] against load speed [m/s]."""
    plt, (fig, ax) = _figure(figsize=(6.4, 4.4))
    ax.plot(speed, u_max, "-o", ms=3)
    ax.set_xlabel("load speed c [m/s]")
    ax.set_ylabel("u_max = max_x |u_z(x, 0)| [m]")
    ax.set_title(title or "soil surface displacement against speed")
    ax.grid(True, alpha=0.3)
    return _save(plt, fig, path)


def plot_profile(path, x, lines: dict, title="") -> str:
    """Re and |.| of each complex line (m) along the track x [m] (moving frame)."""
    plt, (fig, ax) = _figure(figsize=(6.4, 4.4))
    for name, values in lines.items():
        v = np.asarray(values, complex)
        (ln,) = ax.plot(x, v.real, "-", label=f"Re {name}")
        ax.plot(x, np.abs(v), ":", color=ln.get_color(), label=f"|{name}|")
    ax.set_xlabel("x [m] (moving frame, > 0 ahead of the load)")
    ax.set_ylabel("displacement, downward [m]")
    ax.set_title(title or "profile along the track")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return _save(plt, fig, path)


def plot_map(path, x, y, u, title="") -> str:
    """Map of Re u_z(x, y) [m] of the soil surface (x along the track, y across, [m])."""
    plt, (fig, ax) = _figure(figsize=(7.0, 4.8))
    u = np.asarray(u, complex)
    # the field under the load is much larger than the waves around it: clip the colours at
    # the 98th percentile of |Re u_z| so that the wave pattern shows (the load area saturates)
    lim = float(np.percentile(np.abs(u.real), 98)) or float(np.max(np.abs(u.real))) or 1.0
    mesh = ax.pcolormesh(x, y, u.real.T, shading="auto", cmap="RdBu_r", vmin=-lim, vmax=lim)
    fig.colorbar(mesh, ax=ax, extend="both", label="Re u_z [m] (downward; clipped at the 98th percentile)")
    ax.set_xlabel("x [m] (along the track, moving frame)")
    ax.set_ylabel("y [m] (across the track)")
    ax.set_aspect("equal", adjustable="box")
    ax.set_title(title or "soil surface displacement u_z(x, y)")
    return _save(plt, fig, path)
