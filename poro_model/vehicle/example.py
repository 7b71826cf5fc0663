"""The vehicle example: roughness cases x couplings on a track FMU, an accelerating run on a
variable-speed FMU, summaries, plots, ``summary.json``; the command line of
``python -m poro_model.vehicle`` and ``examples/vehicle/run_vehicle.py``."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path

from .car import FullVehicle, Vehicle
from .coupling import COUPLINGS, simulate
from .plots import write_plots, write_speed_plots, write_two_rail_plots
from .roughness import RailProfiles, RandomRoughness, SineRoughness
from .synthetic import synthetic_track_kernels
from .track_fmu import TrackFMU

__all__ = ["default_roughness_cases", "run_example", "run_accelerating", "ramp_speed", "format_summary",
           "main"]


def default_roughness_cases(seed=1, rails=1) -> dict:
    """One rail: a sinusoid (0.1 mm, 1 m) and the random profile. Two rails: the random common
    profile with an independent left/right difference (``RailProfiles.random``) and, as the
    check, the same common profile on both rails (then left and right forces are equal)."""
    if rails == 2:
        return {"random": RailProfiles.random(seed), "equal": RailProfiles.random(seed, equal=True)}
    return {"sine": SineRoughness(0.1e-3, 1.0), "random": RandomRoughness(seed=seed)}


def _run(fmu_path, unzipdir, name, **kw):
    track = TrackFMU(fmu_path, unzipdir=unzipdir, instance_name=name)
    try:
        return simulate(track, **kw)
    finally:
        track.close()


def _rails(fmu_path):
    from fmpy import read_model_description
    names = {v.name for v in read_model_description(str(fmu_path)).modelVariables}
    return 2 if "wheel_force_left_1" in names else 1


def run_example(fmu_path, out_dir, *, duration=2.0, couplings=("explicit", "implicit"),
                cases=None, contact="hertz", settle=0.2, ramp=0.1, seed=1, plots=True,
                verbose=True) -> dict:
    """Run the vehicle on the FMU for each roughness case and coupling; write plots and
    ``summary.json`` to out_dir. A two-rail FMU runs the full vehicle (default cases: different
    and equal rail profiles; plots ``<case>_*.png`` of both sides). Returns
    {"cases": {case: {coupling: summary}}, "files": [...], "vehicle": {...}}."""
    from fmpy import extract
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rails = _rails(fmu_path)
    cases = cases or default_roughness_cases(seed, rails)
    unzipdir = extract(str(fmu_path))
    report = {"fmu": str(fmu_path), "rails": rails, "cases": {}, "files": []}
    results = []
    try:
        for name, rough in cases.items():
            results = []
            for coupling in couplings:
                r = _run(fmu_path, unzipdir, f"{name}_{coupling}", coupling=coupling, duration=duration,
                         roughness=rough, contact=contact, settle=settle, ramp=ramp)
                results.append(r)
                report["cases"].setdefault(name, {})[coupling] = r.summary
                if verbose:
                    print(format_summary(r.summary, f"{name} / {coupling}"), file=sys.stderr, flush=True)
            if plots:
                write = write_plots if rails == 1 else write_two_rail_plots
                report["files"] += [str(p) for p in write(results, out_dir, prefix=f"{name}_")]
        if results:
            model = Vehicle if rails == 1 else FullVehicle
            report["vehicle"] = model(results[0].wheel_positions).describe()
    finally:
        import shutil
        shutil.rmtree(unzipdir, ignore_errors=True)
    (out_dir / "summary.json").write_text(json.dumps(report, indent=2))
    report["files"].append(str(out_dir / "summary.json"))
    return report


def ramp_speed(v_start, v_end, t_start, t_end) -> Callable[[float], float]:
    """c(t) [m/s]: v_start until t_start, linear to v_end at t_end (constant acceleration), then v_end."""
    def c(t):
        u = min(max((t - t_start) / (t_end - t_start), 0.0), 1.0)
        return v_start + (v_end - v_start) * u
    return c


def run_accelerating(fmu_path, out_dir, *, v_start=20.0, v_end=70.0, duration=4.0, roughness=None,
                     coupling="implicit", contact="hertz", settle=0.2, ramp=0.1, seed=1, plots=True,
                     verbose=True) -> dict:
    """The vehicle accelerating from ``v_start`` to ``v_end`` [m/s] at a constant rate over the
    coupled phase (after ``settle`` s at v_start) on a variable-speed FMU (one rail: the half
    vehicle; two rails: the whole vehicle, the FMU's 2 nw x 2 nw compliance); the wheels are at
    wheel_position + train_position(t), the roughness (default: the random profile; two rails:
    ``RailProfiles.random``, common + left/right difference) is read at those true positions.
    Plots against speed (of the rail, the contact forces - two rails: left and right - and the
    soil), ``accelerating.json``.
    Returns {"summary": ..., "files": [...], "result": SimResult}."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    track = TrackFMU(fmu_path, instance_name="accelerating")
    try:
        if not track.variable_speed:
            raise ValueError(f"{fmu_path}: the accelerating run needs a variable-speed FMU "
                             "(build-fmu --speed-range MIN:MAX)")
        if roughness is None:
            roughness = RandomRoughness(seed=seed) if track.rails == 1 else RailProfiles.random(seed)
        r = simulate(track, coupling=coupling, duration=duration, roughness=roughness, contact=contact,
                     settle=settle, ramp=ramp, speed=ramp_speed(v_start, v_end, settle, duration))
    finally:
        track.close()
    report = {"fmu": str(fmu_path), "summary": r.summary, "files": []}
    if verbose:
        print(format_summary(r.summary, f"accelerating {v_start:g} -> {v_end:g} m/s / {coupling}"),
              file=sys.stderr, flush=True)
    if plots:
        report["files"] += [str(p) for p in write_speed_plots(r, out_dir)]
    (out_dir / "accelerating.json").write_text(json.dumps(report, indent=2))
    report["files"].append(str(out_dir / "accelerating.json"))
    report["result"] = r
    return report


def format_summary(s, title="") -> str:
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
        f"{s['max_soil_displacement_m'] * 1e6:.3f} um"
        + (f"   static rail {max(s['static_rail_displacement_m']) * 1e3:.4f} mm"
           if s.get("static_rail_displacement_m") else ""),
    ]
    if "max_left_right_force_difference_N" in s:
        lines.append(f"  left - right       max |F_L - F_R| {s['max_left_right_force_difference_N'] / 1e3:.3f} kN"
                     f"   max |w_L - w_R| {s['max_rail_left_right_difference_m'] * 1e6:.3f} um")
    if "speed_range_m_per_s" in s:
        lo, hi = s["speed_range_m_per_s"]
        lines.append(f"  speed {lo:g} -> {hi:g} m/s over {s['distance_m']:.1f} m; |train_position - "
                     f"integrated speed| <= {s.get('max_train_position_error_m', float('nan')):.2g} m")
    lines.append(f"  {s['steps']} steps ({s['coupled_steps']} coupled)   wall {s['wall_time_s']:.2f} s   "
                 f"{s['us_per_step']:.1f} us/step")
    return "\n".join(line for line in lines if line)


