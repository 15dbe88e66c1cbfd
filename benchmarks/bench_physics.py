"""Physics-core benchmark: cost of one right-hand side, one controller evaluation, one plant step,
and the wall time of the monolithic reference for the 10 s slew.

Run: .venv/bin/python benchmarks/bench_physics.py  (or `make bench`)
"""
from __future__ import annotations

from provenance import print_header  # noqa: E402  (benchmarks/ is the script's directory)
import platform
import time
import warnings

import numpy as np

from sasa.control import SasaController
from sasa.dynamics import EquationsOfMotion
from sasa.galerkin import galerkin_model
from sasa.params import ControlGains, table1
from sasa.simulate import simulate_closed_loop
from sasa.stepper import PlantStepper


def per_call_us(fn, n: int) -> float:
    fn()
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n * 1e6


def main() -> None:
    print_header()   # the command, date, machine, load and commit of these figures
    model = galerkin_model(table1(), 4)
    eom = EquationsOfMotion(model)
    rng = np.random.default_rng(0)
    y = np.concatenate([[1e-4], 1e-6 * rng.standard_normal(4), [1e-4], 1e-5 * rng.standard_normal(4)])
    V = np.array([20.0, 0.0])
    ctl = SasaController(model, ControlGains(3.0, 0.5, 0.5, 0.5), [True, False], 200.0)
    st = PlantStepper(model, 1e-3)
    print(f"# sasa physics benchmark, N = 4, {platform.processor() or platform.machine()}, "
          f"Python {platform.python_version()}, {time.strftime('%Y-%m-%d')}")
    print(f"right-hand side (EquationsOfMotion.rhs):  {per_call_us(lambda: eom.rhs(0.0, y, V), 20000):8.1f} us")
    print(f"controller evaluation (compute):           "
          f"{per_call_us(lambda: ctl.compute(y[0], y[5], y[1:5], y[6:], 1e-3, 0.0, 0.0), 20000):8.1f} us")
    print(f"controller state advance (advance 1 ms):   {per_call_us(lambda: ctl.advance(1e-3), 20000):8.1f} us")
    backend = "compiled kernel" if st.uses_kernel else "numpy (no compiled kernel)"
    print(f"plant step 1e-3 s (one ETDRK4 substep):    {per_call_us(lambda: st.step(y, V, 1e-3), 5000):8.1f} us  [{backend}]")
    print(f"plant step 1e-2 s (ten ETDRK4 substeps):   {per_call_us(lambda: st.step(y, V, 1e-2), 1000):8.1f} us  [{backend}]")
    if st.uses_kernel:
        sn = PlantStepper(model, 1e-3, use_kernel=False)
        print(f"plant step 1e-2 s, numpy stepper:          {per_call_us(lambda: sn.step(y, V, 1e-2), 200):8.1f} us")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        for delta in (1.0, 0.5):
            c = SasaController(model, ControlGains(3.0, 0.5, 0.5, delta), [True, False], 200.0)
            r = simulate_closed_loop(eom, c, lambda t: (1e-3, 0.0, 0.0), 10.0)
            print(f"monolithic reference, 10 s slew, cfg1 delta {delta} (Radau rtol 1e-10): "
                  f"{r.wall:6.2f} s wall, {r.nfev} rhs evaluations")


if __name__ == "__main__":
    main()
