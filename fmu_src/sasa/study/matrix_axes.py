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

def parameter_set(plant: str) -> str:
    """The nominal parameter set of a plant of :data:`PLANTS`: "testbed" or "table1"."""
    return "testbed" if plant == "testbed" else "table1"


def base_params(plant: str):
    """The SasaParams of a plant's nominal set (the set its controllers are designed on)."""
    from ..params import table1, testbed
    return testbed() if plant == "testbed" else table1()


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
RATES = (100.0, 50.0, 200.0, 1000.0)
"""Every rate [Hz]: 100 and 50 Hz for every row, 200 and 1000 Hz for the rows that damp the beam
(:data:`DAMPING_RATES`)."""
BASE_RATES = (100.0, 50.0)
DAMPING_RATES = (200.0, 1000.0)
DAMPING_FMUS = ("SasaRobustController",)
"""The controller FMUs that claim to damp the beam: their rows run at :data:`DAMPING_RATES` too."""
TASKS = ("slew", "tracking", "ringdown")

PAPER_GAINS = {"lambda_theta": 3.0, "K_theta": 0.5, "K_xi": 0.5}
ROWS: dict[str, dict[str, Any]] = {}
for _real, _extra in (("zoh", {"sample_period": 0.0}), ("sh0", {"sample_hold": 0}),
                      ("sh1", {"sample_hold": 1})):
    for _d in (1.0, 0.5, 0.0):
        ROWS[f"paper-{_real}-d{_d:g}"] = {"fmu": "SasaController", "sampled": _real != "zoh",
                                          "parameters": {**PAPER_GAINS, "delta": _d, **_extra}}
ROWS["baseline"] = {"fmu": "SasaIntegralController", "sampled": True, "parameters": {}}
ROWS["robust"] = {"fmu": "SasaRobustController", "sampled": False, "parameters": {},
                  "design": True}
"""The built-in rows: controller FMU, whether its sample_period follows the rate, parameters;
``design``: the row's tuning is what `sasa design` produces for the cell's rate and parameter set
(sasa.study.matrix_linear.robust_tuning)."""


def rates_of(entry: dict[str, Any]) -> tuple[float, ...]:
    """The rates [Hz] a row runs at: :data:`RATES` for a row that damps the beam, else
    :data:`BASE_RATES`."""
    stem = str(entry.get("fmu", "")).replace("\\", "/").rsplit("/", 1)[-1].removesuffix(".fmu")
    return RATES if stem in DAMPING_FMUS else BASE_RATES

FF_GAIN: dict[str, float | None] = {"table1": -32607.965152786073, "testbed": None}
"""The baseline's tracking feedforward [V/rad] (sasa.robustness.baseline_feedforward), per set;
None: computed on first use."""


SEARCHED_CORNER = {"E_b": 0.8, "d31": 1.2, "rho_b": 1.2}
"""The corner :func:`sasa.robustness.worst_corner` found at 100 Hz (the baseline's linearised loop
on FE-8, latency 0 and 1; docs/measurements/robustness-matrix.md): model error ``worst`` of the
main job's subset, which does not search again."""

REPORT_ROWS = ("paper-zoh-d0.5", "paper-sh0-d0.5", "paper-sh1-d0.5", "baseline", "robust")
"""The rows of the main job's subset (`sasa robustness --subset report`)."""

REPORT_CELLS: tuple[tuple[str, str, str, int, float, str], ...] = (
    ("FE-8", "worst", "state", 0, 100.0, "slew"),
    ("FE-8", "worst", "state", 1, 100.0, "slew"),
    ("FE-8", "worst", "markers-noise", 0, 100.0, "slew"),
    ("FE-8", "worst", "state", 0, 100.0, "ringdown"),
    ("FE-8", "worst", "state", 1, 100.0, "ringdown"),
    ("FE-8", "d31-20", "state", 0, 100.0, "slew"),
    ("FE-8", "d31-20", "state", 1, 100.0, "slew"),
    ("FE-8", "d31-20", "markers-noise", 1, 100.0, "ringdown"),
    ("FE-8", "worst", "markers-noise", 1, 100.0, "ringdown"),
    ("FE-8", "worst", "state", 0, 200.0, "ringdown"),
    ("FE-8", "d31-20", "markers-noise", 1, 200.0, "ringdown"),
    ("FE-8", "d31-20", "markers-noise", 1, 1000.0, "ringdown"),
    ("FE-8", "d31-20", "markers-noise", 0, 200.0, "slew"),
    ("FE-8", "d31-20", "state", 0, 1000.0, "slew"),
    # the full matrix's worst cells per report row and rate (robustness-full.csv.gz and, for the
    # robust row, robustness-robust-row.csv.gz)
    ("G4", "E_b-20", "markers", 0, 50.0, "slew"),
    ("G4", "E_b-20", "markers", 1, 50.0, "slew"),
    ("G4", "nominal", "state", 1, 50.0, "slew"),
    ("testbed", "worst", "state", 0, 100.0, "ringdown"),
    ("testbed", "worst", "state", 0, 50.0, "ringdown"),
    ("G4", "E_b+20", "state", 1, 100.0, "ringdown"),
    ("FE-8", "worst", "state", 1, 50.0, "ringdown"),
    ("G4", "worst", "markers-noise", 0, 200.0, "tracking"),
    ("G4", "worst", "markers-noise", 1, 1000.0, "tracking"),
)
"""The main job's cells (plant, error, sensing, latency, rate, task): at 200 and 1000 Hz only the
rows that damp the beam run. They hold each report row's worst cell (sasa.study.matrix.worst_cells)
of the recorded runs docs/measurements/robustness-worst.csv (`--subset worst`, every row), per
rate of docs/measurements/robustness-damping.csv (the robust row at 200 and 1000 Hz), and per
rate of the full matrix (docs/measurements/robustness-full.csv.gz, the robust row from
robustness-robust-row.csv.gz); tests/test_matrix.py checks it."""


