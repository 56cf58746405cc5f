"""A study's aggregates, computed once from the table: what ``study.json`` says and the figures draw.

For each quantity: the median, quartiles and range over the tasks that gave it. For each axis:
the quantity's median and quartiles over seeds (and random samples) at each grid value, one line
per combination of the other grid axes when there are at most :data:`MAX_LINES` of them (else
one line over all); for a random axis, every task's (value, quantity) pair. Histograms take
every task's value, split by the first grid axis when it has at most :data:`MAX_SPLIT` values.
"""
from __future__ import annotations

import itertools
from collections import Counter
from dataclasses import dataclass

import numpy as np

from .spec import StudySpec

__all__ = ["AxisLine", "AxisView", "LOG_QUANTITIES", "PLOTTED", "StudySummary", "summarize"]

#: Quantities the summary and figures show, in this order, when the table has them.
PLOTTED = ("sigma_S", "sigma_v", "certificate_margin", "spectral_abscissa_w", "spectral_abscissa_b",
           "decay_rate_predicted", "velocity_error", "observer_error", "position_spread", "leader_tracking_error",
           "decay_rate_simulated", "root_agents_count", "links")
#: Errors and spreads: positive numbers spanning decades, drawn on a log scale.
LOG_QUANTITIES = frozenset({"velocity_error", "observer_error", "position_spread", "leader_tracking_error"})
#: Most lines of one axis figure (combinations of the other grid axes).
MAX_LINES = 6
#: Most groups a histogram is split into.
MAX_SPLIT = 4
#: Error messages listed in the summary.
MAX_ERRORS_LISTED = 10


