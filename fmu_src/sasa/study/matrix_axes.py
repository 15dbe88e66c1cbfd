"""The axes of the robustness matrix (:mod:`sasa.study.matrix`), importable without numpy (the
``sasa`` command's parser lists them)."""
from __future__ import annotations

from typing import Any

TABLE1_PLANT: dict[str, Any] = {}
TESTBED_PLANT: dict[str, Any] = {
    "E_b": 70e9, "E_p": 52e9, "rho_b": 2758.0, "m_b": 0.040426488,
    "patch_start[1]": 0.011, "patch_end[1]": 0.0834,
    "patch_start[2]": 0.0881, "patch_end[2]": 0.1605,
    **{f"marker_mass[{k}]": 0.8e-3 for k in range(1, 7)},
}
"""The testbed set (sasa.params.testbed) as SasaPlant / SasaController parameters."""

PLANTS: dict[str, dict[str, Any]] = {
    "G4": {**TABLE1_PLANT, "discretisation": 0},
    "FE-8": {**TABLE1_PLANT, "discretisation": 1, "fem_modes": 8},
    "FE-16": {**TABLE1_PLANT, "discretisation": 1, "fem_modes": 16},
    "testbed": {**TESTBED_PLANT, "discretisation": 1, "fem_modes": 8},
}
"""The plant axis: SasaPlant parameters of each plant."""

ERRORS: dict[str, dict[str, float] | None] = {
    "nominal": {}, "E_b-20": {"E_b": 0.8}, "E_b+20": {"E_b": 1.2},
    "d31-20": {"d31": 0.8}, "d31+20": {"d31": 1.2},
    "rho_b-20": {"rho_b": 0.8}, "rho_b+20": {"rho_b": 1.2},
    "worst": None,
}
"""Model error: multipliers of the plant's parameters (``worst``: found by search)."""

ISSUE_CORNER = {"E_b": 1.15, "d31": 0.8, "rho_b": 1.1}
"""The corner of the linear calibration (E_b x1.15, d31 x0.8, rho_b x1.1)."""

SENSING = ("state", "markers", "markers-noise")
LATENCIES = (0, 1)
RATES = (100.0, 50.0)
TASKS = ("slew", "tracking", "ringdown")

PAPER_GAINS = {"lambda_theta": 3.0, "K_theta": 0.5, "K_xi": 0.5}
ROWS: dict[str, dict[str, Any]] = {}
for _real, _extra in (("zoh", {"sample_period": 0.0}), ("sh0", {"sample_hold": 0}),
                      ("sh1", {"sample_hold": 1})):
    for _d in (1.0, 0.5, 0.0):
        ROWS[f"paper-{_real}-d{_d:g}"] = {"fmu": "SasaController", "sampled": _real != "zoh",
                                          "parameters": {**PAPER_GAINS, "delta": _d, **_extra}}
ROWS["baseline"] = {"fmu": "SasaIntegralController", "sampled": True, "parameters": {}}
"""The built-in rows: controller FMU, whether its sample_period follows the rate, parameters."""

FF_GAIN: dict[str, float | None] = {"table1": -32607.965152786073, "testbed": None}
"""The baseline's tracking feedforward [V/rad] (sasa.robustness.baseline_feedforward), per set;
None: computed on first use."""

