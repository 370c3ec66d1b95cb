"""The results folder as a package: its records, the one writer and reader, summarize and the
statistics step. ``confbench run`` writes through it; tables, plots, compare and report read
only through it.

* :mod:`~confbench.results.records` — typed records (a task's frame part and method results,
  the run's outcome) and the one metric naming scheme;
* :mod:`~confbench.results.folder` — the folder layout, writing and reading task files and run.json;
* :mod:`~confbench.results.summarize` — per_frame.csv, summary.csv, curves.npz;
* :mod:`~confbench.results.statistics` — bootstrap intervals and significance (statistics.json);
* :mod:`~confbench.results.outcome` — failures, warnings and overrides of a run;
* :mod:`~confbench.results.compare` — two folders cell by cell (timings apart).
"""
from .folder import Results, iter_parts, iter_pixels, iter_tasks, read_results, read_run_json
from .records import OPTIMAL, RESULTS_FORMAT, FrameResult, MethodResult, RunOutcome, TaskResult
from .statistics import read_statistics
from .summarize import summarize

__all__ = ["OPTIMAL", "RESULTS_FORMAT", "FrameResult", "MethodResult", "TaskResult", "RunOutcome", "Results",
           "read_results", "read_run_json", "read_statistics", "iter_parts", "iter_pixels", "iter_tasks", "summarize"]
