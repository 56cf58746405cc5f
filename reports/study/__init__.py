"""Studies: sweeps and Monte-Carlo runs of check, analyze and simulate over many networks.

- ``study.spec``: the study file (:func:`read_study` -> :class:`StudySpec`), its axes and tasks.
- ``study.worker``: :func:`run_chunk`, what a worker runs: scenarios rebuilt from plain data.
- ``study.engines``: where tasks run, any ``concurrent.futures.Executor`` (local processes,
  Dask distributed) opened by :func:`open_executor`.
- ``study.runner``: :func:`run_study`: the log, resuming, the tables, the summary.
- ``study.summary`` / ``study.figures``: aggregates of the table and their figures.

Use::

    from delaycons.reports.study import open_executor, read_study, run_study
    spec = read_study("study.yaml")
    with open_executor("local", workers=2) as (executor, engine):
        run = run_study(spec, "out", executor=executor, engine=engine)
"""
from .engines import ENGINES, EngineError, open_executor
from .runner import StudyInterrupted, StudyRun, run_study
from .spec import AXES, Axis, StudyError, StudySpec, Task, parse_study, read_study
from .summary import StudySummary, summarize
from .worker import run_chunk

__all__ = ["AXES", "Axis", "ENGINES", "EngineError", "StudyError", "StudyInterrupted", "StudyRun", "StudySpec",
           "StudySummary", "Task", "open_executor", "parse_study", "read_study", "run_chunk", "run_study", "summarize"]
