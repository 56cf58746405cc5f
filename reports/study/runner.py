"""Running a study: tasks to an executor, rows to the log as they finish, tables at the end.

The folder ``DIR`` of a study holds ``design.json`` (the study's fingerprint and design, written
first), ``results.jsonl`` (the log), and at the end ``results.csv``, ``results.parquet`` (with
pyarrow), ``study.json`` (the summary) and ``figures/``. Running the same study into the same
folder again skips every task the log holds, so an interrupted study resumes where it stopped
and ends with the same tables; a folder of another study is refused. A lock (``flock`` on
``DIR/.lock``, released by the kernel when the process dies) keeps two runs out of one folder.

Tasks go to the executor in fixed groups (``StudySpec.batch_size`` consecutive tasks, the
same whatever the engine or the number of workers, so every row is computed the same way); a
group with any unfinished task is run whole and only its missing rows are written.

A Ctrl-C (KeyboardInterrupt) stops a run: the queued calls are cancelled, the engine ends the
running ones (:mod:`.engines`), and :class:`StudyInterrupted` says how many rows the log keeps.
"""
from __future__ import annotations

import json
import os
import sys
import time
from concurrent.futures import FIRST_COMPLETED, Executor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path

from delaycons import __version__

from .spec import StudyError, StudySpec
from .summary import StudySummary, summarize
from .table import LogError, ResultsLog, columns, write_tables
from .worker import run_chunk

__all__ = ["DESIGN_FILE", "StudyInterrupted", "StudyRun", "run_study"]

try:                      # POSIX; elsewhere a study folder is not locked
    import fcntl
except ImportError:       # pragma: no cover
    fcntl = None

DESIGN_FILE = "design.json"
LOG_FILE = "results.jsonl"
#: Files a study folder may hold besides its own outputs (so a foreign folder is refused).
STUDY_FILES = {DESIGN_FILE, LOG_FILE, ".lock", "results.csv", "results.parquet", "study.json", "figures"}


class StudyInterrupted(KeyboardInterrupt):
    """A study run stopped by a Ctrl-C: ``kept`` of the study's ``tasks`` rows are in the log
    ``log`` (None: the log could not be read back), and running the same study into the same
    folder resumes from them.

    A KeyboardInterrupt, so that whoever catches a Ctrl-C catches this one too."""

    def __init__(self, kept: int | None, tasks: int, log: Path):
        super().__init__(kept, tasks, log)
        self.kept, self.tasks, self.log = kept, tasks, log

    def __str__(self) -> str:
        rows = "the finished rows are" if self.kept is None else f"{self.kept} of {self.tasks} rows"
        return f"{rows} kept in {self.log}; rerun the same command to resume"


@dataclass(frozen=True)
class StudyRun:
    """A finished study run.

    ``rows`` are every task's row sorted by task (the table), ``columns`` the table's columns,
    ``summary`` the aggregates (:class:`~.summary.StudySummary`), ``computed`` how many tasks
    this run computed (the rest came from the log), ``wall_time`` (s), ``engine`` the executor's
    description and ``files`` what was written.
    """

    spec: StudySpec
    rows: tuple[dict, ...]
    columns: tuple[str, ...]
    summary: StudySummary
    computed: int
    wall_time: float
    engine: dict
    files: tuple[Path, ...] = field(default=())

    @property
    def failed(self) -> int:
        return sum(1 for r in self.rows if r.get("error"))

    def to_dict(self) -> dict:
        """The content of ``study.json`` (and of ``delaycons study --json``)."""
        out = {"study": self.spec.name, "description": self.spec.description, "fingerprint": self.spec.fingerprint,
               "version": __version__, "tasks": len(self.rows), "failed": self.failed,
               "succeeded": len(self.rows) - self.failed, "computed_this_run": self.computed,
               "resumed": len(self.rows) - self.computed, "wall_time": round(self.wall_time, 3),
               "engine": self.engine, "batch": self.spec.batch_size, "compute": list(self.spec.compute),
               "axes": [a.plain() for a in self.spec.axes], "seeds": self.spec.seeds, "seed": self.spec.seed,
               "samples": self.spec.samples, "columns": list(self.columns)}
        out.update(self.summary.to_dict())
        out["files"] = sorted(p.name for p in self.files)
        return out


