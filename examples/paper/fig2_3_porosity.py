"""Seed paper figures 2 and 3: influence of porosity (section 4.1.1).

Normalised u_max of the soil surface against c/v_S for porosity 0.2 and 0.4, K = 1e-9
(figure 2) and K = 1e-7 m^3 s/kg (figure 3), f = 64 Hz (a) and 1 Hz (b); the 18 m Biot layer
of section 4.1 on its stiff half-space, 0.3 m x 0.3 m load.

Porosity changes the bulk density rho = (1 - phi) rho_s + phi rho_f (phi = 0.2: 1652.8 kg/m^3,
v_S = 246.0 m/s; the paper says 247) and the fluid-inertia term a_inf rho_f / phi; m, beta and
a_inf are kept at their section 4.1 values (the paper says nothing else changes). Each curve is
normalised by its own u_max(c = 0) and plotted against c over its own v_S, as the paper does.

Writes fig2.png/.csv/.json and fig3.png/.csv/.json into --out.
"""

from __future__ import annotations

import time

import common as C

PERMEABILITIES = {"fig2": ("seed_4_1_K1e-9", "1e-9"), "fig3": ("seed_4_1_K1e-7", "1e-7")}
FREQUENCIES = (64.0, 1.0)
POROSITIES = (0.2, 0.4)
PANEL = {64.0: "a", 1.0: "b"}


def curves_for(case_name, frequencies, porosities):
    base = C.case(case_name)
    out = []
    for f in frequencies:
        for phi in porosities:
            g = C.with_top_medium(base.ground, porosity=phi)
            ld = C.replace(base.load, frequency=f)
            out.append(C.Curve(label=f"phi = {phi:g} (v_S = {C.shear_speed(g):.1f} m/s)",
                               panel=PANEL.get(f, f"{f:g} Hz"), ground=g, load=ld,
                               info={"porosity": phi, "permeability": C.top_medium(g).permeability,
                                     "rho": round(C.top_medium(g).rho, 2)}))
    return out


def setup(argv=None) -> C.FigureRun:
    """The figures' curves and their output step (common.run_figures runs them)."""
    p = C.parser(__doc__.splitlines()[0])
    p.add_argument("--frequencies", type=lambda s: tuple(float(v) for v in s.split(",")),
                   default=FREQUENCIES, help="load frequencies [Hz] (default 64,1)")
    p.add_argument("--porosities", type=lambda s: tuple(float(v) for v in s.split(",")),
                   default=POROSITIES, help="porosities (default 0.2,0.4)")
    args = p.parse_args(argv)
    ratios, refine = C.grid_options(args)
    figs = {stem: curves_for(name, args.frequencies, args.porosities)
            for stem, (name, _) in PERMEABILITIES.items()}

    def write(run):
        for stem, curves in figs.items():
            k = PERMEABILITIES[stem][1]
            titles = {PANEL.get(f, f"{f:g} Hz"): f"({PANEL.get(f, '')}) f = {f:g} Hz"
                      for f in args.frequencies}
            C.finish(args.out, stem, curves, titles,
                     f"Seed paper fig. {stem[-1]}: porosity, K = {k} m^3 s/kg, 0.3 x 0.3 m load, "
                     f"18 m Biot layer (tolerance {C.NUMERICS['tolerance']:g})", run)
    return C.FigureRun("fig2_3_porosity", [cv for cs in figs.values() for cv in cs], ratios,
                       refine, write=write, tag="fig2/3 ")


def main(argv=None):
    t0 = time.perf_counter()
    C.run_figures([setup(argv)])
    print(f"fig2_3_porosity: {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
