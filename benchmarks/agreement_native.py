"""Native against pythonfmu FMUs over whole runs: max |theta_native - theta_pythonfmu|.

* the paper slew, Gauss-Seidel at 5e-5 s (scenarios/paper/slewing_cfg1_delta0.5.toml, 10 s);
* the stiff tracking run on the implicit master (scenarios/stiff/tracking_cfg1_delta0.5.toml,
  first --stop seconds) at its own Newton tolerance (1e-10 V) and at others (--tol ...; the
  master's default is 1e-6 V).

Run: .venv/bin/python benchmarks/agreement_native.py [--build build] [--native build/native]
     [--stop 10] [--tol 1e-6 1e-12] (FMUs built by `sasa build`).
"""
from __future__ import annotations

from provenance import print_header  # noqa: E402  (benchmarks/ is the script's directory)
import argparse
import os
import platform
import time
import tomllib
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from sasa.cosim.master import run_scenario  # noqa: E402
from sasa.cosim.scenario import load_scenario_doc  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _theta(doc: dict, path: Path, build: Path) -> tuple[np.ndarray, float]:
    sc = load_scenario_doc(doc, path, build_dir=build)
    t0 = time.perf_counter()
    r = run_scenario(sc, progress=False)
    if not r.ok:
        raise SystemExit(f"{path.name} ({build}): {r.error}")
    return r.column("plant.theta"), time.perf_counter() - t0


def compare(label: str, doc: dict, path: Path, kinds: dict[str, Path]) -> None:
    th = {}
    for k, d in kinds.items():
        th[k], wall = _theta(doc, path, d)
        print(f"  {label}, {k}: {wall:.2f} s wall", flush=True)
    diff = np.abs(th["pythonfmu"] - th["native"])
    print(f"{label}: max |d theta| = {diff.max():.3e} rad (row {diff.argmax()} of {len(diff)})",
          flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--build", type=Path, default=ROOT / "build")
    ap.add_argument("--native", type=Path, default=ROOT / "build" / "native")
    ap.add_argument("--stop", type=float, default=10.0, help="implicit run horizon [s]")
    ap.add_argument("--tol", type=float, nargs="*", default=[1e-6, 1e-12])
    a = ap.parse_args()
    print_header()   # the command, date, machine, load and commit of these figures
    kinds = {"pythonfmu": a.build, "native": a.native}
    print(f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load {os.getloadavg()[0]:.2f}")
    slew = ROOT / "scenarios" / "paper" / "slewing_cfg1_delta0.5.toml"
    compare("Gauss-Seidel paper slew, 10 s", tomllib.loads(slew.read_text()), slew, kinds)
    stiff = ROOT / "scenarios" / "stiff" / "tracking_cfg1_delta0.5.toml"
    doc = tomllib.loads(stiff.read_text())
    doc["simulation"]["stop"] = a.stop
    base = dict(doc["simulation"].get("options", {}))
    for tol in [None] + list(a.tol):
        opts = dict(base) if tol is None else {**base, "tol": tol, "max_iter": 30}
        doc["simulation"]["options"] = opts
        tol_text = opts.get("tol", "the master default 1e-6")
        compare(f"implicit tracking, {a.stop:g} s, tol {tol_text} V", doc,
                stiff, kinds)


if __name__ == "__main__":
    main()
