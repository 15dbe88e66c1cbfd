"""Cost of the fixed-step co-simulation of the 100 s tracking scenario (configuration 1, delta 0.5).

Prints the communication step, the number of steps, the wall time, the real-time factor and the
share of the stepping loop's wall time spent inside each FMU's FMI calls (set inputs, doStep, get
outputs) and in the master. By default it runs the first --horizon seconds (default 2 s) and
extrapolates linearly to the full 100 s (the per-step cost does not depend on time here; the
extrapolation is printed as such). --horizon 100 runs it all.

    .venv/bin/python benchmarks/bench_master.py [--horizon 2] [--scenario FILE] [--algorithm NAME]
"""
from __future__ import annotations

from provenance import print_header  # noqa: E402  (benchmarks/ is the script's directory)
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "fmu_src"))

from sasa.cosim.master import run_scenario  # noqa: E402
from sasa.cosim.scenario import load_scenario  # noqa: E402


def _build(build_dir: Path) -> None:
    from sasa.fmi.build import build_fmus

    build_fmus(out_dir=build_dir, quiet=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "paper" / "tracking_cfg1_delta0.5.toml"))
    ap.add_argument("--horizon", type=float, default=2.0, help="simulated seconds actually run (default 2)")
    ap.add_argument("--algorithm", help="override simulation.algorithm")
    ap.add_argument("--step", type=float, help="override the communication step [s]")
    args = ap.parse_args()
    print_header()   # the command, date, machine, load and commit of these figures

    sc = load_scenario(args.scenario, build_missing=_build)
    full = sc.stop - sc.start
    step = args.step or sc.step
    n = round(min(args.horizon, full) / step)
    sc = dataclasses.replace(sc, step=step, stop=sc.start + n * step, n_steps=n,
                             algorithm=args.algorithm or sc.algorithm)
    t0 = time.perf_counter()
    r = run_scenario(sc, progress=False)
    total = time.perf_counter() - t0
    if not r.ok:
        print(f"run failed: {r.error}")
        return 1
    sim = sc.stop - sc.start
    scale = full / sim
    print(f"# {' '.join(sys.argv)}")
    print(f"# {time.strftime('%Y-%m-%d')}, {platform.node()}, {platform.processor() or platform.machine()}, "
          f"Python {platform.python_version()}, {os.cpu_count()} CPUs")
    print(f"scenario            {Path(args.scenario).name} ({sc.algorithm})")
    print(f"communication step  {sc.step:g} s")
    print(f"steps run           {r.steps} (simulated {sim:g} s)")
    print(f"wall time           {r.wall_time:.2f} s stepping, {r.init_time:.2f} s initialisation, "
          f"{total:.2f} s in all (with result assembly)")
    print(f"per step            {1e6 * r.wall_time / r.steps:.1f} us")
    print(f"real-time factor    {sim / r.wall_time:.4g} (simulated s per wall s)")
    if scale != 1:
        print(f"extrapolated to {full:g} s: {round(full / sc.step)} steps, "
              f"{r.wall_time * scale:.0f} s wall ({r.wall_time * scale / 60:.1f} min)")
    print("share of the stepping loop's wall time:")
    for name, t in r.fmu_time.items():
        print(f"  {name:<17} {100 * t / r.wall_time:5.1f} %  ({1e6 * t / r.steps:.1f} us/step)")
    print(f"  {'master':<17} {100 * r.master_time / r.wall_time:5.1f} %  ({1e6 * r.master_time / r.steps:.1f} us/step)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
