"""Print (JSON) what the FMUs, the monolithic reference and ``sasa stability`` make of the paper
slew with the interface defaults of the ``sasa`` package this process imports.

    python one_default.py BUILD_DIR

Builds the FMUs into BUILD_DIR from that package, co-simulates the first 0.02 s of
scenarios/paper/slewing_cfg1_delta0.5.toml (Gauss-Seidel, 5e-5 s), runs the monolithic reference
on the same grid and reads the scenario as ``sasa stability`` does (tests/test_structure.py).
"""
from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

from sasa.cosim.master import run_scenario
from sasa.study.reference import monolithic_reference
from sasa.cosim.scenario import load_scenario
from sasa.study.stability_cli import setup_from_scenario
from sasa.fmi.build import build_fmus
from sasa.stability import SasaStability

SCENARIO = Path(__file__).resolve().parents[2] / "scenarios" / "paper" / "slewing_cfg1_delta0.5.toml"

build = Path(sys.argv[1])
build_fmus(build, quiet=True)
sc = load_scenario(SCENARIO, build_dir=build)
sc = dataclasses.replace(sc, stop=0.02, n_steps=400, record=("plant.theta",), record_every=20)
res = run_scenario(sc, progress=False)
t = res.column("time")
ref = monolithic_reference(sc, t)
setup = setup_from_scenario(SCENARIO, build_dir=build)
st = SasaStability(params=setup["params"], gains=setup["gains"], drive=setup["drive"])
print(json.dumps({
    "fmu_theta": float(res.column("plant.theta")[-1]),
    "reference_theta": float(np.asarray(ref.theta)[-1]),
    "stability_E_b": setup["params"].E_b,
    "stability_rho": float(st.spectral_radius(5e-5, "gauss-seidel")),
}))
