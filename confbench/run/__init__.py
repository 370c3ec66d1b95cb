"""The benchmark runner: datasets x input networks x methods -> a results folder.

One job per module:

* :mod:`~confbench.run.plan` — configuration -> tasks, resolved and validated once, with keys
  built from the data each task reads (:mod:`~confbench.run.identity`) and inputs checked
  (:mod:`~confbench.run.sanity`);
* :mod:`~confbench.run.execute` — one task: load frame, input maps, methods (timed), evaluate;
* :mod:`~confbench.run.results` — the results folder format, resume, reading back;
* :mod:`~confbench.run.summarize` — per_frame.csv, summary.csv, curves.npz;
* :mod:`~confbench.run.driver` — :func:`run` ties them together.
"""
from .driver import git_revision, run
from .execute import prior_disparity_spearman, run_task
from .plan import OPTIMAL, RESULTS_FORMAT, Task, make_plan, resolve_methods, slug
from .results import iter_pixels, read_results, read_run_json
from .summarize import summarize

__all__ = ["run", "run_task", "make_plan", "resolve_methods", "Task", "summarize", "read_results",
           "read_run_json", "iter_pixels", "git_revision", "prior_disparity_spearman", "slug", "OPTIMAL",
           "RESULTS_FORMAT"]
