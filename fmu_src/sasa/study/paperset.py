"""The paper's simulation set as the main job and its report see it: the figure of each scenario,
and how the continuous reference is computed (:mod:`sasa.study.mainjob`,
:mod:`sasa.study.mainreport`)."""
from __future__ import annotations

# s: the reference's default output grid; make all gives each reference the finest output interval
# of the runs compared with it (a dense grid costs: 100 s tracking, 7.4 s CPU at 1 ms, 3.7 s at 10 ms)
REFERENCE_GRID = 1e-3
# relative tolerance of the reference (sasa.study.reference): monolithic_reference's default, the one
# tests/test_reference.py holds to the former reference within 1e-9 rad. LSODA is no faster at a
# looser one: at rtol 1e-8 the 100 s tracking (cfg 1, delta 0.5) took 634k right-hand-side
# evaluations and 101 s CPU against 42k and 4.8 s at 1e-10 (docs/measurements/main-job.md)
REFERENCE_RTOL = 1e-10

# the paper's simulation figures (docs/model.md section 7)
PAPER_FIGURES = {
    "tracking_cfg1_delta1": 5, "tracking_cfg1_delta0.5": 6, "tracking_cfg1_delta0": 7,
    "slewing_cfg1_delta1": 8, "slewing_cfg1_delta0.5": 9, "slewing_cfg1_delta0": 10,
    "tracking_cfg2_delta0.5": 11, "tracking_cfg2_delta0": 12,
    "slewing_cfg2_delta0.5": 13, "slewing_cfg2_delta0": 14,
}
