"""Plots of vehicle runs (PNG, matplotlib Agg): single rail (:func:`write_plots`), two rails
(:func:`write_two_rail_plots`) and a run at varying speed (:func:`write_speed_plots`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["write_plots", "write_two_rail_plots", "write_speed_plots"]


def write_plots(results, out_dir, prefix="") -> list:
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


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save(plt, fig, out_dir, name, title, paths):
    import textwrap
    fig.suptitle("\n".join(textwrap.wrap(title, 110)), fontsize=8)
    fig.tight_layout()
    p = Path(out_dir) / f"{name}.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    paths.append(p)


def _soil_panels(plt, ref, xaxis, xlabel, passages=True, steps=slice(None)):
    """One panel per observer: the soil displacement against ``xaxis`` (n,), over ``steps``."""
    no = ref.soil.shape[1]
    fig, axes = plt.subplots(max(no, 1), 1, figsize=(9, 2.2 * max(no, 1) + 1), sharex=True, squeeze=False)
    axes = axes[:, 0]
    for j in range(no):
        ax = axes[j]
        ax.plot(xaxis[steps], ref.soil[steps, j] * 1e6, lw=1.0)
        ax.set_ylabel(f"observer {j + 1}\n[um]")
        ax.set_title(f"x = {ref.observer_x[j]:g} m, y = {ref.observer_y[j]:g} m"
                     + (" (left side)" if ref.rails == 2 and ref.observer_y[j] > 0 else
                        " (right side)" if ref.rails == 2 and ref.observer_y[j] < 0 else ""), fontsize=8)
        ax.grid(alpha=0.3)
        if passages:    # where a wheelset passes the observer (a wheel's position = x_observer)
            nw = ref.wheel_positions.size
            for i in range(nw):
                hit = np.flatnonzero(np.diff(np.sign(ref.wheel_x[steps, i] - ref.observer_x[j])) != 0)
                for k in hit[:1]:
                    ax.axvline(xaxis[steps][k], color="0.7", lw=0.6, ls=":")
    if no == 0:
        axes[0].text(0.5, 0.5, "no observers in this FMU", ha="center", transform=axes[0].transAxes)
    axes[-1].set_xlabel(xlabel + (" (dotted: a wheelset passes x_observer)" if passages and no else ""))
    return fig


def write_two_rail_plots(results, out_dir, prefix="") -> list:
    """A full vehicle on two rails (``results``: SimResults of one roughness case; the implicit
    run is plotted if there is one that did not diverge, else the first): the left and right
    contact forces and their difference against the wheelset position, the left and right rail
    displacement under each wheelset, the soil at the observers. Returns the paths."""
    plt = _pyplot()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    ref = next((r for r in results if r.coupling == "implicit" and not r.summary.get("diverged")), results[0])
    nw = ref.wheel_positions.size
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    c = slice(ref.n_settle, None)
    title = (f"full vehicle on two rails; {ref.summary['roughness']}; v = {ref.speed:g} m/s, "
             f"dt = {ref.dt * 1e3:g} ms, {ref.coupling} coupling")
    paths = []
    fig, axes = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    for i in range(nw):
        col = colors[i % len(colors)]
        x = ref.wheel_x[c, i]
        axes[0].plot(x, ref.forces[c, i] / 1e3, color=col, lw=1.1, label=f"wheelset {i + 1} left")
        axes[0].plot(x, ref.forces[c, nw + i] / 1e3, color=col, lw=0.9, ls="--", label=f"wheelset {i + 1} right")
        axes[1].plot(x, (ref.forces[c, i] - ref.forces[c, nw + i]) / 1e3, color=col, lw=1.0,
                     label=f"wheelset {i + 1}")
    axes[0].set_ylabel("contact force [kN]")
    axes[1].set_ylabel("left - right [kN]")
    axes[1].set_xlabel("wheelset position x [m] (coupled phase)")
    axes[0].legend(fontsize=7, ncol=4)
    axes[1].legend(fontsize=7, ncol=4)
    for ax in axes:
        ax.grid(alpha=0.3)
    _save(plt, fig, out_dir, f"{prefix}contact_forces", title, paths)
    fig, axes = plt.subplots(nw, 1, figsize=(9, 8), sharex=True)
    for i, ax in enumerate(axes):
        ax.plot(ref.t[c], ref.rail[c, i] * 1e3, lw=1.1, label="left rail")
        ax.plot(ref.t[c], ref.rail[c, nw + i] * 1e3, lw=0.9, ls="--", label="right rail")
        ax.set_ylabel(f"wheelset {i + 1}\n[mm]")
        ax.grid(alpha=0.3)
    axes[0].set_title("rail displacement under each wheel (down +), coupled phase", fontsize=9)
    axes[0].legend(fontsize=7, ncol=2)
    axes[-1].set_xlabel("time t [s]")
    _save(plt, fig, out_dir, f"{prefix}rail_displacement", title, paths)
    fig = _soil_panels(plt, ref, ref.t, "time t [s]")
    fig.axes[0].set_title(fig.axes[0].get_title() + "  -  ground surface (down +), the whole vehicle", fontsize=8)
    _save(plt, fig, out_dir, f"{prefix}soil_displacement", title, paths)
    return paths


def write_speed_plots(result, out_dir, prefix="accelerating_") -> list:
    """A run at varying speed: the speed history, the rail displacement under each wheel and the
    soil at the observers against the instantaneous speed. Returns the paths."""
    plt = _pyplot()
    r = result
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    c = slice(r.n_settle, None)
    v = r.speeds
    title = (f"{r.summary['roughness']}; speed {v[c].min():.0f} -> {v[c].max():.0f} m/s, "
             f"dt = {r.dt * 1e3:g} ms, {r.coupling} coupling")
    paths = []
    if r.rails == 2:
        return _two_rail_speed_plots(plt, r, out_dir, prefix, title)
    nc = r.forces.shape[1]
    fig, axes = plt.subplots(3, 1, figsize=(9, 9))
    axes[0].plot(r.t, v, lw=1.2)
    axes[0].set_xlabel("time t [s]")
    axes[0].set_ylabel("speed [m/s]")
    for i in range(nc):
        axes[1].plot(v[c], r.rail[c, i] * 1e3, lw=0.8, label=f"wheel {i + 1}")
        axes[2].plot(v[c], r.forces[c, i] / 1e3, lw=0.6, label=f"wheel {i + 1}")
    axes[1].set_ylabel("rail under the wheel [mm]")
    axes[2].set_ylabel("contact force [kN]")
    for ax in axes[1:]:
        ax.set_xlabel("speed [m/s]")
        ax.legend(fontsize=7, ncol=nc)
    for ax in axes:
        ax.grid(alpha=0.3)
    _save(plt, fig, out_dir, f"{prefix}rail_displacement", title, paths)
    fig = _soil_panels(plt, r, v, "speed [m/s] (instantaneous; coupled phase)", passages=True, steps=c)
    _save(plt, fig, out_dir, f"{prefix}soil_displacement", title, paths)
    return paths


def _two_rail_speed_plots(plt, r, out_dir, prefix, title) -> list:
    """:func:`write_speed_plots` of a full vehicle on two rails: the speed history, the left and
    right contact forces and rail displacements under each wheelset against the speed, and the
    soil on both sides of the track against the speed."""
    c = slice(r.n_settle, None)
    v = r.speeds
    nw = r.wheel_positions.size
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    title = "full vehicle on two rails; " + title
    paths = []
    fig, axes = plt.subplots(4, 1, figsize=(9, 11))
    axes[0].plot(r.t, v, lw=1.2)
    axes[0].set_xlabel("time t [s]")
    axes[0].set_ylabel("speed [m/s]")
    for i in range(nw):
        col = colors[i % len(colors)]
        axes[1].plot(v[c], r.forces[c, i] / 1e3, color=col, lw=0.7, label=f"wheelset {i + 1} left")
        axes[1].plot(v[c], r.forces[c, nw + i] / 1e3, color=col, lw=0.6, ls="--", label=f"wheelset {i + 1} right")
        axes[2].plot(v[c], (r.forces[c, i] - r.forces[c, nw + i]) / 1e3, color=col, lw=0.7,
                     label=f"wheelset {i + 1}")
        axes[3].plot(v[c], r.rail[c, i] * 1e3, color=col, lw=0.8, label=f"wheelset {i + 1} left")
        axes[3].plot(v[c], r.rail[c, nw + i] * 1e3, color=col, lw=0.7, ls="--", label=f"wheelset {i + 1} right")
    axes[1].set_ylabel("contact force [kN]")
    axes[2].set_ylabel("left - right [kN]")
    axes[3].set_ylabel("rail under the wheel [mm]\n(down +)")
    for ax in axes[1:]:
        ax.set_xlabel("speed [m/s] (instantaneous; coupled phase)")
        ax.legend(fontsize=6, ncol=4)
    for ax in axes:
        ax.grid(alpha=0.3)
    _save(plt, fig, out_dir, f"{prefix}rail_displacement", title, paths)
    fig = _soil_panels(plt, r, v, "speed [m/s] (instantaneous; coupled phase)", passages=True, steps=c)
    fig.axes[0].set_title(fig.axes[0].get_title() + "  -  ground surface (down +), the whole vehicle", fontsize=8)
    _save(plt, fig, out_dir, f"{prefix}soil_displacement", title, paths)
    return paths
