"""Seed paper figure 5: soil response with and without the track (section 4.2.1).

Normalised u_max of the soil surface (along the track centre line y = 0) against c/v_S at
f = 64 Hz, K = 1e-9 and 1e-7 m^3 s/kg: without track the 0.3 m x 1.6 m load acts on the soil;
with the track (Sheng's model, the parameters of Picoux et al. as in the case files) the
load Q0 acts on the rail over |x| < 0.15 m and the ballast spreads it over 2L = 1.6 m.
Each curve is normalised by its own u_max(c = 0).

Writes fig5.png/.csv/.json into --out.
"""

from __future__ import annotations

import time

import common as C

CURVES = (("seed_4_2_no_track_K1e-9", "without track, K = 1e-9"),
          ("seed_4_2_no_track_K1e-7", "without track, K = 1e-7"),
          ("seed_4_2_track_K1e-9", "with track, K = 1e-9"),
          ("seed_4_2_track_K1e-7", "with track, K = 1e-7"))


def curves_for(frequency=64.0):
    out = []
    for name, label in CURVES:
        cs = C.case(name)
        out.append(C.Curve(label=label, panel="a", ground=cs.ground,
                           load=C.replace(cs.load, frequency=frequency), track=cs.track,
                           info={"case": name, "track": cs.track is not None}))
    return out


def setup(argv=None) -> C.FigureRun:
    """The figure's curves and its output step (common.run_figures runs them)."""
    p = C.parser(__doc__.splitlines()[0])
    args = p.parse_args(argv)
    ratios, refine = C.grid_options(args)
    curves = curves_for()

    def write(run):
        C.finish(args.out, "fig5", curves, {"a": "f = 64 Hz"},
                 "Seed paper fig. 5: with / without track, 0.3 x 1.6 m load, 18 m Biot layer "
                 f"(tolerance {C.NUMERICS['tolerance']:g})", run)
    return C.FigureRun("fig5_track", curves, ratios, refine, write=write, tag="fig5 ")


def main(argv=None):
    t0 = time.perf_counter()
    C.run_figures([setup(argv)])
    print(f"fig5_track: {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
