"""The study's results: an append-only log while it runs, sorted tables when it ends.

``results.jsonl`` is the log: one JSON object per finished task, appended as the task's call
returns, flushed and fsync'd, so that a study killed at any moment loses at most the line being
written. Reading it back drops an unfinished last line (the one a kill cut), and refuses a
damaged line elsewhere. ``results.csv`` and ``results.parquet`` (with pyarrow) are regenerated
from the log, sorted by task, with a fixed column order: the identity columns, the axes,
``error``, then the quantities in :data:`QUANTITIES` order (vectors as ``name_1``, ``name_2``, ...).
"""
from __future__ import annotations

import csv
import json
import os
import re
import tempfile
from pathlib import Path

__all__ = ["IDENTITY", "QUANTITIES", "ResultsLog", "columns", "write_tables"]

#: The columns before the axes.
IDENTITY = ("task", "point", "repeat", "seed")
#: Quantity names in table order: check, analyze, simulate (vectors are expanded by component).
QUANTITIES = ("agents", "links", "spanning_tree", "root_agents_count", "conditions_hold", "leader_spanning_tree",
              "sigma_S", "sigma_v", "vbar", "consensus_velocity",
              "certificate_holds", "certificate_margin", "spectral_abscissa_w", "spectral_abscissa_b",
              "decay_rate_predicted",
              "duration", "vbar_predicted", "velocity_error", "observer_error", "position_spread",
              "leader_tracking_error", "decay_rate_simulated")
#: Keys of a log line that are not table columns.
LOG_ONLY = ("timing",)


class LogError(ValueError):
    """A results log that cannot be read (a damaged line that is not the last)."""


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


class ResultsLog:
    """The append-only JSON Lines log ``path`` of finished tasks."""

    def __init__(self, path):
        self.path = Path(path)

    def read(self) -> dict[int, dict]:
        """Task index -> row of every finished task; repairs a last line cut by a kill."""
        if not self.path.exists():
            return {}
        raw = self.path.read_bytes()
        rows: dict[int, dict] = {}
        lines = raw.split(b"\n")
        complete, tail = lines[:-1], lines[-1]
        for number, line in enumerate(complete, start=1):
            if not line.strip():
                continue
            try:
                row = json.loads(line)
                rows[int(row["task"])] = row
            except (ValueError, KeyError, TypeError):
                if number == len(complete) and not tail:
                    # the last line of a log whose writer died inside the line's write
                    self._truncate(len(raw) - len(line) - 1)
                    break
                raise LogError(f"{self.path}: line {number} is damaged; move the folder aside and rerun") from None
        if tail:
            self._truncate(len(raw) - len(tail))          # an unfinished last line
        return rows

    def _truncate(self, size: int) -> None:
        with open(self.path, "r+b") as fh:
            fh.truncate(size)
            fh.flush()
            os.fsync(fh.fileno())

    def append(self, rows: list[dict]) -> None:
        """Append ``rows`` as lines, then flush and fsync (one write per call)."""
        if not rows:
            return
        text = "".join(json.dumps(row, allow_nan=False, separators=(",", ":")) + "\n" for row in rows)
        new = not self.path.exists()
        with open(self.path, "a", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        if new:
            _fsync_dir(self.path.parent)


_COMPONENT = re.compile(r"^(.*)_(\d+)$")


def columns(rows: list[dict], axes: tuple[str, ...]) -> list[str]:
    """The table's columns: identity, axes, ``error``, then every quantity present in any row,
    in :data:`QUANTITIES` order (vector components in index order). Unknown keys go last, sorted."""
    present = set().union(*(row.keys() for row in rows)) if rows else set()
    present -= set(IDENTITY) | set(axes) | {"error"} | set(LOG_ONLY)
    # a seed axis is the identity column ``seed`` itself (the task's seed is the axis value)
    out = list(IDENTITY) + [a for a in axes if a not in IDENTITY] + ["error"]
    placed = set()
    for name in QUANTITIES:
        if name in present:
            out.append(name)
            placed.add(name)
        parts = sorted((int(m.group(2)), key) for key in present
                       if (m := _COMPONENT.match(key)) and m.group(1) == name)
        for _, key in parts:
            out.append(key)
            placed.add(key)
    out.extend(sorted(present - placed))
    return out


def _atomic(path: Path, write) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    os.close(fd)
    try:
        write(tmp)
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(tmp, 0o666 & ~mask)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return str(value)


def write_tables(rows: list[dict], cols: list[str], folder) -> list[Path]:
    """Write ``results.csv`` (and ``results.parquet`` when pyarrow is installed) of ``rows``
    (sorted by task) into ``folder``, each atomically; return the paths written."""
    folder = Path(folder)
    rows = sorted(rows, key=lambda r: r["task"])
    written = []

    def csv_writer(tmp):
        with open(tmp, "w", newline="", encoding="utf-8") as fh:
            out = csv.writer(fh, lineterminator="\n")
            out.writerow(cols)
            for row in rows:
                out.writerow([_cell(row.get(c)) for c in cols])

    _atomic(folder / "results.csv", csv_writer)
    written.append(folder / "results.csv")
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return written
    table = pa.table({c: [row.get(c) for row in rows] for c in cols})
    _atomic(folder / "results.parquet", lambda tmp: pq.write_table(table, tmp))
    written.append(folder / "results.parquet")
    return written
