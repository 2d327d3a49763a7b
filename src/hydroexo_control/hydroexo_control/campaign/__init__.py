"""Campaigns: Monte Carlo and parameter studies of the closed loop, on this machine or a Dask cluster.

``spec`` reads a campaign file (factors, sampling, pairs), ``tasks`` turns it into validated runs
and runs one (through the batch runner, the one builder), ``engines`` executes them (a local
process pool or Dask), ``results`` keeps every finished row and summarises, ``figures`` draws.
The command line is ``python -m hydroexo_control.campaign`` (``__main__``).
"""
from .spec import CampaignSpec, load_campaign
from .tasks import CampaignError, RunTask, build_tasks, run_task

__all__ = ["CampaignSpec", "load_campaign", "CampaignError", "RunTask", "build_tasks", "run_task"]
