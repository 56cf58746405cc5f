"""Figures of a study, drawn from its :class:`~.summary.StudySummary` only (nothing computed here).

``by_<axis>``: one panel per quantity against that axis: the median over seeds with the
interquartile band, one line per combination of the other grid axes (or a scatter of every task
for a random axis). ``histograms``: one panel per quantity over every task. Each figure is
written as PNG (150 dpi) and SVG into ``figures/``, a folder replaced as a whole.
"""
from __future__ import annotations

import io
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from delaycons.files import OutputFolder  # noqa: E402

from .summary import LOG_QUANTITIES, AxisView, StudySummary  # noqa: E402

__all__ = ["DPI", "RC", "draw_study_figures", "write_figures"]

#: PNG resolution.
DPI = 150
#: rcParams of every study figure (deterministic SVG ids, readable sizes).
RC = {"svg.hashsalt": "delaycons-study", "figure.dpi": 100, "savefig.dpi": DPI, "font.size": 8,
      "axes.grid": True, "grid.alpha": 0.3, "axes.titlesize": 9, "legend.fontsize": 6}


def _panels(count: int):
    cols = min(4, max(1, count))
    rows = math.ceil(count / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.5 * rows), squeeze=False)
    for ax in axes.ravel()[count:]:
        ax.set_visible(False)
    return fig, axes.ravel()[:count]


def _log_ok(q: str, arrays) -> bool:
    vals = np.concatenate([a[np.isfinite(a)] for a in arrays]) if arrays else np.empty(0)
    return q in LOG_QUANTITIES and vals.size > 0 and bool(np.all(vals > 0))


def axis_figure(summary: StudySummary, view: AxisView):
    """Every quantity against ``view.axis``."""
    fig, axes = _panels(len(summary.quantities))
    for ax, q in zip(axes, summary.quantities):
        if view.random:
            xs, ys = view.points[q]
            ax.plot(xs, ys, ".", ms=3, alpha=0.6)
            logy = _log_ok(q, [ys])
        else:
            x = np.arange(len(view.values)) if view.categorical else np.asarray(view.values, dtype=float)
            for line in view.lines:
                med, q25, q75, _ = line.stats[q]
                ax.plot(x, med, "o-", ms=3, label=line.label)
                ax.fill_between(x, q25, q75, alpha=0.2)
            if view.categorical:
                ax.set_xticks(x, [str(v) for v in view.values])
            logy = _log_ok(q, [line.stats[q][0] for line in view.lines])
        if logy:
            ax.set_yscale("log")
        ax.set_title(q)
        ax.set_xlabel(view.axis)
    if not view.random and len(view.lines) > 1 and len(axes):
        axes[0].legend(loc="best")
    fig.suptitle(f"{summary.name}: quantities against {view.axis} (median, interquartile band)")
    fig.tight_layout()
    return fig


def histogram_figure(summary: StudySummary):
    """The distribution of every quantity over the study's tasks."""
    fig, axes = _panels(len(summary.quantities))
    for ax, q in zip(axes, summary.quantities):
        groups = summary.histograms[q]
        arrays = [a for _, a in groups]
        logx = _log_ok(q, arrays)
        for label, arr in groups:
            if arr.size == 0:
                continue
            data = np.log10(arr) if logx else arr
            ax.hist(data, bins=min(30, max(5, int(np.sqrt(arr.size)))), histtype="step", label=label)
        ax.set_title(f"log10 {q}" if logx else q)
        ax.set_ylabel("tasks")
    if len(summary.quantities) and len(next(iter(summary.histograms.values()))) > 1:
        axes[0].legend(loc="best")
    fig.suptitle(f"{summary.name}: distribution over tasks")
    fig.tight_layout()
    return fig


def draw_study_figures(summary: StudySummary) -> dict[str, object]:
    """Name -> matplotlib Figure (the caller closes them); none when no quantity was computed."""
    if not summary.quantities:
        return {}
    out = {}
    with plt.rc_context(RC):
        for view in summary.views:
            out[f"by_{view.axis}"] = axis_figure(summary, view)
        out["histograms"] = histogram_figure(summary)
    return out


def _encode(fig) -> tuple[bytes, bytes]:
    with plt.rc_context(RC):
        png, svg = io.BytesIO(), io.BytesIO()
        fig.savefig(png, format="png", dpi=DPI, metadata={"Software": None}, bbox_inches="tight")
        fig.savefig(svg, format="svg", metadata={"Date": None, "Creator": None}, bbox_inches="tight")
    plt.close(fig)
    return png.getvalue(), svg.getvalue()


def write_figures(summary: StudySummary, folder) -> list[Path]:
    """Draw the figures and write ``folder`` (PNG + SVG each) as a whole; return the folder."""
    figures = draw_study_figures(summary)
    out = OutputFolder(Path(folder), kind="study figures")
    building = out.open()
    try:
        for name, fig in figures.items():
            png, svg = _encode(fig)
            (building / f"{name}.png").write_bytes(png)
            (building / f"{name}.svg").write_bytes(svg)
    except BaseException:
        for fig in figures.values():
            plt.close(fig)
        out.discard()
        raise
    out.commit()
    return [Path(folder)]
