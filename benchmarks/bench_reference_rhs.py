"""The monolithic reference with its right-hand side in C (sasa.closedloop_kernel) and absolute
tolerance 1e-13, against the numpy right-hand side at absolute tolerance 1e-14, on every
paper scenario (scenarios/stiff/, whole horizon, 0.01 s grid), side by side in one process, the
two interleaved per scenario (which goes first alternates).

Prints per scenario the CPU and wall time of each, the right-hand-side evaluations and
max |theta_C - theta_numpy| [rad].

    .venv/bin/python benchmarks/bench_reference_rhs.py [--scenario NAME ...]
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


def run(sc, t, kernel: bool):
    """(result, CPU [s], wall [s]) of the reference with the C right-hand side at atol 1e-13
    (kernel) or the numpy one at 1e-14."""
    from sasa.study.reference import monolithic_reference
    os.environ["SASA_NO_KERNEL"] = "0" if kernel else "1"     # read at every load()
    c0, w0 = time.process_time(), time.perf_counter()
    r = monolithic_reference(sc, t) if kernel else monolithic_reference(sc, t, atol=1e-14)
    return r, time.process_time() - c0, time.perf_counter() - w0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", nargs="*", default=NAMES)
    a = ap.parse_args(argv)
    from sasa.closedloop_kernel import load
    from sasa.cosim.scenario import load_scenario
    if load() is None:
        print("no closed-loop kernel (no C compiler): nothing to compare")
        return 1
    print_header()
    print("| scenario | horizon [s] | numpy, atol 1e-14: CPU [s] | wall [s] | evaluations "
          "| C, atol 1e-13: CPU [s] | wall [s] | evaluations | max abs delta theta [rad] |")
    print("|---|---|---|---|---|---|---|---|---|")
    tot = [0.0, 0.0]
    for i, name in enumerate(a.scenario):
        sc = load_scenario(ROOT / "scenarios" / "stiff" / f"{name}.toml")
        horizon = sc.stop - sc.start
        t = np.round(np.arange(round(horizon / 0.01) + 1) * 0.01, 12)
        order = (False, True) if i % 2 == 0 else (True, False)
        got = {k: run(sc, t, k) for k in order}
        (o, oc, ow), (n, nc, nw) = got[False], got[True]
        tot[0] += oc
        tot[1] += nc
        d = float(np.max(np.abs(n.theta - o.theta)))
        print(f"| {name} | {horizon:g} | {oc:.2f} | {ow:.2f} | {o.nfev} | {nc:.2f} | {nw:.2f} | "
              f"{n.nfev} | {d:.2e} |", flush=True)
    print(f"| **all** | | **{tot[0]:.2f}** | | | **{tot[1]:.2f}** | | | |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
