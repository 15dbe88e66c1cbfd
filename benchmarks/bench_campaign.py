"""Campaign throughput and worker memory.

    python benchmarks/bench_campaign.py [--fmus DIR [DIR ...]] [--runs 200] [--memory-runs 1000]

Several --fmus directories (e.g. ``--fmus build build/native``: the pythonfmu and the native FMUs)
are measured one after the other in one run, section 1 for each, with the ratio of runs per
minute to the first directory's.

1. Runs per minute of a 200-run Monte Carlo (plant J_theta, d31 uniform +-20 %) on a LocalCluster
   with 1 and with 2 worker processes. Each run is the 100 Hz experiment-rate slew
   (scenarios/experiment/slewing_cfg1_delta0.5.toml: plant, controller, reference) cut to 1 s
   (100 communication steps); the cluster's start-up is included in the wall time. "steady" is
   the rate between the first and the last row written (cluster start-up and first runs left out).
2. Resident memory of each worker over a 1000-run campaign of very short runs (the same slew cut
   to 0.2 s, 20 steps, so that the run count, not the run length, is what grows): the RSS each
   worker reports after each of its runs (runs.csv ``rss_mb``), its first and last 10 % and its
   peak. Flat means instances are reused, not re-created or leaked.
"""
from __future__ import annotations

from provenance import print_header  # noqa: E402  (benchmarks/ is the script's directory)
import argparse
import os
import re
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

ROOT = Path(__file__).resolve().parents[1]
BASE = ROOT / "scenarios" / "experiment" / "slewing_cfg1_delta0.5.toml"

CAMPAIGN = """\
scenario = "base.toml"
samples = {samples}
seed = 1
[parameters."plant.J_theta"]
distribution = "uniform"
low = -0.2
high = 0.2
relative = true
[parameters."plant.d31"]
distribution = "uniform"
low = -0.2
high = 0.2
relative = true
[criteria]
peak_abs_voltage = {{ max = 200.0 }}
"""


def write_campaign(d: Path, fmus: Path, stop: float, samples: int) -> Path:
    text = BASE.read_text()
    text = re.sub(r"(?m)^stop = .*$", f"stop = {stop}", text)
    text = re.sub(r'fmu = "(Sasa\w+)"', lambda m: f'fmu = "{fmus / (m.group(1) + ".fmu")}"', text)
    d.mkdir(parents=True, exist_ok=True)
    (d / "base.toml").write_text(text)
    p = d / "campaign.toml"
    p.write_text(CAMPAIGN.format(samples=samples))
    return p


def main() -> int:
    from sasa.campaign import load_campaign, run_campaign

    ap = argparse.ArgumentParser()
    ap.add_argument("--fmus", nargs="*", help="directories with the three FMUs (default: built afresh into a "
                    "temporary directory, so that nothing rebuilds them mid-benchmark)")
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--memory-runs", type=int, default=1000)
    a = ap.parse_args()
    print_header()   # the command, date, machine, load and commit of these figures
    dirs = [Path(d).resolve() for d in a.fmus] if a.fmus else [Path(tempfile.mkdtemp(prefix="sasa-bench-fmus-"))]
    for fmus in dirs:
        if not (fmus / "SasaPlant.fmu").is_file():
            from sasa.fmi.build import build_fmus

            build_fmus(fmus, quiet=True)
    import platform

    print(f"# {' '.join([Path(sys.argv[0]).name] + sys.argv[1:])}  ({os.cpu_count()} CPUs, "
          f"Python {sys.version.split()[0]}, {platform.node()}, {time.strftime('%Y-%m-%d %H:%M')}, "
          f"load average {' '.join(f'{v:.2f}' for v in os.getloadavg())})")
    tmp = Path(tempfile.mkdtemp(prefix="sasa-bench-campaign-"))

    print(f"\n{a.runs}-run campaign, 100 Hz slew of 1 s (100 steps) per run, LocalCluster start included")
    print(f"{'FMUs':>28s} {'workers':>8s} {'wall [s]':>9s} {'runs/min':>9s} {'ratio':>6s} {'steady':>9s} "
          f"{'mean run [s]':>13s} {'first run [s]':>14s}")
    base: dict[int, float] = {}
    for fmus in dirs:
        for n in (1, 2):
            c = load_campaign(write_campaign(tmp / f"{fmus.name}-tp{n}", fmus, 1.0, a.runs))
            stamps: list[float] = []
            t0 = time.perf_counter()
            o = run_campaign(c, tmp / f"{fmus.name}-tp{n}" / "out", workers=n, plots=False, quiet=True,
                             progress=False, on_row=lambda row: stamps.append(time.perf_counter()))
            wall = time.perf_counter() - t0
            assert o.summary["completed"] == a.runs, o.summary
            w = [r["wall_time"] for r in o.rows]
            first = max(r["wall_time"] for r in o.rows if r["instantiations"])
            rate = 60 * a.runs / wall
            base.setdefault(n, rate)
            steady = 60 * (len(stamps) - 1) / (stamps[-1] - stamps[0]) if len(stamps) > 1 else float("nan")
            label = str(fmus.relative_to(ROOT)) if fmus.is_relative_to(ROOT) else str(fmus)
            print(f"{label[-28:]:>28s} {n:8d} {wall:9.1f} {rate:9.1f} {rate / base[n]:6.2f} {steady:9.1f} "
                  f"{statistics.fmean(w):13.3f} {first:14.3f}")
    fmus = dirs[-1]
    print(f"# load average at the end {' '.join(f'{v:.2f}' for v in os.getloadavg())}")

    print(f"\n{a.memory_runs}-run campaign on 2 workers, 100 Hz slew of 0.2 s (20 steps) per run, FMUs of {fmus}")
    c = load_campaign(write_campaign(tmp / "mem", fmus, 0.2, a.memory_runs))
    t0 = time.perf_counter()
    o = run_campaign(c, tmp / "mem" / "out", workers=2, plots=False, quiet=True, progress=False)
    wall = time.perf_counter() - t0
    assert o.summary["completed"] == a.memory_runs, o.summary
    print(f"wall {wall:.1f} s, {60 * a.memory_runs / wall:.0f} runs/min")
    fr = (0.0, 0.1, 0.25, 0.5, 0.75, 1.0)
    print(f"{'worker':>16s} {'runs':>5s} " + " ".join(f"{'RSS@' + format(f, '.0%'):>9s}" for f in fr)
          + f" {'peak':>7s} {'instantiations':>15s} {'extractions':>12s}   (MiB)")
    by: dict[str, list] = {}
    for r in sorted(o.rows, key=lambda r: r["run"]):
        by.setdefault(r["worker"], []).append(r)
    for wk, rs in by.items():
        rss = [r["rss_mb"] for r in rs]
        at = [rss[min(len(rss) - 1, int(f * (len(rss) - 1)))] for f in fr]
        print(f"{wk:>16s} {len(rs):5d} " + " ".join(f"{v:9.1f}" for v in at)
              + f" {max(rss):7.1f} {sum(r['instantiations'] for r in rs):15d} {sum(r['extractions'] for r in rs):12d}")
    print("RSS@x: the worker's resident memory after x of its runs. For comparison, in one process without "
          "Dask (same runs, InstancePool) RSS stays at 66.7 MiB over 600 runs; re-instantiating per run "
          "(the plain master) grows 1.5 MiB per 100 runs.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
