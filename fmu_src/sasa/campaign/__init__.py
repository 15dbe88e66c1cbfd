"""Campaigns: Monte Carlo robustness studies and gain sweeps of a scenario on Dask.

``sasa sweep CAMPAIGN.toml [--workers N | --scheduler ADDRESS] [--out DIR]``

* :mod:`.spec`: the campaign file (base scenario, varied parameters, samples, criteria), the plan;
* :mod:`.runner`: execution on a Dask LocalCluster or an existing cluster, resume, summary;
* :mod:`.worker`: the task run in a worker process; :mod:`.pool`: FMUs extracted and instantiated
  once per worker process and reused across runs (fmi2Reset);
* :mod:`.table`: runs.csv; :mod:`.plots`: metric distributions, pass/fail maps.

Dask distributed is an optional dependency (``pip install 'sasa[distributed]'``); everything but
:func:`run_campaign`'s execution works without it.
"""
from .spec import Campaign, CampaignError, load_campaign
from .runner import CampaignOutcome, MissingDependency, run_campaign

__all__ = ["Campaign", "CampaignError", "load_campaign", "run_campaign", "CampaignOutcome", "MissingDependency"]