ROBUST_TUNINGS: dict[tuple[str, float], dict[str, float]] = {
    ('table1', 100.0): {
        "bandwidth": 5.999999999999999, "reference_bandwidth": 11.999999999999998,
        "rolloff": 39.082776191797386, "rolloff_damping": 0.7, "feedforward": 1.0,
        "lead_samples": 1.0, "damping_gain": 0.0, "damping_frequency": 0.0, "damping_width": 0.5,
        "damping_phase": 0.0, "damping_rolloff": 0.0, "feedback_delay": 0.0,
    },
    ('table1', 50.0): {
        "bandwidth": 5.999999999999999, "reference_bandwidth": 11.999999999999998,
        "rolloff": 39.082776191797386, "rolloff_damping": 0.7, "feedforward": 1.0,
        "lead_samples": 1.0, "damping_gain": 0.0, "damping_frequency": 0.0, "damping_width": 0.5,
        "damping_phase": 0.0, "damping_rolloff": 0.0, "feedback_delay": 0.5,
    },
    ('table1', 200.0): {
        "bandwidth": 5.999999999999999, "reference_bandwidth": 11.999999999999998,
        "rolloff": 39.082776191797386, "rolloff_damping": 0.7, "feedforward": 1.0,
        "lead_samples": 1.0, "damping_gain": 12.0, "damping_frequency": 123.76212460735839,
        "damping_width": 1.0, "damping_phase": 1.57, "damping_rolloff": 3.0, "feedback_delay": 0.0,
    },
    ('table1', 1000.0): {
        "bandwidth": 5.999999999999999, "reference_bandwidth": 11.999999999999998,
        "rolloff": 39.082776191797386, "rolloff_damping": 0.7, "feedforward": 1.0,
        "lead_samples": 1.0, "damping_gain": 9.0, "damping_frequency": 130.27592063932462,
        "damping_width": 1.0, "damping_phase": 1.4, "damping_rolloff": 3.0, "feedback_delay": 0.0,
    },
    ('testbed', 100.0): {
        "bandwidth": 5.999999999999999, "reference_bandwidth": 11.999999999999998,
        "rolloff": 33.363823614260134, "rolloff_damping": 0.7, "feedforward": 1.0,
        "lead_samples": 1.0, "damping_gain": 0.0, "damping_frequency": 0.0, "damping_width": 0.5,
        "damping_phase": 0.0, "damping_rolloff": 0.0, "feedback_delay": 0.0,
    },
    ('testbed', 50.0): {
        "bandwidth": 3.9366, "reference_bandwidth": 7.8732, "rolloff": 33.363823614260134,
        "rolloff_damping": 0.7, "feedforward": 1.0, "lead_samples": 1.0, "damping_gain": 0.0,
        "damping_frequency": 0.0, "damping_width": 0.5, "damping_phase": 0.0,
        "damping_rolloff": 0.0, "feedback_delay": 0.5,
    },
    ('testbed', 200.0): {
        "bandwidth": 5.999999999999999, "reference_bandwidth": 11.999999999999998,
        "rolloff": 33.363823614260134, "rolloff_damping": 0.7, "feedforward": 1.0,
        "lead_samples": 1.0, "damping_gain": 12.0, "damping_frequency": 105.65210811182376,
        "damping_width": 1.0, "damping_phase": 1.57, "damping_rolloff": 3.0, "feedback_delay": 0.0,
    },
    ('testbed', 1000.0): {
        "bandwidth": 5.999999999999999, "reference_bandwidth": 11.999999999999998,
        "rolloff": 33.363823614260134, "rolloff_damping": 0.7, "feedforward": 1.0,
        "lead_samples": 1.0, "damping_gain": 12.0, "damping_frequency": 105.65210811182376,
        "damping_width": 1.0, "damping_phase": 1.57, "damping_rolloff": 3.0, "feedback_delay": 0.0,
    },
}
"""SasaRobustController's tuning per (parameter set, rate [Hz]): what `sasa design --rate RATE`
(sasa.robust_design.design) produces for its defaults (both patches, FE-8 design model) on the
Table 1 and the testbed set, stored because the design takes 1-30 s per rate
(tests/test_matrix.py checks them against the design)."""