def _parser():
    p = argparse.ArgumentParser(description="Four-axle vehicle on the track-ground FMU "
                                "(Hertzian contact, rail roughness; explicit/implicit coupling). "
                                "A single-rail FMU runs half the vehicle, a two-rail FMU the whole "
                                "vehicle (left and right wheels).")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("fmu", nargs="?", help="track FMU (.fmu) with 4 wheels (on each rail)")
    src.add_argument("--synthetic", action="store_true",
                     help="build and use an FMU of a synthetic track (no soil physics)")
    p.add_argument("--rails", type=int, choices=(1, 2), default=1,
                   help="--synthetic: a single-rail (half vehicle) or two-rail (full vehicle) track")
    p.add_argument("--out", default="vehicle-output", help="output folder (default %(default)s)")
    p.add_argument("--duration", type=float, default=2.0, help="simulated time [s]")
    p.add_argument("--couplings", default="explicit,implicit",
                   help="comma-separated: explicit, implicit, iterated (default %(default)s)")
    p.add_argument("--contact", choices=("hertz", "linear"), default="hertz")
    p.add_argument("--settle", type=float, default=0.2, help="static-load phase [s]")
    p.add_argument("--seed", type=int, default=1, help="seed of the random roughness")
    p.add_argument("--accelerate", metavar="V0:V1", default=None,
                   help="variable-speed FMU: one run accelerating from V0 to V1 [m/s] over the coupled "
                        "phase (implicit coupling) instead of the roughness cases")
    return p


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    couplings = tuple(c.strip() for c in args.couplings.split(",") if c.strip())
    bad = [c for c in couplings if c not in COUPLINGS]
    if bad:
        raise SystemExit(f"unknown coupling(s) {bad}; choose from {COUPLINGS}")
    fmu = args.fmu
    if args.synthetic:
        from ..fmu.build import build_fmu
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        synthetic_track_kernels(out / "synthetic_kernels.npz", rails=args.rails)
        fmu = build_fmu(out / "synthetic_kernels.npz", out / "synthetic_track.fmu", model_name="SynthTrack")
    if args.accelerate:
        try:
            v0, v1 = (float(v) for v in args.accelerate.split(":"))
        except ValueError:
            raise SystemExit(f"--accelerate {args.accelerate!r}: expected V0:V1 in m/s") from None
        report = run_accelerating(fmu, args.out, v_start=v0, v_end=v1, duration=args.duration,
                                  contact=args.contact, settle=args.settle, seed=args.seed)
        report.pop("result")
    else:
        report = run_example(fmu, args.out, duration=args.duration, couplings=couplings,
                             contact=args.contact, settle=args.settle, seed=args.seed)
    print(json.dumps(report, indent=2))
    return 0
