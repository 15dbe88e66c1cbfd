"""Wall and CPU time of whole ``sasa run`` commands, two source trees side by side, interleaved.

    python benchmarks/bench_sasa_run.py --other-src /path/to/other/fmu_src [--rounds 5] \\
        [--scenario scenarios/stiff/tracking_cfg1_delta0.5.toml] [-- extra sasa run options]

Each round runs ``python -m sasa.cli run --no-progress --out <tmp> SCENARIO`` once with this
tree's sasa and once with the other tree's (PYTHONPATH=OTHER), alternating which goes first.
CPU is user + system of the command and every process it waited for (its plot worker too).
Prints the machine, the load average before and after, and per tree the min / median / max.
"""
from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def one(env: dict, scenario: str, extra: list[str]) -> tuple[float, float]:
    with tempfile.TemporaryDirectory() as out:
        cmd = [sys.executable, "-m", "sasa.cli", "run", "--no-progress", "--out", out, scenario, *extra]
        r0, t0 = os.times(), time.perf_counter()
        subprocess.run(cmd, cwd=ROOT, env=env, check=True, stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL)
        wall, r1 = time.perf_counter() - t0, os.times()
    return wall, (r1.children_user - r0.children_user) + (r1.children_system - r0.children_system)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--other-src", required=True, help="the fmu_src directory of the other tree")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--scenario", default="scenarios/stiff/tracking_cfg1_delta0.5.toml")
    ap.add_argument("extra", nargs="*", help="further sasa run options (after --)")
    a = ap.parse_args()
    envs = {"this": dict(os.environ), "other": {**os.environ, "PYTHONPATH": a.other_src}}
    print(f"{time.strftime('%Y-%m-%d %H:%M:%S UTC', time.gmtime())}, {platform.node()}, "
          f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}; {a.scenario} {' '.join(a.extra)}")
    got = {k: [] for k in envs}
    for i in range(a.rounds):
        for k in (("this", "other") if i % 2 == 0 else ("other", "this")):
            got[k].append(one(envs[k], a.scenario, a.extra))
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    for k, v in got.items():
        w, c = sorted(x[0] for x in v), sorted(x[1] for x in v)
        print(f"{k:5s}: wall {w[0]:.2f} / {statistics.median(w):.2f} / {w[-1]:.2f} s, "
              f"CPU {c[0]:.2f} / {statistics.median(c):.2f} / {c[-1]:.2f} s (min / median / max of {len(v)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
