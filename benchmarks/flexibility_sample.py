"""Cost of one G(kr, Omega) sample: this checkout against a pinned commit, on the table's samples.

Records every G call the FlexibilityStore makes while computing the damped table of issue 12
(default case: soil loss 0.03, viscous track; envelope 150 Hz, 60 m/s, spacings to 10 m, one
worker), then replays exactly those calls, in one process and alternately, through
``surface_flexibility`` of this checkout and of the reference commit (its ``poro_model/ground``
extracted with ``git archive`` and imported as the package ``ground_ref``; the ground folder
imports nothing outside itself). Prints CPU seconds per sample for both (best of the
repeats), their ratio, the machine's load, and the relative difference of the two answers
(largest, 99.99 % quantile, largest at |Omega| >= 1 rad/s). The store refines hard at the
real Rayleigh pole of the undamped rock base (kr = 1.07 k_S of the rock, at Omega < 10 rad/s,
where the 18 m layer is thin against the wavelength); there G is ill-conditioned: the old
evaluation itself changes by 1e-9 .. 2e-4 when kr moves by one ulp, the new one by 10-100x
less. Measured (60 Hz table): every difference > 1.4e-9 lies within 1 % of that pole.

Usage: PYTHONPATH=. python benchmarks/flexibility_sample.py [--commit d108270] [--repeat 3]
[--quick] (--quick: a 60 Hz, 30 m/s table). Ends with one JSON line.
"""

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import tarfile
import tempfile
import time
from io import BytesIO
from pathlib import Path

import numpy as np

from poro_model.case import load_case
from poro_model.fmu.build import DEFAULT_CASE
from poro_model.ground import flexibility_store as FS
from poro_model.ground import stiffness
from poro_model.ground.layers import Rigid
from poro_model.receptance import Envelope, ReceptanceTable

REPO = Path(__file__).resolve().parent.parent


def reference_ground_package(commit: str):
    """Import ``poro_model/ground`` of ``commit`` as the package ``ground_ref``."""
    dest = Path(tempfile.gettempdir()) / f"poro-ground-ref-{commit}"
    if not (dest / "ground_ref" / "__init__.py").exists():
        blob = subprocess.run(["git", "-C", str(REPO), "archive", commit, "poro_model/ground"],
                              check=True, capture_output=True).stdout
        with tarfile.open(fileobj=BytesIO(blob)) as tar:
            tar.extractall(dest / "x", filter="data")
        (dest / "x" / "poro_model" / "ground").rename(dest / "ground_ref")
    sys.path.insert(0, str(dest))
    import ground_ref.layers
    import ground_ref.materials
    import ground_ref.stiffness
    return ground_ref


def translate(ground, ref):
    """The same ground built from the reference package's classes."""
    def medium(m):
        cls = getattr(ref.materials, type(m).__name__)
        return cls(**{f.name: getattr(m, f.name) for f in dataclasses.fields(m)})
    base = ref.layers.Rigid() if isinstance(ground.base, Rigid) else medium(ground.base)
    layers = tuple(ref.layers.Layer(medium(lay.medium), lay.thickness) for lay in ground.layers)
    return ref.layers.Ground(layers, base)


def record_table_calls(band, speed):
    """(kr, omega) of every G call of the stores of one table computation."""
    case = load_case(DEFAULT_CASE)
    calls = []
    orig = FS.FlexibilityStore.__init__

    def init(self, *a, **kw):
        orig(self, *a, **kw)
        flex = self.flex

        def recording(ground, kr, omega):
            calls.append((np.array(kr), np.broadcast_to(np.asarray(omega, float), np.shape(kr))))
            return flex(ground, kr, omega)
        self.flex = recording

    FS.FlexibilityStore.__init__ = init
    try:
        ReceptanceTable.compute(case.ground, case.track, Envelope(band, speed, 10.0, ()), workers=1,
                                store=True)
    finally:
        FS.FlexibilityStore.__init__ = orig
    # the store passes Omega broadcast along each panel's kr samples (stride 0): keep that layout
    return case.ground, [(kr, np.broadcast_to(om[..., :1], kr.shape) if om.ndim == 2 else om)
                         for kr, om in calls]


def replay(fun, ground, calls):
    t = time.process_time()
    out = [fun(ground, kr, om) for kr, om in calls]
    return time.process_time() - t, out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--commit", default="d108270")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    band, speed = (60.0, 30.0) if args.quick else (150.0, 60.0)
    ref = reference_ground_package(args.commit)
    ground, calls = record_table_calls(band, speed)
    ground_ref = translate(ground, ref)
    n = sum(kr.size for kr, _ in calls)
    load0 = os.getloadavg()[0]
    best = {"ref": np.inf, "new": np.inf}
    for _ in range(args.repeat):
        t_ref, g_ref = replay(ref.stiffness.surface_flexibility, ground_ref, calls)
        t_new, g_new = replay(stiffness.surface_flexibility, ground, calls)
        best["ref"], best["new"] = min(best["ref"], t_ref), min(best["new"], t_new)
    rel = np.concatenate([(np.abs(a - b) / np.abs(b)).ravel() for a, b in zip(g_new, g_ref)])
    om = np.concatenate([np.broadcast_to(w, k.shape).ravel() for k, w in calls])
    rel = np.where(np.isfinite(rel), rel, 0.0)
    diff, diff1 = float(rel.max()), float(rel[np.abs(om) >= 1.0].max())
    q = float(np.quantile(rel, 0.9999))
    us_ref, us_new = 1e6 * best["ref"] / n, 1e6 * best["new"] / n
    print(f"G samples of the {band:g} Hz, {speed:g} m/s table: {n} in {len(calls)} calls")
    print(f"  {args.commit} surface_flexibility: {us_ref:6.2f} us per sample (CPU, best of {args.repeat})")
    print(f"  this checkout:            {us_new:6.2f} us per sample; ratio new/old {us_new / us_ref:.3f}")
    print(f"  |G_new - G_old| / |G_old| over the samples: max {diff:.2e}, 99.99 % {q:.2e}; "
          f"max at |Omega| >= 1 rad/s {diff1:.2e}")
    print(f"  load average before/after: {load0:.1f} / {os.getloadavg()[0]:.1f} (2 cores)")
    print(json.dumps({"commit": args.commit, "samples": n, "calls": len(calls), "us_per_sample_old": us_ref,
                      "us_per_sample_new": us_new, "ratio": us_new / us_ref, "max_rel_diff": diff,
                      "quantile_9999_rel_diff": q, "max_rel_diff_omega_ge_1": diff1,
                      "load_before": load0, "load_after": os.getloadavg()[0]}))


if __name__ == "__main__":
    main()