class _Folder:
    """The study folder: checked, locked, and bound to one study's fingerprint."""

    def __init__(self, out: Path, spec: StudySpec):
        self.out = out
        if out.is_symlink():
            raise StudyError(f"{out} is a symbolic link; name a real folder (links are never followed)")
        if out.exists() and not out.is_dir():
            raise StudyError(f"{out} exists and is not a folder")
        parent = out.absolute().parent
        if not parent.is_dir():
            raise StudyError(f"{parent} does not exist; create it first")
        if out.exists():
            design = out / DESIGN_FILE
            content = set(os.listdir(out))
            if content and not design.is_file():
                raise StudyError(f"{out} holds files that are not a study's; name a new or empty folder")
            stray = sorted(c for c in content - STUDY_FILES if not c.startswith("."))
            if stray:
                raise StudyError(f"{out} holds {stray[0]!r}, which a study does not write; name another folder")
            if design.is_file():
                try:
                    old = json.loads(design.read_text(encoding="utf-8"))
                except (OSError, ValueError):
                    raise StudyError(f"{design} is damaged; move the folder aside and rerun") from None
                if old.get("fingerprint") != spec.fingerprint:
                    raise StudyError(f"{out} holds the results of another study (or of another version of this "
                                     "one); name another folder, or remove it to start again")
        else:
            try:
                out.mkdir()
            except OSError as exc:
                raise StudyError(f"cannot create {out}: {exc.strerror or exc}") from None
        self._lock = open(out / ".lock", "a")
        try:
            if fcntl is not None:
                fcntl.flock(self._lock.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._lock.close()
            raise StudyError(f"{out} is in use by another study run") from None
        design = out / DESIGN_FILE
        if not design.is_file():
            text = json.dumps({"fingerprint": spec.fingerprint, "version": __version__, "tasks": spec.num_tasks,
                               "study": spec.plain()}, indent=1, sort_keys=True, allow_nan=False)
            tmp = out / f".{DESIGN_FILE}.tmp"
            tmp.write_text(text + "\n", encoding="utf-8")
            os.replace(tmp, design)

    def close(self) -> None:
        self._lock.close()


def _bar(total: int, initial: int, enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm
    return tqdm(total=total, initial=initial, file=sys.stderr, unit="task", desc="study", dynamic_ncols=True)


def run_study(spec: StudySpec, out, *, executor: Executor, engine: dict | None = None, progress: bool = False,
              figures: bool = True) -> StudyRun:
    """Run (or resume) ``spec`` into the folder ``out`` on ``executor``.

    Parameters
    ----------
    spec : StudySpec
    out : path
        The study folder (created if missing; resumed when it holds this study's log).
    executor : concurrent.futures.Executor
        Where the worker calls run (see :mod:`.engines`).
    engine : dict, optional
        A description of the executor for the summary.
    progress : bool
        A tqdm bar on stderr: tasks done, failed, time left.
    figures : bool
        Draw ``figures/`` at the end.

    Raises
    ------
    StudyError
        A folder that cannot be used, or a worker call that failed as a whole (a dead worker
        process): the finished rows are kept and a rerun resumes.
    StudyInterrupted
        A Ctrl-C (KeyboardInterrupt) during the run: the finished rows are kept and a rerun
        resumes.
    """
    out = Path(out)
    start = time.perf_counter()
    folder = _Folder(out, spec)
    try:
        log = ResultsLog(out / LOG_FILE)
        try:
            done = log.read()
        except LogError as exc:
            raise StudyError(str(exc)) from None
        tasks = spec.tasks()
        plain = spec.plain()
        size = spec.batch_size
        groups = [tasks[i:i + size] for i in range(0, len(tasks), size)]
        pending = [g for g in groups if any(t.task not in done for t in g)]
        failed = sum(1 for r in done.values() if r.get("error"))
        bar = _bar(len(tasks), len(done), progress)
        if bar is not None:
            bar.set_postfix_str(f"failed {failed}", refresh=False)
        computed = 0
        futures = []
        try:
            futures = [executor.submit(run_chunk, plain, [t.plain() for t in g]) for g in pending]
            waiting = set(futures)
            while waiting:
                finished, waiting = wait(waiting, return_when=FIRST_COMPLETED)
                for fut in finished:
                    try:
                        rows = fut.result()
                    except BrokenProcessPool:
                        raise StudyError("a worker process died (killed, or out of memory); the finished rows are kept: "
                                         "rerun the same command to resume") from None
                    except Exception as exc:       # noqa: BLE001 - an engine-level failure ends the run
                        raise StudyError(f"a worker call failed ({type(exc).__name__}: "
                                         f"{' '.join(str(exc).split())}); the finished rows are kept: "
                                         "rerun the same command to resume") from None
                    new = [r for r in rows if r["task"] not in done]
                    log.append(new)
                    for r in new:
                        done[r["task"]] = r
                        failed += bool(r.get("error"))
                    computed += len(new)
                    if bar is not None:
                        bar.update(len(new))
                        bar.set_postfix_str(f"failed {failed}", refresh=False)
        except BaseException:
            for fut in futures:        # queued calls; the engine ends or drops the running ones as it closes
                fut.cancel()
            raise
        finally:
            if bar is not None:
                bar.close()
        rows = [done[t.task] for t in tasks]
        return _finish(spec, out, rows, computed, start, engine or {}, figures)
    except KeyboardInterrupt:
        raise StudyInterrupted(_kept(out / LOG_FILE), spec.num_tasks, out / LOG_FILE) from None
    finally:
        folder.close()


def _kept(path: Path) -> int | None:
    """How many rows the log ``path`` holds, as a rerun will read it (None: it cannot be read)."""
    try:
        return len(ResultsLog(path).read())
    except (OSError, LogError):
        return None


def _finish(spec: StudySpec, out: Path, rows: list[dict], computed: int, start: float, engine: dict,
            figures: bool) -> StudyRun:
    cols = columns(rows, spec.axis_names)
    table = [{c: r.get(c) for c in cols} for r in rows]
    summary = summarize(spec, table, [r.get("timing", {}) for r in rows])
    files = write_tables(table, cols, out)
    if figures:
        from .figures import write_figures
        files += write_figures(summary, out / "figures")
    files.append(out / "study.json")
    run = StudyRun(spec=spec, rows=tuple(table), columns=tuple(cols), summary=summary, computed=computed,
                   wall_time=time.perf_counter() - start, engine=engine, files=tuple(files))
    text = json.dumps(_plain(run.to_dict()), indent=2, allow_nan=False)
    tmp = out / ".study.json.tmp"
    tmp.write_text(text + "\n", encoding="utf-8")
    os.replace(tmp, out / "study.json")
    return run


def _plain(value):
    from ..jsonout import plain
    return plain(value)

