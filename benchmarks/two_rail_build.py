"""The demo's two-rail FMU build (table + kernels), this checkout against another one in the
same run.

    python benchmarks/two_rail_build.py --old /path/to/an/earlier/checkout

Each build runs in a fresh interpreter that imports poro_model from that checkout, one after the
other (never side by side), and the script prints the wall and CPU times, their ratio, and
the largest difference of the kernel files' rail rows relative to their maximum. Report the
machine's load with the numbers (``uptime``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]

_RUN = r"""
import json, os, resource, sys, time
sys.path.insert(0, sys.argv[2])
# an editable install's finder sits on sys.meta_path ahead of sys.path: drop it for this run
sys.meta_path = [f for f in sys.meta_path if "__editable__" not in getattr(f, "__module__", "")]
from poro_model import demo
t0 = time.perf_counter()
fmu, _, _ = demo.ensure_fmu(sys.argv[1], which="two_rail", rebuild=True)
wall = time.perf_counter() - t0
ru = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
cpu = sum(r.ru_utime + r.ru_stime for r in ru)
print(json.dumps({"wall": wall, "cpu": cpu, "fmu": str(fmu), "module": demo.__file__}))
"""


def build(checkout: Path, out: Path) -> dict:
    res = subprocess.run([sys.executable, "-c", _RUN, str(out), str(checkout)], capture_output=True,
                         text=True, check=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def rail_rows(fmu: str):
    import zipfile

    import numpy as np
    sys.path.insert(0, str(HERE / "poro_model" / "fmu" / "runtime"))
    from kernels import load_kernels  # the runtime's own reader (numpy only)
    with zipfile.ZipFile(fmu) as z, tempfile.TemporaryDirectory() as tmp:
        name = next(n for n in z.namelist() if n.endswith("kernels.bin"))
        z.extract(name, tmp)
        k = load_kernels(str(Path(tmp) / name))
    return np.asarray(k.rail, float)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--old", type=Path, required=True, help="an earlier checkout of poro-model")
    a = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        new = build(HERE, Path(tmp) / "new")
        old = build(a.old.resolve(), Path(tmp) / "old")
        try:
            r_new, r_old = rail_rows(new["fmu"]), rail_rows(old["fmu"])
            diff = float(abs(r_new - r_old).max() / abs(r_old).max())
        except Exception as exc:   # a reader change between the checkouts: say so, keep the times
            diff = f"not compared ({exc})"
    print(f"old ({old['module']}): wall {old['wall']:.1f} s, cpu {old['cpu']:.1f} s")
    print(f"new ({new['module']}): wall {new['wall']:.1f} s, cpu {new['cpu']:.1f} s")
    print(f"ratio new/old: wall {new['wall'] / old['wall']:.2f}, cpu {new['cpu'] / old['cpu']:.2f}")
    print(f"rail kernels, max |new - old| / max |old|: {diff}")
    print(f"load average: {os.getloadavg()}")
    print(json.dumps({"old": old, "new": new, "wall_ratio": new["wall"] / old["wall"],
                      "cpu_ratio": new["cpu"] / old["cpu"], "rail_difference": diff,
                      "load": os.getloadavg()}))


if __name__ == "__main__":
    main()
