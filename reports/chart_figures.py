"""Stability charts drawn and written: a :class:`~delaycons.analysis.charts.StabilityChart` in,
PNG, SVG, CSV and JSON out, as one set in one folder (:class:`delaycons.files.OutputFolder`:
built aside and swapped in, with a manifest; an existing folder is replaced only when it is an
earlier chart, unchanged). Nothing here computes a root.
"""
from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from delaycons.files import OutputFolder

from .jsonout import plain

__all__ = ["CHART_FILES", "CHART_KIND", "chart_figure", "chart_folder", "write_chart"]

#: The files of a chart folder (beside the folder's manifest.json).
CHART_FILES = ("chart.png", "chart.svg", "chart.csv", "chart.json")
#: The folder kind in the manifest: only an earlier chart is ever replaced.
CHART_KIND = "stability chart"
#: Resolution of the PNG.
PNG_DPI = 160


def chart_figure(chart):
    """The matplotlib Figure of a chart: spectral abscissa as colour (diverging at 0), the
    stability boundary, the exact boundary points, the margin curve s*(other axis), the file's
    operating point and the margin there."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import TwoSlopeNorm

    xs, ys, z = chart.x.values, chart.y.values, np.asarray(chart.abscissa, dtype=float)
    finite = z[np.isfinite(z)]
    lo = float(min(finite.min(), -1e-3)) if finite.size else -1.0
    hi = float(max(finite.max(), 1e-3)) if finite.size else 1.0
    fig, ax = plt.subplots(figsize=(8.0, 5.6), constrained_layout=True)
    mesh = ax.pcolormesh(xs, ys, z, shading="nearest", cmap="RdBu_r", norm=TwoSlopeNorm(vmin=lo, vcenter=0.0, vmax=hi))
    bar = fig.colorbar(mesh, ax=ax)
    bar.set_label("spectral abscissa without the structural zeros (1/s)")
    handles = []
    if np.any(chart.stable) and np.any(~chart.stable) and np.all(np.isfinite(z)):
        # the abscissa is continuous, so its zero level (interpolated between grid points) is the
        # boundary; the exact crossing points below lie on it
        ax.contour(xs, ys, z, levels=[0.0], colors="k", linewidths=1.2)
        handles.append(plt.Line2D([], [], color="k", lw=1.2, label="stability boundary (abscissa = 0)"))
    if chart.boundary:
        bx, by = zip(*chart.boundary)
        h = ax.scatter(bx, by, s=6, c="k", marker="o", zorder=3, label="boundary points (exact crossings)"
                       if chart.continuation_axis == "delay-scale" else "boundary points (refined)")
        handles.append(h)
    if chart.margin_curve is not None and np.any(np.isfinite(chart.margin_curve)):
        other = ys if chart.x.name == "delay-scale" else xs
        curve = np.asarray(chart.margin_curve)
        if chart.x.name == "delay-scale":
            (h,) = ax.plot(curve, other, ls="--", color="gold", lw=1.5, label="margin s* (first loss of consensus)")
        else:
            (h,) = ax.plot(other, curve, ls="--", color="gold", lw=1.5, label="margin s* (first loss of consensus)")
        handles.append(h)
    op = chart.operating_point
    ox, oy = op.get(chart.x.name), op.get(chart.y.name)
    if ox is not None and oy is not None:
        h = ax.scatter([ox], [oy], marker="*", s=160, c="lime", edgecolors="k", zorder=4,
                       label=f"file's operating point ({chart.x.name} {ox:g}, {chart.y.name} {oy:g})")
        handles.append(h)
    m = chart.operating_margin
    if m is not None and m.delay_scale_margin is not None and "delay-scale" in (chart.x.name, chart.y.name):
        other_name = chart.y.name if chart.x.name == "delay-scale" else chart.x.name
        ov = op.get(other_name)
        pt = (m.delay_scale_margin, ov) if chart.x.name == "delay-scale" else (ov, m.delay_scale_margin)
        h = ax.scatter([pt[0]], [pt[1]], marker="X", s=90, c="gold", edgecolors="k", zorder=4,
                       label=f"margin at the operating point: s* = {m.delay_scale_margin:.4g}")
        handles.append(h)
    ax.set_xlabel(_axis_label(chart.x.name))
    ax.set_ylabel(_axis_label(chart.y.name))
    title = f"{chart.network_name}: {chart.protocol.title}"
    if chart.delay_independent:
        title += "\ndelay-independent (proof: Gershgorin certificate)"
    elif m is not None and m.delay_scale_margin is None and m.stable_at_zero and m.margin_beyond:
        title += f"\nno loss of consensus up to delay scale {m.max_scale:g}"
    ax.set_title(title, fontsize=10)
    if handles:
        ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2, fontsize=8, frameon=False)
    return fig


def _axis_label(name: str) -> str:
    return {"delay-scale": "delay scale s (every delay x s)", "gain": "gain (every weight x gain)",
            "beta": "beta (velocity gain)", "k": "k (Remark 3 sliding gain)"}.get(name, name)


def chart_folder(out_dir) -> OutputFolder:
    """The output folder of a chart, checked now (before any work): a new or empty folder, or an
    earlier chart that nobody changed (else OutputFolderError)."""
    return OutputFolder(out_dir, kind=CHART_KIND)


def write_chart(chart, out_dir, *, folder: OutputFolder | None = None) -> list[Path]:
    """Write chart.png (PNG_DPI), chart.svg, chart.csv and chart.json into ``out_dir`` as one set
    (``folder``: the one :func:`chart_folder` checked before the work). Returns their paths."""
    import matplotlib.pyplot as plt
    out_dir = Path(out_dir)
    folder = chart_folder(out_dir) if folder is None else folder
    with folder as building:
        fig = chart_figure(chart)
        try:
            fig.savefig(building / "chart.png", dpi=PNG_DPI)
            fig.savefig(building / "chart.svg")
        finally:
            plt.close(fig)
        with open(building / "chart.csv", "w", newline="", encoding="utf-8") as fh:
            writer = csv.writer(fh)
            writer.writerow([chart.x.name, chart.y.name, "spectral_abscissa", "unstable_roots", "stable"])
            for xv, yv, a, u, st in chart.grid_rows():
                writer.writerow([repr(xv), repr(yv), repr(a), u, int(st)])
        (building / "chart.json").write_text(json.dumps(plain(chart.to_dict()), indent=1, allow_nan=False) + "\n",
                                             encoding="utf-8")
    return [out_dir / name for name in CHART_FILES]
