"""The finite-element plant, native against pythonfmu, over whole runs: max |d theta| and
max |d tip_deflection| of every scenario with ``discretisation = 1`` that the native FMUs serve.

* the testbed slew and tracking with the FE plant (scenarios/testbed/slew_fem.toml,
  tracking_fem.toml: markers at 100 Hz, Galerkin-4 controller), closed loop, 20 s;
* the open-loop set (scenarios/openloop/: voltage steps and sines on the free bus and on the
  clamped cantilever), open loop, 4 s or longer.

Run: .venv/bin/python benchmarks/agreement_native_fem.py [--build build] [--native build/native]
(FMUs built by `sasa build`).
"""
from __future__ import annotations

from provenance import print_header  # noqa: E402  (benchmarks/ is the script's directory)
import argparse
import os
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from sasa.cosim.master import run_scenario  # noqa: E402
from sasa.cosim.scenario import load_scenario  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
COLUMNS = ("plant.theta", "plant.tip_deflection")


def compare(path: Path, kinds: dict[str, Path]) -> None:
    runs, walls = {}, {}
    for k, d in kinds.items():
        sc = load_scenario(path, build_dir=d)
        t0 = time.perf_counter()
        r = run_scenario(sc, progress=False)
        walls[k] = time.perf_counter() - t0
        if not r.ok:
            raise SystemExit(f"{path.name} ({d}): {r.error}")
        runs[k] = r
    a, b = runs["pythonfmu"], runs["native"]
    t = a.column("time")
    parts = []
    for c in COLUMNS:
        d = np.abs(a.column(c) - b.column(c))
        one = d[t <= 1.0 + 1e-12].max()
        parts.append(f"{c.split('.')[1]} {d.max():.2e} (first 1 s {one:.2e}; max |.| "
                     f"{np.abs(a.column(c)).max():.2e})")
    print(f"{path.parent.name}/{path.name} ({t[-1]:g} s; pythonfmu {walls['pythonfmu']:.2f} s, "
          f"native {walls['native']:.2f} s): " + "; ".join(parts), flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--build", type=Path, default=ROOT / "build")
    ap.add_argument("--native", type=Path, default=ROOT / "build" / "native")
    a = ap.parse_args()
    print_header()   # the command, date, machine, load and commit of these figures
    kinds = {"pythonfmu": a.build, "native": a.native}
    for name in ("slew_fem", "tracking_fem"):
        compare(ROOT / "scenarios" / "testbed" / f"{name}.toml", kinds)
    for path in sorted((ROOT / "scenarios" / "openloop").glob("*.toml")):
        compare(path, kinds)


if __name__ == "__main__":
    main()
