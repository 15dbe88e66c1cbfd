"""The monolithic continuous-controller reference, former against current, on every paper scenario
(scenarios/stiff/, whole horizon, 0.01 s grid), side by side in one process:

* former: Radau with the law composed with the plant's right-hand side call by call and scipy's
  finite-difference Jacobian (``monolithic_reference(..., method="Radau", jacobian="numerical")``);
* current: ``monolithic_reference`` as it is (LSODA with the closed loop's analytic Jacobian,
  sasa.closedloop).

Prints per scenario the wall and CPU time of each, the right-hand-side evaluations and
max |theta_current - theta_former| [rad].

    .venv/bin/python benchmarks/bench_reference.py [--rtol 1e-10] [--scenario NAME ...]
    .venv/bin/python benchmarks/bench_reference.py --record tests/data/reference_theta.csv

--record writes the former reference's theta every 0.1 s of each scenario (17 significant
digits) for tests/test_reference.py.
"""
from __future__ import annotations

from provenance import print_header  # noqa: E402  (benchmarks/ is the script's directory)
import argparse
import os
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
NAMES = sorted(p.stem for p in (ROOT / "scenarios" / "stiff").glob("*.toml"))


def grid(sc, step: float = 0.01) -> np.ndarray:
    horizon = sc.stop - sc.start
    return np.round(np.arange(round(horizon / step) + 1) * step, 12)


def one(name: str, rtol: float, build: Path | None):
    from sasa.cosim.scenario import load_scenario
    from sasa.study.reference import monolithic_reference

    sc = load_scenario(ROOT / "scenarios" / "stiff" / f"{name}.toml", build_dir=build)
    t = grid(sc)
    c0 = time.process_time()
    old = monolithic_reference(sc, t, rtol=rtol, method="Radau", jacobian="numerical")
    c1 = time.process_time()
    new = monolithic_reference(sc, t, rtol=rtol)
    c2 = time.process_time()
    return sc, t, old, new, c1 - c0, c2 - c1


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rtol", type=float, default=1e-10)
    ap.add_argument("--scenario", nargs="*", default=NAMES)
    ap.add_argument("--fmus", type=Path, default=None, help="FMU directory (default build/)")
    ap.add_argument("--record", type=Path, default=None)
    a = ap.parse_args(argv)
    print_header()
    print("| scenario | horizon [s] | former wall [s] | former CPU [s] | former rhs evals | "
          "current wall [s] | current CPU [s] | current rhs evals | max abs delta theta [rad] |")
    print("|---|---|---|---|---|---|---|---|---|")
    rows = []
    tot = np.zeros(4)
    for name in a.scenario:
        sc, t, old, new, cpu_old, cpu_new = one(name, a.rtol, a.fmus)
        d = float(np.max(np.abs(new.theta - old.theta)))
        tot += [old.wall, cpu_old, new.wall, cpu_new]
        print(f"| {name} | {t[-1]:g} | {old.wall:.2f} | {cpu_old:.2f} | {old.nfev} | {new.wall:.2f} | "
              f"{cpu_new:.2f} | {new.nfev} | {d:.2e} |", flush=True)
        keep = np.isclose(t / 0.1, np.round(t / 0.1), rtol=0, atol=1e-9)
        rows += [(name, float(tk), float(th)) for tk, th in zip(t[keep], old.theta[keep])]
    print(f"| total | | {tot[0]:.2f} | {tot[1]:.2f} | | {tot[2]:.2f} | {tot[3]:.2f} | | |")
    if a.record:
        with open(a.record, "w") as f:
            f.write(f"# monolithic reference (Radau rtol {a.rtol:g}, finite-difference Jacobian), "
                    "theta every 0.1 s: benchmarks/bench_reference.py --record\n")
            f.write("scenario,time,theta\n")
            for name, tk, th in rows:
                f.write(f"{name},{tk:.12g},{th:.17g}\n")
        print(f"wrote {a.record} ({len(rows)} rows)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
