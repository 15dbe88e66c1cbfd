"""Stiff-loop benchmark: wall time and max |theta - theta_ref| of
(a) the fixed-step Gauss-Seidel master at the largest stable step (sasa.stability, rounded down to a
    divisor of the horizon), (b) the implicit master (sasa.cosim.implicit: voltage ramps) at fixed
    steps, (b') the implicit master with adaptive substeps at a macro step, (c) the monolithic
    continuous-controller reference (sasa.simulate, Radau rtol 1e-10), side by side.

    .venv/bin/python benchmarks/bench_stiff.py [--scenario tracking_cfg1_delta0.5] [--horizon 100]
        [--implicit-steps 2e-3] [--adaptive-steps 1e-2] [--fmus build] [--skip-fixed]
    .venv/bin/python benchmarks/bench_stiff.py --all [--adaptive-steps 1e-2]   # every paper scenario

The errors are against (c) on the 0.01 s output grid. The default horizon is the scenario's own
(100 s for tracking: (a) alone is then millions of exchanges). Wall times are the stepping loops
(FMU instantiation and initialisation excluded; a few tenths of a second).
"""
from __future__ import annotations

from provenance import print_header  # noqa: E402  (benchmarks/ is the script's directory)
import argparse
import dataclasses
import math
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def run(base, step, horizon, algorithm, options=None):
    from sasa.cosim.master import Cosimulation

    n = round(horizon / step)
    sc = dataclasses.replace(base, step=horizon / n, stop=base.start + horizon, n_steps=n,
                             record_every=max(1, round(0.01 / step)), algorithm=algorithm,
                             options=dict(options or {}))
    cs = Cosimulation(sc, progress=False)
    r = cs.run()
    return r, getattr(cs, "implicit_stats", None)


def main(argv=None) -> int:
    from sasa.cosim.scenario import load_scenario
    from sasa.study.stability_cli import setup_from_scenario
    from sasa.stability import SasaStability

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="tracking_cfg1_delta0.5")
    ap.add_argument("--horizon", type=float)
    ap.add_argument("--implicit-steps", default="2e-3")
    ap.add_argument("--adaptive-steps", default="1e-2")
    ap.add_argument("--fmus", default=str(ROOT / "build"))
    ap.add_argument("--skip-fixed", action="store_true")
    ap.add_argument("--all", action="store_true", help="every paper scenario: (b') and (c) only")
    a = ap.parse_args(argv)
    print_header()   # the command, date, machine, load and commit of these figures
    if a.all:
        return run_all(a)
    path = ROOT / "scenarios" / "paper" / f"{a.scenario}.toml"
    base = load_scenario(path, build_dir=Path(a.fmus))
    horizon = a.horizon or (base.stop - base.start)
    s = setup_from_scenario(path, build_dir=Path(a.fmus))
    T_max = SasaStability(params=s["params"], gains=s["gains"], drive=s["drive"]).largest_stable_period("gauss-seidel")
    n = math.ceil(horizon / (0.98 * T_max))
    print(f"# {a.scenario}, horizon {horizon:g} s; Gauss-Seidel T_max = {T_max:.4g} s (sasa.stability)", flush=True)
    results = []
    if not a.skip_fixed:
        r, _ = run(base, horizon / n, horizon, "gauss-seidel")
        results.append((f"(a) gauss-seidel, step {horizon / n:.3g} s", r, None))
        print(f"  (a) done: {r.status}, wall {r.wall_time:.1f} s", flush=True)
    for h in _steps(a.implicit_steps):
        r, st = run(base, h, horizon, "implicit")
        results.append((f"(b) implicit, step {h:g} s", r, st))
        print(f"  (b) h={h:g} done: {r.status}, wall {r.wall_time:.1f} s, {st}", flush=True)
    for h in _steps(a.adaptive_steps):
        r, st = run(base, h, horizon, "implicit", {"adaptive": True})
        results.append((f"(b') implicit adaptive, macro step {h:g} s", r, st))
        print(f"  (b') h={h:g} done: {r.status}, wall {r.wall_time:.1f} s, {st}", flush=True)
    ref, wall_ref = reference(base, horizon)
    print()
    print("| run | status | exchanges | wall [s] | max abs theta - theta_ref [rad] |")
    print("|---|---|---|---|---|")
    for label, r, st in results:
        passes = f" ({st['substeps']} substeps, {st['passes']} passes)" if st else ""
        print(f"| {label} | {r.status} | {r.steps}{passes} | {r.wall_time:.1f} | {deviation(r, ref):.2e} |")
    print(f"| (c) monolithic reference (Radau, rtol 1e-10) | completed | - | {wall_ref:.1f} | 0 |")
    return 0


def _steps(text: str) -> list[float]:
    return [float(x) for x in text.split(",") if x.strip()]


def reference(base, horizon):
    from sasa.study.reference import monolithic_reference
    t0 = time.perf_counter()
    ref = monolithic_reference(base, np.round(np.arange(round(horizon / 0.01) + 1) * 0.01, 12))
    return ref, time.perf_counter() - t0


def deviation(r, ref) -> float:
    t = r.column("time")
    return float(np.abs(r.column("plant.theta") - np.interp(t, ref.t, ref.theta)).max())


def run_all(a) -> int:
    """Every scenarios/paper file over its whole horizon: adaptive implicit vs the reference."""
    from sasa.cosim.scenario import load_scenario
    print("| scenario | horizon [s] | macro step [s] | substeps | passes | wall [s] | reference wall [s] "
          "| max abs theta - theta_ref [rad] |")
    print("|---|---|---|---|---|---|---|---|")
    worst = 0.0
    for path in sorted((ROOT / "scenarios" / "paper").glob("*.toml")):
        base = load_scenario(path, build_dir=Path(a.fmus))
        horizon = a.horizon or (base.stop - base.start)
        ref, wall_ref = reference(base, horizon)
        for h in _steps(a.adaptive_steps):
            r, st = run(base, h, horizon, "implicit", {"adaptive": True})
            d = deviation(r, ref) if r.ok else float("nan")
            worst = max(worst, d)
            print(f"| {path.stem} | {horizon:g} | {h:g} | {st['substeps']} | {st['passes']} | "
                  f"{r.wall_time:.1f} | {wall_ref:.1f} | {d:.2e} |", flush=True)
    print(f"\nworst max |theta - theta_ref|: {worst:.2e} rad")
    return 0


if __name__ == "__main__":
    sys.exit(main())
