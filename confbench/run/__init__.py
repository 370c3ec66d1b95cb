"""The benchmark runner: datasets x input networks x methods -> a results folder.

One job per module:

* :mod:`~confbench.run.plan` — configuration -> tasks, resolved and validated once, with keys
  built from the data each task reads (:mod:`~confbench.identity`) and inputs checked
  (:mod:`~confbench.run.sanity`);
* :mod:`~confbench.run.resume` — which stored results are current, and why the others are not;
* :mod:`~confbench.run.execute` — one task: load frame, input maps, methods (timed), evaluate;
* :mod:`~confbench.run.driver` — :func:`run` ties them together and writes through
  :mod:`confbench.results` (the folder contract, summarize, statistics).
"""
from .driver import git_revision, run
from .execute import prior_disparity_spearman, run_task
from .plan import Task, make_plan, resolve_methods

__all__ = ["run", "run_task", "make_plan", "resolve_methods", "Task", "git_revision", "prior_disparity_spearman"]
