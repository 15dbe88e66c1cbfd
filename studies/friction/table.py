"""The outcome table of the bearing-friction runs (scenarios/friction/RESULTS.md):
`python studies/friction/table.py RESULTS_DIR` after `sasa run --out RESULTS_DIR scenarios/friction/*.toml`.

Per run: the slew metrics of its summary.json (max |e| over the last half, final |e|, 2 %
settling time, peak |V1|, saturation), the bus attitude at the end, and the fraction of the last
half with the bus stuck (plant.theta_dot exactly 0, which only a Coulomb bearing gives); a failed
run's from its partial summary and results, up to the failure."""
from __future__ import annotations

import csv
import json
import sys
from pathlib import Path


def row(run: Path) -> list[str]:
    done = (run / "summary.json").exists()
    s = json.loads((run / ("summary.json" if done else "summary.partial.json")).read_text())
    m = s.get("metrics", {})
    with open(run / ("results.csv" if done else "results.partial.csv")) as f:
        r = csv.reader(f)
        hdr = next(r)
        data = [[float(x) for x in line] for line in r]
    t = [d[0] for d in data]
    theta = [d[hdr.index("plant.theta")] for d in data]
    thd = [d[hdr.index("plant.theta_dot")] for d in data]
    half = [x for tt, x in zip(t, thd) if tt >= t[-1] / 2]
    stuck = sum(x == 0.0 for x in half) / len(half)
    tags = s.get("tags", {})
    ts = m.get("settling_time_2pct")
    status = s["status"] if done else f"{s['status']} at {s.get('failed_time')} s"
    return [s["scenario"], str(tags.get("plant", "")), str(tags.get("bearing", "")), status,
            f"{m.get('max_abs_error_last_half', float('nan')):.3g}",
            f"{m.get('final_abs_error', float('nan')):.3g}", f"{theta[-1]:.3g}",
            "-" if ts is None else f"{ts:.2f}",
            f"{m.get('peak_abs_voltage', {}).get('controller.V[1]', float('nan')):.1f}",
            "yes" if m.get("saturated") else "no", f"{stuck:.2f}"]


def main(argv: list[str]) -> int:
    root = Path(argv[1] if len(argv) > 1 else "results/friction")
    runs = sorted({p.parent for p in root.glob("*/summary*.json")})
    head = ["run", "plant", "bearing", "status", "max abs e, last half [rad]", "final abs e [rad]",
            "theta at the end [rad]", "settling 2 % [s]", "peak abs V1 [V]", "saturated",
            "stuck, last half"]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for run in runs:
        print("| " + " | ".join(row(run)) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv))
