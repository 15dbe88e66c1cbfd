"""The paper's simulation set as the main job and its report see it: the figure of each scenario,
and how the continuous reference is computed (:mod:`sasa.study.mainjob`,
:mod:`sasa.study.mainreport`)."""
from __future__ import annotations

# s: the reference's default output grid; make all gives each reference the finest output interval
# of the runs compared with it (a dense grid costs: 100 s tracking, 7.4 s CPU at 1 ms, 3.7 s at 10 ms)
REFERENCE_GRID = 1e-3
# relative tolerance of the reference (sasa.study.reference); with the former Radau reference, against
# rtol 1e-10, theta differed by at most 3e-15 rad (10 s slew, cfg 1, delta 1) and 6.6e-13 rad (100 s
# tracking, cfg 1, delta 0), 3.3 and 1.2 times faster (docs/measurements/main-job.md)
REFERENCE_RTOL = 1e-8

# the paper's simulation figures (docs/model.md section 7)
PAPER_FIGURES = {
    "tracking_cfg1_delta1": 5, "tracking_cfg1_delta0.5": 6, "tracking_cfg1_delta0": 7,
    "slewing_cfg1_delta1": 8, "slewing_cfg1_delta0.5": 9, "slewing_cfg1_delta0": 10,
    "tracking_cfg2_delta0.5": 11, "tracking_cfg2_delta0": 12,
    "slewing_cfg2_delta0.5": 13, "slewing_cfg2_delta0": 14,
}
