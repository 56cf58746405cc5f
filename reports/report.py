"""`delaycons report [FILE ...] [--out DIR]`: the verification report, written as a whole set.

Order of work: load and validate every file (a :class:`~reports.load.ScenarioError` propagates
before anything is computed or written), verify each scenario, render into a temporary sibling
of DIR, then swap it into place. On any failure DIR is left as it was.
"""
from __future__ import annotations

import datetime
import sys
from collections.abc import Sequence
from pathlib import Path

from delaycons.analysis.claims import Verdict
from delaycons.files import OutputFolder, OutputFolderError

from .load import builtin_path, load_scenario
from .render import checks_table_text, render_report
from .verify import Expectations, read_header, verify

__all__ = ["DEFAULT_SCENARIOS", "OutputDirError", "generated_line", "run_report"]

#: --out names a folder the report must not replace (a file, the working folder, a folder
#: holding anything an earlier report did not write, or one that cannot be written).
OutputDirError = OutputFolderError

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


def run_report(files: Sequence, out_dir, *, progress: bool = True, expectations: Expectations | None = None,
               k: int = 10, generated: str | None = None, stdout=None, duration: float | str | None = None) -> int:
    """Build the verification report of ``files`` (default: the paper's scenarios) into ``out_dir``.

    Parameters
    ----------
    files : sequence of path
        Scenario files (YAML or JSON); empty for :data:`DEFAULT_SCENARIOS`.
    out_dir : path
        Receives report.md, report.html, checks.json, figures/ and manifest.json as a whole set:
        the set is built in a hidden sibling folder and swapped in; on failure ``out_dir`` is
        untouched. An existing ``out_dir`` is replaced entirely, so it must hold exactly an
        earlier report, as its manifest lists it (else :class:`OutputDirError`, before any work,
        and again just before the swap).
    progress : bool
        Step lines and tqdm bars on stderr.
    expectations : Expectations, optional
        Decision level and expected values of the checks (see :class:`reports.verify.Expectations`);
        e.g. ``Expectations(paper_vbar={"small": (9.0, 9.0)})`` injects a wrong expectation.
    duration : float or "auto", optional
        Overrides every scenario's simulated time (:func:`reports.verify.resolve_duration`).
    k : int
        Rightmost characteristic roots per subsystem.
    generated : str, optional
        The date/version line (default :func:`generated_line`); fix it to compare two runs.
    stdout : file, optional
        Where the checks table is printed (default sys.stdout).

    Returns
    -------
    int
        0 when every check passes, 1 when any is FAIL or INCONCLUSIVE.

    Raises
    ------
    reports.load.ScenarioError
        A file cannot be used (the CLI prints it and exits with status 2); raised before
        anything is computed or written.
    """
    paths = [Path(f) for f in files] if files else [builtin_path(name) for name in DEFAULT_SCENARIOS]
    loaded = [(load_scenario(p), read_header(p)) for p in paths]     # every file first
    out_dir = Path(out_dir)
    folder = OutputFolder(out_dir, kind="report")       # refuses a folder it must not replace
    building = folder.open()                            # a write problem shows before the work
    try:
        verifications = []
        for i, (scenario, header) in enumerate(loaded, 1):
            if progress:
                print(f"[delaycons report] scenario {i}/{len(loaded)}: {scenario.name}", file=sys.stderr, flush=True)
            verifications.append(verify(scenario, header=header, expectations=expectations, k=k, progress=progress,
                                        duration=duration))
        if progress:
            print(f"[delaycons report] rendering figures and pages into {out_dir}", file=sys.stderr, flush=True)
        render_report(verifications, building, generated=generated_line() if generated is None else generated)
        folder.commit()
    except BaseException:
        folder.discard()
        raise
    out = sys.stdout if stdout is None else stdout
    out.write(checks_table_text(verifications))
    ok = all(v.passed for v in verifications)
    counts = {verdict: sum(c.verdict is verdict for v in verifications for c in v.checks) for verdict in Verdict}
    summary = ", ".join(f"{n} {verdict.value}" for verdict, n in counts.items() if n)
    out.write(f"{'all checks pass' if ok else 'not all checks pass'} ({summary}); report in {out_dir}/report.html\n")
    return 0 if ok else 1
