"""Before/after numbers of the line path's kx planner and convergence check at five points.

Points (u_max = max |u| on the line's default 801 samples, m/N):

* K7a, K7b: seed 4.1 Biot K = 1e-7, 64 Hz, c = 1.075 and 1.087 v_S (v_S = 259.1 m/s), tol 1e-3
* V1: seed 4.1 viscoelastic 1 with loss factor 1e-3 (examples/paper/common.py
  VISCOELASTIC_LOSS), 64 Hz, c = 0.96 v_S (v_S = 234.7 m/s), tol 1e-3 (the figures' numerics)
* K9a, K9b: seed 4.1 K = 1e-9, 64 Hz, c = 0.8 and 0.9 v_S, tol 1e-4 (benchmarks/sweep.py)

Each point: ``transforms.line_response`` with the default check (G evaluations, CPU s of this
process, u_max, info['check'], 'tolerance_used', 'error_estimate'). ``--reference``: also a
tight independent solve (tolerance 1e-5, window 1.5 x, 1201 points, no check) evaluated at
the same 801 points; stored in/read from ``--ref-file`` (JSON) so that it is computed once,
with the engine before the change (independent of the new planner).

Usage: python benchmarks/line_singularities.py [--points K7a,V1] [--reference] [--ref-file F]
Prints one JSON line per point. The stored reference (benchmarks/data/
line_singularities_reference.json) was made with the engine before the singular points
(commit a8c36ac); the before/after table is in examples/paper/README.md (accuracy).
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from poro_model import transforms as T  # noqa: E402
from poro_model.case import load_case  # noqa: E402

CASES = HERE.parent / "examples" / "cases"


def cpu_seconds() -> float:
    s = resource.getrusage(resource.RUSAGE_SELF)
    return s.ru_utime + s.ru_stime


def _with_loss(case, eta):
    top = case.ground.layers[0]
    return replace(case.ground, layers=(replace(top, medium=replace(top.medium, loss_factor=eta)),)
                   + tuple(case.ground.layers[1:]))


def points():
    """name -> (ground, load, tolerance)."""
    k7 = load_case(CASES / "seed_4_1_K1e-7.toml")
    k9 = load_case(CASES / "seed_4_1_K1e-9.toml")
    v1 = load_case(CASES / "seed_4_1_viscoelastic1.toml")
    vs_b = float(k7.ground.layers[0].medium.shear_speed)
    vs_v = float(v1.ground.layers[0].medium.shear_speed)
    ld = lambda c, s: replace(c.load, frequency=64.0, speed=s)  # noqa: E731
    return {
        "K7a": (k7.ground, ld(k7, 1.075 * vs_b), 1e-3),
        "K7b": (k7.ground, ld(k7, 1.087 * vs_b), 1e-3),
        "V1": (_with_loss(v1, 1e-3), ld(v1, 0.96 * vs_v), 1e-3),
        "K9a": (k9.ground, ld(k9, 0.8 * vs_b), 1e-4),
        "K9b": (k9.ground, ld(k9, 0.9 * vs_b), 1e-4),
    }


def run(name, ground, load, tol):
    t0, c0 = time.time(), cpu_seconds()
    r = T.line_response(ground, load, tolerance=tol)
    out = {"point": name, "speed": load.speed, "tolerance": tol,
           "evaluations": r.info["evaluations"], "cpu_s": round(cpu_seconds() - c0, 2),
           "wall_s": round(time.time() - t0, 2), "u_max": float(np.max(np.abs(r.u))),
           "check": r.info.get("check"), "tolerance_used": r.info.get("tolerance_used"),
           "error_estimate": r.info.get("error_estimate"),
           "kmax_used": r.info.get("kmax_used", r.info.get("kmax_x")),
           "check_reason": r.info.get("check_reason"), "tail_decay": r.info.get("kx_tail_decay"),
           "singular_reach": r.info.get("kx_singular_reach"), "kmax_x": r.info.get("kmax_x"),
           "singularities": r.info.get("kx_singularities"),
           "plan_evaluations": r.info.get("plan_evaluations")}
    return r, out


def reference(ground, load, x, window):
    w = 1.5 * window
    t0, c0 = time.time(), cpu_seconds()
    ref = T.line_response(ground, load, x=np.linspace(-w, w, 1201), tolerance=1e-5, window=w,
                          check=False)
    u = ref.evaluate(x)[0]
    return {"u_max": float(np.max(np.abs(u))), "evaluations": ref.info["evaluations"],
            "cpu_s": round(cpu_seconds() - c0, 2), "wall_s": round(time.time() - t0, 2)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", default="K7a,K7b,V1,K9a,K9b")
    ap.add_argument("--reference", action="store_true")
    ap.add_argument("--ref-file", default=str(HERE / "data" / "line_singularities_reference.json"))
    args = ap.parse_args(argv)
    pts = points()
    refpath = Path(args.ref_file)
    refs = json.loads(refpath.read_text()) if refpath.exists() else {}
    for name in args.points.split(","):
        ground, load, tol = pts[name]
        r, out = run(name, ground, load, tol)
        if args.reference and name not in refs:
            refs[name] = reference(ground, load, r.x, r.info["window"])
            refpath.write_text(json.dumps(refs, indent=1))
        if name in refs:
            out["u_ref"] = refs[name]["u_max"]
            out["error_vs_ref"] = out["u_max"] / refs[name]["u_max"] - 1.0
        print(json.dumps(out), flush=True)


if __name__ == "__main__":
    main()
