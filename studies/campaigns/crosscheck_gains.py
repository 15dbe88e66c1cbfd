"""Cross-check the 100 Hz gain sweep (gains_100hz.toml) against the exact ZOH stability analysis.

    python studies/campaigns/crosscheck_gains.py results/gains_100hz/runs.csv

For every run: the spectral radius rho of the linearised Gauss-Seidel loop at 0.01 s
(sasa.stability.SasaStability, structural invariants removed) with that run's K_theta and
lambda_theta (K_xi = 0.021, delta = 0.5, Table 1), beside the campaign's verdict (passed: never
clipped, error at 10 s <= 1 mrad). Prints the agreement table and every disagreement. A loop with
rho barely above 1 grows too slowly to reach the clip in a 10 s run: growth over the run is
rho^1000, so runs with rho^1000 < 100 are counted as "marginal", not as disagreements.
"""
import csv
import sys

from sasa.params import ControlGains, table1
from sasa.stability import SasaStability


def main(path: str) -> int:
    rows = list(csv.DictReader(open(path)))
    st = SasaStability(params=table1(), gains=ControlGains(1.0, 0.0105, 0.021, 0.5))
    counts = {}
    print(f"{'K_theta':>10s} {'lambda':>8s} {'rho':>10s} {'rho^1000':>10s} {'predicted':>9s} {'campaign':>22s}")
    for r in rows:
        g = ControlGains(float(r["lambda_theta"]), float(r["K_theta"]), 0.021, 0.5)
        rho = st.spectral_radius(0.01, "gauss-seidel", g)
        growth = rho ** 1000
        pred = "stable" if rho < 1 else ("marginal" if growth < 100 else "unstable")
        got = "passed" if r["passed"] == "true" else f"not passed ({r['status']})"
        key = (pred, r["passed"] == "true")
        counts[key] = counts.get(key, 0) + 1
        flag = "" if (pred == "stable") == (r["passed"] == "true") or pred == "marginal" else "  <-- disagrees"
        print(f"{float(r['K_theta']):10.4g} {float(r['lambda_theta']):8.3g} {rho:10.7f} {growth:10.3g} "
              f"{pred:>9s} {got:>22s}{flag}")
    print("\n(predicted, passed): runs")
    for k, n in sorted(counts.items()):
        print(f"  {k}: {n}")
    bad = sum(n for (p, ok), n in counts.items() if p != "marginal" and (p == "stable") != ok)
    print(f"disagreements (marginal excluded): {bad}")
    return 0 if bad == 0 else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else "results/gains_100hz/runs.csv"))
