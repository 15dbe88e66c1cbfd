"""Stiff-loop benchmark (issue 5): wall time and max |theta - theta_ref| of
(a) the fixed-step Gauss-Seidel master at the largest stable step (sasa.stability, rounded down to a
    divisor of the horizon), (b) the implicit master (sasa.cosim.implicit) at one or more steps,
(c) the monolithic continuous-controller reference (sasa.simulate, Radau rtol 1e-10), side by side.

    .venv/bin/python benchmarks/bench_stiff.py [--scenario tracking_cfg1_delta0.5] [--horizon 100]
        [--implicit-steps 1e-3,5e-4] [--theta 0.5] [--fmus build] [--skip-fixed]

The errors are against (c) on the 0.01 s output grid. The default horizon is the scenario's own
(100 s for tracking: (a) alone is then millions of exchanges).
"""
from __future__ import annotations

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
    from sasa.cosim.stability_cli import setup_from_scenario
    from sasa.stability import SasaStability

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="tracking_cfg1_delta0.5")
    ap.add_argument("--horizon", type=float)
    ap.add_argument("--implicit-steps", default="1e-3")
    ap.add_argument("--theta", type=float, default=0.5)
    ap.add_argument("--fmus", default=str(ROOT / "build"))
    ap.add_argument("--skip-fixed", action="store_true")
    a = ap.parse_args(argv)
    path = ROOT / "scenarios" / "paper" / f"{a.scenario}.toml"
    base = load_scenario(path, build_dir=Path(a.fmus))
    horizon = a.horizon or (base.stop - base.start)
    s = setup_from_scenario(path)
    T_max = SasaStability(params=s["params"], gains=s["gains"], drive=s["drive"]).largest_stable_period("gauss-seidel")
    n = math.ceil(horizon / (0.98 * T_max))
    rows = []
    print(f"# {a.scenario}, horizon {horizon:g} s; Gauss-Seidel T_max = {T_max:.4g} s (sasa.stability)", flush=True)
    t_grid = None
    results = []
    if not a.skip_fixed:
        r, _ = run(base, horizon / n, horizon, "gauss-seidel")
        results.append((f"(a) gauss-seidel, step {horizon / n:.3g} s", r, None))
        print(f"  (a) done: {r.status}, wall {r.wall_time:.1f} s", flush=True)
    for h in (float(x) for x in a.implicit_steps.split(",")):
        r, st = run(base, h, horizon, "implicit", {"theta": a.theta})
        results.append((f"(b) implicit theta={a.theta:g}, step {h:g} s", r, st))
        print(f"  (b) h={h:g} done: {r.status}, wall {r.wall_time:.1f} s, {st}", flush=True)
    t_grid = np.round(np.arange(round(horizon / 0.01) + 1) * 0.01, 12)
    t0 = time.perf_counter()
    from sasa.cosim.reference import monolithic_reference

    ref = monolithic_reference(base, t_grid)
    wall_ref = time.perf_counter() - t0
    print()
    print("| run | status | exchanges | wall [s] | max abs theta - theta_ref [rad] |")
    print("|---|---|---|---|---|")
    for label, r, st in results:
        t = r.column("time")
        th = r.column("plant.theta")
        dev = np.abs(th - np.interp(t, ref.t, ref.theta))
        passes = f" ({st['passes']} passes)" if st else ""
        print(f"| {label} | {r.status} | {r.steps}{passes} | {r.wall_time:.1f} | {dev.max():.2e} |")
    print(f"| (c) monolithic reference (Radau, rtol 1e-10) | completed | - | {wall_ref:.1f} | 0 |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
