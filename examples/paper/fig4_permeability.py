"""Seed paper figure 4: influence of permeability, Biot against viscoelastic soils (section 4.1.2).

Normalised u_max against c/v_S at f = 64 Hz (a) and 1 Hz (b) for the section 4.1 Biot layer
with K = 1e-9 and 1e-7 m^3 s/kg and for the two viscoelastic layers: 'viscoelastic 1'
(rho = 1816 kg/m^3, v_S = 234.7 m/s) and 'viscoelastic 2' (rho = 1490 kg/m^3, v_S = 259.1 m/s),
both with lambda = 2.33e8 Pa, mu = 1e8 Pa. Each curve uses its own v_S and u_max(c = 0).

The paper gives the viscoelastic soils no damping; an undamped elastic layer on a stiff base
has real mode poles on the integration path, on which the adaptive quadrature does not
converge (c = 0 did not finish in 6 min). They get the tiny loss factor
common.VISCOELASTIC_LOSS = 1e-3 (--loss to change it). Between about 0.92 and 1.0 v_S at
64 Hz the per-panel estimate of these lightly damped curves is optimistic at tolerance 1e-3
(the first run changed by up to 36 % at 1e-4): the line path's convergence check
(poro_model.transforms.near_real_pole) re-solves them there, down to 1e-6; see README.md. The
Biot layers keep the paper's zero skeleton loss.

Writes fig4.png/.csv/.json into --out.
"""

from __future__ import annotations

import time

import common as C

FREQUENCIES = (64.0, 1.0)
PANEL = {64.0: "a", 1.0: "b"}
SOILS = (("seed_4_1_K1e-9", "poroviscoelastic, K = 1e-9"),
         ("seed_4_1_K1e-7", "poroviscoelastic, K = 1e-7"),
         ("seed_4_1_viscoelastic1", "viscoelastic 1 (rho = 1816)"),
         ("seed_4_1_viscoelastic2", "viscoelastic 2 (rho = 1490)"))


def curves_for(frequencies, loss=C.VISCOELASTIC_LOSS):
    out = []
    for f in frequencies:
        for name, label in SOILS:
            base = C.case(name)
            g = base.ground
            info = {"case": name}
            if C.top_medium(g).model == "elastic":
                g = C.with_top_medium(g, loss_factor=loss)
                info["loss_factor"] = loss
            out.append(C.Curve(label=f"{label} (v_S = {C.shear_speed(g):.0f})",
                               panel=PANEL.get(f, f"{f:g} Hz"), ground=g,
                               load=C.replace(base.load, frequency=f), info=info))
    return out


def setup(argv=None) -> C.FigureRun:
    """The figure's curves and its output step (common.run_figures runs them)."""
    p = C.parser(__doc__.splitlines()[0])
    p.add_argument("--frequencies", type=lambda s: tuple(float(v) for v in s.split(",")),
                   default=FREQUENCIES, help="load frequencies [Hz] (default 64,1)")
    p.add_argument("--loss", type=float, default=C.VISCOELASTIC_LOSS,
                   help=f"loss factor of the viscoelastic soils (default {C.VISCOELASTIC_LOSS:g})")
    args = p.parse_args(argv)
    ratios, refine = C.grid_options(args)
    curves = curves_for(args.frequencies, args.loss)

    def write(run):
        titles = {PANEL.get(f, f"{f:g} Hz"): f"({PANEL.get(f, '')}) f = {f:g} Hz"
                  for f in args.frequencies}
        C.finish(args.out, "fig4", curves, titles,
                 "Seed paper fig. 4: permeability, Biot vs viscoelastic (loss factor "
                 f"{args.loss:g}), 0.3 x 0.3 m load (tolerance {C.NUMERICS['tolerance']:g})", run,
                 extra={"viscoelastic_loss_factor": args.loss})
    return C.FigureRun("fig4_permeability", curves, ratios, refine, write=write, tag="fig4 ")


def main(argv=None):
    t0 = time.perf_counter()
    C.run_figures([setup(argv)])
    print(f"fig4_permeability: {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