@dataclass(frozen=True)
class AxisLine:
    """One line of an axis figure: ``label`` (the other axes' values, or "all"), and per quantity
    the (median, q25, q75, count) arrays over the axis's values."""

    label: str
    stats: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class AxisView:
    """A quantity-against-axis view: a grid axis (``values`` and ``lines``) or a random one
    (``points``: per quantity the (x, y) arrays of every task that gave it)."""

    axis: str
    random: bool
    categorical: bool
    values: tuple
    lines: tuple[AxisLine, ...]
    points: dict[str, tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class StudySummary:
    """The aggregates of a study's table (module docstring).

    ``quantities`` are the ones the views and histograms hold (those that vary across tasks, or
    all when none does); ``overall`` has every quantity the table gives.
    """

    name: str
    quantities: tuple[str, ...]
    overall: dict[str, dict[str, float | int | None]]
    views: tuple[AxisView, ...]
    histograms: dict[str, list[tuple[str, np.ndarray]]]
    errors: tuple[tuple[int, str], ...]
    error_kinds: dict[str, int]
    timing: dict[str, dict[str, float]]
    tasks: int
    failed: int

    def to_dict(self) -> dict:
        by_axis = {}
        for view in self.views:
            if view.random:
                by_axis[view.axis] = {"random": True, "tasks": {q: int(view.points[q][0].size) for q in view.points}}
                continue
            by_axis[view.axis] = {"values": list(view.values), "lines": [
                {"label": line.label, **{q: {"median": s[0].tolist(), "q25": s[1].tolist(), "q75": s[2].tolist(),
                                           "count": s[3].astype(int).tolist()} for q, s in line.stats.items()}}
                for line in view.lines]}
        return {"quantities": self.overall, "by_axis": by_axis,
                "errors": {"count": self.failed, "kinds": self.error_kinds,
                           "first": [{"task": t, "error": e} for t, e in self.errors]},
                "timing": self.timing}


def _finite(rows: list[dict], q: str) -> np.ndarray:
    vals = [r.get(q) for r in rows]
    arr = np.array([v for v in vals if isinstance(v, (int, float)) and not isinstance(v, bool)], dtype=float)
    return arr[np.isfinite(arr)]


def _stats(arr: np.ndarray) -> tuple[float, float, float, int]:
    if arr.size == 0:
        return (np.nan, np.nan, np.nan, 0)
    q25, med, q75 = np.percentile(arr, [25, 50, 75])
    return (float(med), float(q25), float(q75), int(arr.size))


def _label(value) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def summarize(spec: StudySpec, rows: list[dict], timings: list[dict] | None = None) -> StudySummary:
    """Aggregate the table ``rows`` (one per task, sorted) of ``spec``; ``timings`` are the
    log's per-task stage times (seconds)."""
    ok = [r for r in rows if not r.get("error")]
    present = tuple(q for q in PLOTTED if _finite(ok, q).size)
    # a quantity the same in every task says nothing against an axis: the figures leave it out
    varying = tuple(q for q in present if np.ptp(_finite(ok, q)) > 0)
    quantities = varying or present
    overall = {}
    for q in present:
        arr = _finite(ok, q)
        med, q25, q75, count = _stats(arr)
        overall[q] = {"count": count, "median": med, "q25": q25, "q75": q75,
                      "min": float(arr.min()), "max": float(arr.max())}
    grid = [a for a in spec.grid_axes if a.name != "seed"]
    views = []
    for axis in spec.axes:
        if axis.name == "seed":
            continue
        categorical = not all(isinstance(v, float) for v in axis.values)
        if axis.random and axis.distribution != "choice":      # continuous draws: every task a point
            points = {}
            for q in quantities:
                pairs = [(r[axis.name], r[q]) for r in ok if isinstance(r.get(q), (int, float))
                         and not isinstance(r.get(q), bool)]
                xs = np.array([p[0] for p in pairs], dtype=float)
                ys = np.array([p[1] for p in pairs], dtype=float)
                points[q] = (xs, ys)
            views.append(AxisView(axis.name, True, False, (), (), points))
            continue
        others = [a for a in grid if a.name != axis.name]
        combos = list(itertools.product(*(a.values for a in others)))
        split = 1 < len(combos) <= MAX_LINES
        lines = []
        for combo in (combos if split else [None]):
            members = ok if combo is None else [r for r in ok if all(r.get(a.name) == v for a, v in zip(others, combo))]
            label = "all" if combo is None else ", ".join(f"{a.name} {_label(v)}" for a, v in zip(others, combo))
            stats = {}
            for q in quantities:
                cols = [_stats(_finite([r for r in members if r.get(axis.name) == value], q)) for value in axis.values]
                stats[q] = tuple(np.array(c, dtype=float) for c in zip(*cols))
            lines.append(AxisLine(label, stats))
        views.append(AxisView(axis.name, False, categorical, tuple(axis.values), tuple(lines), {}))
    histograms = {}
    first = grid[0] if grid and len(grid[0].values) <= MAX_SPLIT else None
    for q in quantities:
        if first is None:
            histograms[q] = [("all", _finite(ok, q))]
        else:
            histograms[q] = [(f"{first.name} {_label(v)}", _finite([r for r in ok if r.get(first.name) == v], q))
                             for v in first.values]
    failed_rows = [r for r in rows if r.get("error")]
    kinds = Counter(": ".join(r["error"].split(": ")[:2]) for r in failed_rows)
    timing = {}
    for stage in ("build", "check", "analyze", "simulate"):
        vals = [t[stage] for t in (timings or []) if stage in t]
        if vals:
            timing[stage] = {"total": round(float(np.sum(vals)), 4), "mean": round(float(np.mean(vals)), 6),
                             "tasks": len(vals)}
    return StudySummary(name=spec.name, quantities=quantities, overall=overall, views=tuple(views),
                        histograms=histograms,
                        errors=tuple((int(r["task"]), r["error"]) for r in failed_rows[:MAX_ERRORS_LISTED]),
                        error_kinds=dict(sorted(kinds.items())), timing=timing, tasks=len(rows),
                        failed=len(failed_rows))
