"""`delaycons report [FILE ...] [--out DIR]`: the verification report, written as a whole set.

Order of work: load and validate every file (a :class:`~reports.load.ScenarioError` propagates
before anything is computed or written), verify each scenario, render into a temporary sibling
of DIR, then swap it into place. On any failure DIR is left as it was.
"""
from __future__ import annotations

import datetime
import os
import shutil
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

from .load import builtin_path, load_scenario
from .render import checks_table_text, render_report
from .verify import Expectations, read_header, verify

__all__ = ["DEFAULT_SCENARIOS", "OutputDirError", "generated_line", "run_report"]

#: What a report folder holds; an existing DIR with anything else in it is never replaced.
REPORT_ENTRIES = frozenset({"report.md", "report.html", "checks.json", "figures"})


class OutputDirError(ValueError):
    """--out names a folder the report must not replace (a file, the working folder, or a
    folder holding files that are not a delaycons report)."""


def _check_output_dir(out_dir: Path) -> None:
    if not out_dir.exists():
        return
    if not out_dir.is_dir():
        raise OutputDirError(f"{out_dir} exists and is not a directory")
    resolved, cwd = out_dir.resolve(), Path.cwd().resolve()
    if resolved == cwd or resolved in cwd.parents:
        raise OutputDirError(f"{out_dir} is the working folder or contains it; name a report folder inside it")
    foreign = sorted(p.name for p in out_dir.iterdir() if p.name not in REPORT_ENTRIES)
    if foreign:
        raise OutputDirError(f"{out_dir} holds {foreign[0]!r}, which is not part of a delaycons report; "
                             "the report replaces its folder as a whole, so choose a new or empty folder")

#: The scenarios of a report without FILE arguments: the paper's Section V, both cases.
DEFAULT_SCENARIOS = ("paper-leaderless", "paper-leader")


def generated_line(today: datetime.date | None = None) -> str:
    """The single line of a report that changes between runs: the date and the toolkit's version."""
    try:
        from importlib.metadata import version
        ver = version("delaycons")
    except Exception:  # noqa: BLE001 - not installed as a distribution (running from a checkout)
        ver = "unknown (source checkout)"
    today = datetime.date.today() if today is None else today
    return f"Generated on {today.isoformat()} by delaycons {ver}."


def _swap_into_place(built: Path, target: Path) -> None:
    """Replace ``target`` by ``built`` (both in one parent directory) as a whole."""
    if not target.exists():
        os.replace(built, target)
        return
    old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old-", dir=target.parent))
    old.rmdir()
    os.replace(target, old)
    try:
        os.replace(built, target)
    except BaseException:
        os.replace(old, target)
        raise
    shutil.rmtree(old, ignore_errors=True)


def run_report(files: Sequence, out_dir, *, progress: bool = True, expectations: Expectations | None = None,
               k: int = 10, generated: str | None = None, stdout=None) -> int:
    """Build the verification report of ``files`` (default: the paper's scenarios) into ``out_dir``.

    Parameters
    ----------
    files : sequence of path
        Scenario files (YAML or JSON); empty for :data:`DEFAULT_SCENARIOS`.
    out_dir : path
        Receives report.md, report.html, checks.json and figures/ as a whole set: the set is
        built in a temporary sibling directory and swapped in; on failure ``out_dir`` is untouched.
        An existing ``out_dir`` is replaced entirely, so it must hold nothing but an earlier
        report (else :class:`OutputDirError`, before any work).
    progress : bool
        Step lines and tqdm bars on stderr.
    expectations : Expectations, optional
        Tolerances and expected values of the checks (see :class:`reports.verify.Expectations`);
        e.g. ``Expectations(paper_vbar={"small": (9.0, 9.0)})`` injects a wrong expectation.
    k : int
        Rightmost characteristic roots per subsystem.
    generated : str, optional
        The date/version line (default :func:`generated_line`); fix it to compare two runs.
    stdout : file, optional
        Where the checks table is printed (default sys.stdout).

    Returns
    -------
    int
        0 when every check passes, 1 when any fails.

    Raises
    ------
    reports.load.ScenarioError
        A file cannot be used (the CLI prints it and exits with status 2); raised before
        anything is computed or written.
    """
    paths = [Path(f) for f in files] if files else [builtin_path(name) for name in DEFAULT_SCENARIOS]
    loaded = [(load_scenario(p), read_header(p)) for p in paths]     # every file first
    out_dir = Path(out_dir)
    _check_output_dir(out_dir)
    verifications = []
    for i, (scenario, header) in enumerate(loaded, 1):
        if progress:
            print(f"[delaycons report] scenario {i}/{len(loaded)}: {scenario.name}", file=sys.stderr, flush=True)
        verifications.append(verify(scenario, header=header, expectations=expectations, k=k, progress=progress))

    parent = out_dir.resolve().parent
    parent.mkdir(parents=True, exist_ok=True)
    building = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.building-", dir=parent))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(building, 0o777 & ~umask)      # mkdtemp makes it 0700; the report is an ordinary folder
    try:
        if progress:
            print(f"[delaycons report] rendering figures and pages into {out_dir}", file=sys.stderr, flush=True)
        render_report(verifications, building, generated=generated_line() if generated is None else generated)
        _swap_into_place(building, out_dir.resolve())
    except BaseException:
        shutil.rmtree(building, ignore_errors=True)
        raise
    out = sys.stdout if stdout is None else stdout
    out.write(checks_table_text(verifications))
    ok = all(v.passed for v in verifications)
    failed = sum(not c.passed for v in verifications for c in v.checks)
    out.write(f"{'all checks pass' if ok else f'{failed} check(s) FAIL'}; report in {out_dir}/report.html\n")
    return 0 if ok else 1
