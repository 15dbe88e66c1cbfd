"""The outcome table of the design-model x metric FMU scenarios beside the physics-level study.

After ``sasa run scenarios/converged/*.toml --out DIR`` (``make converged`` does both),

    OPENBLAS_NUM_THREADS=1 .venv/bin/python studies/converged/fmu_table.py DIR

writes studies/converged/fmu_table.md: each run's outcome (2 % settling, signed final error, peak
|V|, saturation, divergence, wall time) beside the study's physics-level run of the same row over
the same horizon (study.run_gs). The cases and file names are those of
scenarios/converged/generate.py.
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import math
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(HERE))
import study  # noqa: E402


def _generate():
    """scenarios/converged/generate.py as a module (its CASES, CASES_N8, STOP, file_name)."""
    spec = importlib.util.spec_from_file_location(
        "converged_generate", ROOT / "scenarios" / "converged" / "generate.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def fmu_outcome(run_dir: Path) -> dict:
    """The outcome of one `sasa run` result directory: settling [s], signed final error [rad],
    peak |V| [V], saturation, divergence (the bound |theta| <= 0.05 rad left), wall time [s]."""
    s = json.loads((run_dir / "summary.json").read_text())
    csv = run_dir / ("results.csv" if s["status"] == "completed" else "results.partial.csv")
    with open(csv) as f:
        cols = f.readline().strip().split(",")
    data = np.loadtxt(csv, delimiter=",", skiprows=1, ndmin=2)
    err = data[:, cols.index("plant.theta")] - data[:, cols.index("reference.theta_d")]
    m = s.get("metrics") or {}
    settle = m.get("settling_time_2pct")
    return dict(settle_s=math.inf if settle is None else settle, final_err_rad=float(err[-1]),
                peak_V=max((m.get("peak_abs_voltage") or {"": math.nan}).values()),
                saturated=bool(m.get("saturated")), diverged=s["status"] != "completed",
                wall_s=round(s["wall_time"], 1), t_end=float(data[-1, 0]))


def table(results: Path, study_rows: bool = True) -> list[str]:
    """The markdown table of the FMU scenarios run into ``results`` (`sasa run ... --out`), beside
    the physics-level study's run of the same row over the same horizon (study.run_gs)."""
    gen = _generate()
    fmt = study.fmt
    lines = ["| plant | design model | metric | delta | feedback | settling 2 % [s] | error at "
             f"{gen.STOP:g} s [rad] | peak abs V [V] | saturated | diverged | wall [s] | study: settling "
             "[s] | study: error [rad] | study: peak abs V [V] |", "|" + "---|" * 14]
    for case in gen.CASES + gen.CASES_N8:
        plant, design, metric, delta = case
        o = fmu_outcome(results / gen.file_name(*case)[:-5])
        st = study.run_gs(plant, design, "pullback-g4" if metric == "pullback" else metric, delta,
                          t_final=gen.STOP) if study_rows else {}
        fb = "markers (Eq. 71 onto the modes)" if design.startswith("fem") else "plant state"
        lines.append(f"| {plant} | {design} | {metric} | {fmt(delta)} | {fb} | {fmt(o['settle_s'])} | "
                     f"{fmt(o['final_err_rad'])} | {fmt(o['peak_V'])} | {o['saturated']} | "
                     f"{o['diverged']} | {o['wall_s']} | {fmt(st.get('settle_s', math.nan))} | "
                     f"{fmt(st.get('final_err_rad', math.nan))} | {fmt(st.get('peak_V', math.nan))} |")
        print(lines[-1], flush=True)
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", type=Path,
                    help="the results directory of `sasa run scenarios/converged/*.toml --out RESULTS`")
    a = ap.parse_args(argv)
    lines = table(a.results)
    (HERE / "fmu_table.md").write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
