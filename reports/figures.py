"""Figures of a verification report, drawn from a :class:`reports.verify.Verification` only.

Nothing here computes a result: every plotted number is a field of the verification (roots,
sweeps, trajectories). Matplotlib runs on the Agg backend; :func:`encode` writes PNG and SVG
bytes that do not change between runs (fixed SVG hash salt, no dates or software tags).
"""
from __future__ import annotations

import io
from collections.abc import Mapping

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import networkx as nx  # noqa: E402
import numpy as np  # noqa: E402

from .verify import Verification  # noqa: E402

__all__ = ["FIGURES", "draw_figures", "encode", "RC"]

#: rcParams used for every figure (deterministic SVG ids, readable sizes).
RC = {"svg.hashsalt": "delaycons", "figure.dpi": 100, "savefig.dpi": 160, "font.size": 9,
      "axes.grid": True, "grid.alpha": 0.3, "axes.titlesize": 10, "legend.fontsize": 7}

_MAX_LABELLED_AGENTS = 30
_MAX_LINES = 40


def _agents_to_plot(n: int) -> np.ndarray:
    return np.arange(n) if n <= _MAX_LINES else np.unique(np.linspace(0, n - 1, _MAX_LINES).astype(int))


def network_figure(v: Verification):
    """Agents 1..n on a circle, the leader (vertex 0) outside; arrows j -> i with w/b/T labels."""
    net = v.scenario.network
    n = net.n
    g = nx.DiGraph()
    g.add_nodes_from(range(1, n + 1))
    edges = [(int(j) + 1, int(i) + 1) for i, j in zip(net.to, net.frm)]
    g.add_edges_from(edges)
    lead_edges = []
    if net.leader is not None:
        g.add_node(0)
        lead_edges = [(0, int(i) + 1) for i in net.leader.to]
        g.add_edges_from(lead_edges)
    if n <= 200:
        # Kamada-Kawai on the undirected graph: deterministic (circular start), few crossings
        pos = nx.kamada_kawai_layout(g.to_undirected())
    else:
        pos = nx.circular_layout(g)
    pos = {k: np.asarray(p, dtype=float) for k, p in pos.items()}
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    small = n <= _MAX_LABELLED_AGENTS
    size = 520 if small else 60
    nx.draw_networkx_nodes(g, pos, nodelist=list(range(1, n + 1)), node_color="#cfe2f3", edgecolors="#1f4e79",
                           node_size=size, ax=ax)
    if net.leader is not None:
        nx.draw_networkx_nodes(g, pos, nodelist=[0], node_color="#f4cccc", edgecolors="#990000",
                               node_size=size * 1.3, node_shape="s", ax=ax)
    if small:
        nx.draw_networkx_labels(g, pos, labels={k: str(k) for k in g.nodes}, font_size=9, ax=ax)
    rad = 0.18
    nx.draw_networkx_edges(g, pos, edgelist=edges, connectionstyle=f"arc3,rad={rad}", arrowstyle="-|>",
                           arrowsize=12, node_size=size, edge_color="#444444", ax=ax)
    if lead_edges:
        nx.draw_networkx_edges(g, pos, edgelist=lead_edges, connectionstyle=f"arc3,rad={rad}", arrowstyle="-|>",
                               arrowsize=12, node_size=size * 1.3, edge_color="#990000", style="dashed", ax=ax)
    labels = [((j, i), (net.w[e], net.b[e], net.delay[e])) for e, (j, i) in enumerate(edges)]
    if net.leader is not None:
        labels += [((0, int(i) + 1), (w, b, d)) for i, w, b, d in
                   zip(net.leader.to, net.leader.w, net.leader.b, net.leader.delay)]
    values = {lab for _, lab in labels}
    uniform = len(values) == 1
    if small and net.num_edges <= 60 and not uniform:
        for (a, b_), (w, b, d) in labels:
            p1, p2 = pos[a], pos[b_]
            dx, dy = p2 - p1
            mid = 0.5 * (p1 + p2) + 0.5 * rad * np.array([dy, -dx])   # midpoint of matplotlib's arc3 curve
            ax.text(mid[0], mid[1], f"w={w:g}, b={b:g}\nT={d:g}", fontsize=6, ha="center", va="center",
                    color="#990000" if a == 0 else "#222222",
                    bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.8))
    title = f"{v.name}: {n} agents, {net.num_edges} links (arrow j -> i: agent i receives from j)"
    if uniform:
        w, b, d = values.pop()
        title += f"\nevery link: w = {w:g}, b = {b:g}, T = {d:g} s"
    if net.leader is not None:
        title += "\nleader = vertex 0 (square), dashed links"
    ax.set_title(title)
    ax.set_axis_off()
    ax.set_aspect("equal")
    ax.margins(0.12)
    return fig


def spectrum_figure(v: Verification):
    """Rightmost roots of both subsystems in the complex plane, the zero root and the certificate."""
    a = v.analysis
    fig, ax = plt.subplots(figsize=(6.4, 5.0))
    styles = {"w": dict(marker="o", color="#1f77b4", label="roots of det M(p), eq. (15) (W)"),
              "b": dict(marker="x", color="#d62728", label="roots of the observer, eq. (4) (B)")}
    xs = [0.0]
    ys = [0.0]
    for which, st in styles.items():
        r = a.roots[which].roots
        nz = r[r != 0]
        if st["marker"] == "o":
            ax.scatter(nz.real, nz.imag, s=36, facecolors="none", edgecolors=st["color"], marker="o",
                       label=st["label"], zorder=3)
        else:
            ax.scatter(nz.real, nz.imag, s=36, color=st["color"], marker=st["marker"], label=st["label"], zorder=3)
        xs += list(nz.real)
        ys += list(nz.imag)
        sa = a.roots[which].spectral_abscissa
        if np.isfinite(sa):
            ax.axvline(sa, color=st["color"], ls=":", lw=1)
    if any(z.present for z in a.zero_roots.values()):
        ax.scatter([0], [0], marker="*", s=160, color="#2ca02c", zorder=4,
                   label="zero root (simple)" if all(z.simple for z in a.zero_roots.values() if z.present)
                   else "zero root")
    xmin = min(xs) * 1.1 - 0.2
    ymax = max(1.0, max(abs(np.array(ys)))) * 1.15
    xmax = max(0.25 * abs(xmin), 0.5)
    holds = all(c.holds for c in a.certificates.values())
    margins = ", ".join(f"{w}: {c.margin:.3g}" for w, c in a.certificates.items())
    ax.axvspan(0, xmax, color="#2ca02c" if holds else "#d62728", alpha=0.10,
               label=("Re p >= 0: Gershgorin certificate, no root but 0 for any delays"
                      if holds else "Re p >= 0: Gershgorin certificate does NOT hold")
               + f" (margin at |p| = 1: {margins})")
    ax.axvline(0, color="k", lw=0.8)
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(-ymax, ymax)
    ax.set_xlabel("Re p (1/s)")
    ax.set_ylabel("Im p (rad/s)")
    sa = ", ".join(f"{w}: {r.spectral_abscissa:.4g}" for w, r in a.roots.items())
    ax.set_title(f"{v.name}: {a.k} rightmost characteristic roots per subsystem"
                 f"{' (grounded by the leader)' if a.leader else ''}\nspectral abscissa (dotted) {sa}")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=1, frameon=False)
    return fig


def sweep_figure(v: Verification):
    """Log-log ||jw G(jw) - sigma 1 gamma^T|| for W and B, and the observer's v̄ recovery error."""
    a = v.analysis
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    colors = {"w": "#1f77b4", "b": "#d62728"}
    for which, sw in a.sweeps.items():
        if sw is None:
            continue
        target = "0 (grounded)" if a.leader else f"σ 1 γ_{which}ᵀ"
        ax.loglog(sw.omega, sw.error, color=colors[which],
                  label=f"‖jωG_{which}(jω) − {target}‖ (slope {sw.slope:.2f}; extrapolated {sw.error_extrapolated:.1e})")
    ob = v.observer_sweep
    if ob is not None:
        target = "q̇_L" if a.leader else "v̄"
        ax.loglog(ob.omega, ob.error, color="#2ca02c", ls="--",
                  label=f"observer: max |jωV(jω) − {target}|, V = G_b v(0) (final value theorem)")
    if a.vbar_frequency is not None:
        how = ("Neville extrapolation to ω = 0" if a.vbar_frequency.extrapolation_method == "neville"
               else f"the mean of pV(p) on |p| = {a.vbar_frequency.extrapolation_omega[0]:.2g}")
        ax.plot([], [], " ", label=f"v̄ by {how}: differs from eq. (5) by {a.vbar_frequency.difference:.1e}")
    ax.set_xlabel("ω (rad/s)")
    ax.set_ylabel("error")
    ax.set_title(f"{v.name}: frequency-domain limits with the exact delays (error ∝ ω as ω → 0)")
    if ax.get_legend_handles_labels()[1]:
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=1, frameon=False)
    else:                   # no spanning tree: Lemma 1 fails and no limit exists to sweep
        ax.text(0.5, 0.5, "no frequency-domain limit: the conditions of Lemma 1 do not hold",
                transform=ax.transAxes, ha="center", va="center")
    return fig


def _diverged(v: Verification, run_index: int = 0):
    """A figure that says the run diverged (and why), or None when the run has a result."""
    run = v.runs[run_index]
    if run.result is not None:
        return None
    fig, ax = plt.subplots(figsize=(6.4, 1.6))
    ax.set_axis_off()
    ax.text(0.5, 0.5, f"{run.label} run diverged:\n{run.diverged}", ha="center", va="center", wrap=True,
            fontsize=8, color="#8a1010", transform=ax.transAxes)
    return fig


def _time_axes(ax, title, ylabel):
    ax.set_title(title)
    ax.set_xlabel("t (s)")
    ax.set_ylabel(ylabel)


def _leader_q(v: Verification, t: np.ndarray) -> np.ndarray | None:
    ld = v.scenario.network.leader
    if ld is None:
        return None
    return np.asarray(ld.position)[None, :] + t[:, None] * np.asarray(ld.velocity)[None, :]


def _agent_lines(ax, t, x, idx):
    cmap = plt.get_cmap("tab10")
    for c, i in enumerate(idx):
        ax.plot(t, x[:, i], lw=1.1, color=cmap(c % 10), label=f"agent {i + 1}")


def positions_first_figure(v: Verification):
    """Like the paper's Fig. 2 (leaderless) / Fig. 4 (leader): q_i1(t)."""
    if (fig := _diverged(v)) is not None:
        return fig
    s = v.simulation
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    _agent_lines(ax, s.t, s.q[:, :, 0], _agents_to_plot(s.n))
    ql = _leader_q(v, s.t)
    if ql is not None:
        ax.plot(s.t, ql[:, 0], "k--", lw=1.2, label="leader q_L1")
    _time_axes(ax, f"{v.name}: positions, first coordinate q_i1 (paper Fig. {4 if v.leader else 2})", "q_i1 (rad)")
    ax.legend(ncol=2, loc="best")
    return fig


def velocities_first_figure(v: Verification):
    """Like the paper's Fig. 3 (leaderless) / Fig. 5 (leader): q̇_i1(t) and the predicted value."""
    if (fig := _diverged(v)) is not None:
        return fig
    s = v.simulation
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    _agent_lines(ax, s.t, s.qdot[:, :, 0], _agents_to_plot(s.n))
    if v.predicted_velocity is not None:
        ax.axhline(v.predicted_velocity[0], color="k", ls="--", lw=1.2,
                   label=("q̇_L1" if v.leader else "v̄_1 (eq. 5)") + f" = {v.predicted_velocity[0]:.4f}")
    _time_axes(ax, f"{v.name}: velocities, first coordinate q̇_i1 (paper Fig. {5 if v.leader else 3})",
               "q̇_i1 (rad/s)")
    ax.legend(ncol=2, loc="best")
    return fig


def _all_coordinates(v: Verification, s, title):
    m = s.dof
    fig, axes = plt.subplots(2, m, figsize=(6.4 if m <= 2 else 3.2 * m, 5.6), squeeze=False, sharex=True)
    idx = _agents_to_plot(s.n)
    ql = _leader_q(v, s.t)
    for k in range(m):
        _agent_lines(axes[0, k], s.t, s.q[:, :, k], idx)
        _agent_lines(axes[1, k], s.t, s.qdot[:, :, k], idx)
        if ql is not None:
            axes[0, k].plot(s.t, ql[:, k], "k--", lw=1.0, label="q_L")
        if v.predicted_velocity is not None:
            axes[1, k].axhline(v.predicted_velocity[k], color="k", ls="--", lw=1.0, label="predicted")
        axes[0, k].set_title(f"q_i{k + 1}")
        axes[1, k].set_title(f"q̇_i{k + 1}")
        axes[1, k].set_xlabel("t (s)")
    axes[0, 0].legend(ncol=2, fontsize=6)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def all_coordinates_figure(v: Verification):
    if (fig := _diverged(v)) is not None:
        return fig
    return _all_coordinates(v, v.simulation, f"{v.name}: all coordinates ({v.simulation.settings.mode} run)")


def remark3_figure(v: Verification):
    if (fig := _diverged(v, 1)) is not None:
        return fig
    return _all_coordinates(v, v.remark3,
                            f"{v.name}: Remark 3 run, double integrators ({v.remark3.settings.mode} mode)")


def observer_figure(v: Verification):
    """The observer states v_i,k(t) (eq. 4 / 21) with the predicted limit."""
    if (fig := _diverged(v)) is not None:
        return fig
    s = v.simulation
    m = s.dof
    fig, axes = plt.subplots(1, m, figsize=(6.4 if m <= 2 else 3.2 * m, 3.4), squeeze=False)
    idx = _agents_to_plot(s.n)
    for k in range(m):
        ax = axes[0, k]
        _agent_lines(ax, s.t, s.v[:, :, k], idx)
        if v.predicted_velocity is not None:
            ax.axhline(v.predicted_velocity[k], color="k", ls="--", lw=1.0, label="predicted")
        _time_axes(ax, f"v_i{k + 1}", "")
    axes[0, 0].legend(ncol=2, fontsize=6)
    fig.suptitle(f"{v.name}: observer signals v_i (eq. {21 if v.leader else 4})", fontsize=10)
    fig.tight_layout()
    return fig


_CLAIM_STYLE = {"observer": ("observer max |v_i − target|", "#2ca02c"),
                "velocity": ("velocities max |q̇_i − target|", "#1f77b4"),
                "position": ("positions: disagreement", "#9467bd")}


def convergence_figure(v: Verification):
    """Each judged error of both runs, its decision level (dashed) and, for a linear loop, the
    predicted rate's envelope (dotted): what the verdicts were read from."""
    fig, axes = plt.subplots(1, 2, figsize=(9.6, 3.9), sharey=True)
    for ax, run in zip(axes, v.runs):
        title = f"{run.label} run ({run.scenario.simulation.mode})"
        if run.result is None or not run.errors:
            ax.set_axis_off()
            ax.text(0.5, 0.5, f"{title}:\n" + (f"diverged: {run.diverged}" if run.result is None
                                               else "no predicted velocity"),
                    ha="center", va="center", fontsize=8, wrap=True, transform=ax.transAxes)
            continue
        t = run.result.t
        for key, (label, color) in _CLAIM_STYLE.items():
            e = run.errors[key]
            c = run.convergence[key]
            if key == "position" and v.leader:
                label = "positions max |q_i − q_L|"
            ax.semilogy(t, np.maximum(e, 1e-300), color=color, lw=1.1, label=f"{label}: {c.verdict.value}")
            ax.axhline(c.level, color=color, ls="--", lw=0.8)
            if c.rate_predicted is not None and np.isfinite(c.rate_predicted):
                t0 = 0.25 * t[-1]
                i0 = int(np.searchsorted(t, t0))
                ax.semilogy(t[i0:], e[i0] * np.exp(-c.rate_predicted * (t[i0:] - t[i0])), color=color, ls=":", lw=1.0)
        ax.set_ylim(bottom=max(np.finfo(float).eps, ax.get_ylim()[0]))
        _time_axes(ax, title, "error")
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.18), ncol=1, frameon=False)
    fig.suptitle(f"{v.name}: errors against their decision levels (dashed) and predicted rates (dotted)",
                 fontsize=10)
    return fig


def disagreement_figure(v: Verification):
    """The position disagreement max_k (max_i q_i,k - min_i q_i,k) (or |q_i - q_L|) over time, both runs."""
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    any_line = False
    for run, color in zip(v.runs, ("#1f77b4", "#ff7f0e")):
        if run.result is None:
            continue
        r = run.result
        if r.leader_q is not None:
            e = np.abs(r.q - r.leader_q[:, None, :]).max(axis=(1, 2))
        else:
            e = (r.q.max(axis=1) - r.q.min(axis=1)).max(axis=1)
        ax.semilogy(r.t, np.maximum(e, 1e-300), color=color, lw=1.1, label=f"{run.label} run")
        any_line = True
    what = "max_i,k |q_i,k − q_L,k|" if v.leader else "max_k (max_i q_i,k − min_i q_i,k)"
    _time_axes(ax, f"{v.name}: position disagreement {what}", "rad")
    if any_line:
        ax.legend(loc="best")
    return fig


def torques_figure(v: Verification):
    """The control torques τ_i,k(t) (eq. 10 / Remark 3) and the parameter estimates â_i(t) (eq. 11)."""
    if (fig := _diverged(v)) is not None:
        return fig
    s = v.simulation
    has_a = s.ahat is not None
    fig, axes = plt.subplots(1, 2 if has_a else 1, figsize=(9.6 if has_a else 6.4, 3.6), squeeze=False)
    idx = _agents_to_plot(s.n)
    cmap = plt.get_cmap("tab10")
    for c, i in enumerate(idx):
        for k in range(s.dof):
            axes[0, 0].plot(s.t, s.tau[:, i, k], lw=0.9, color=cmap(c % 10), ls="-" if k == 0 else "--",
                            label=f"agent {i + 1}" if k == 0 else None)
    _time_axes(axes[0, 0], "torques τ_i (solid: first joint, dashed: second)", "N m")
    axes[0, 0].legend(ncol=2, fontsize=6)
    if has_a:
        ax = axes[0, 1]
        for c, i in enumerate(idx):
            for j in range(s.ahat.shape[2]):
                ax.plot(s.t, s.ahat[:, i, j], lw=0.9, color=cmap(j % 10), alpha=0.8,
                        label=f"â_{j + 1}" if c == 0 else None)
            true = getattr(v.scenario.models[i], "parameters", None)
            if true is not None:
                for j, a in enumerate(np.asarray(true, dtype=float).ravel()[: s.ahat.shape[2]]):
                    ax.axhline(a, color=cmap(j % 10), lw=0.5, ls=":")
        _time_axes(ax, "parameter estimates â_i (dotted: the true a_i)", "")
        ax.legend(ncol=3, fontsize=6)
    fig.suptitle(f"{v.name}: controls of the {s.settings.mode} run", fontsize=10)
    fig.tight_layout()
    return fig


def velocity_comparison_figure(v: Verification):
    """Predicted against simulated consensus velocity, coordinate by coordinate, side by side."""
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    target = v.predicted_velocity
    if target is None:
        ax.set_axis_off()
        ax.text(0.5, 0.5, "no predicted consensus velocity (the graph conditions fail)", ha="center",
                transform=ax.transAxes)
        return fig
    m = target.size
    series = [("predicted (" + ("q̇_L" if v.leader else "eq. 5") + ")", target, "#444444")]
    vf = v.analysis.vbar_frequency
    if vf is not None:
        series.append(("final value theorem (frequency)", np.asarray(vf.vbar), "#8c564b"))
    for run, color in zip(v.runs, ("#1f77b4", "#ff7f0e")):
        if run.result is not None:
            series.append((f"mean q̇_i(t_end), {run.label} run", run.result.final_velocity.mean(axis=0), color))
            series.append((f"mean v_i(t_end), {run.label} run", run.result.v[-1].mean(axis=0), color))
    width = 0.8 / len(series)
    x = np.arange(m)
    for j, (label, values, color) in enumerate(series):
        hatch = "//" if label.startswith("mean v_i") else None
        ax.bar(x - 0.4 + (j + 0.5) * width, values, width, color=color, alpha=0.85, hatch=hatch, label=label,
               edgecolor="white")
    ax.set_xticks(x, [f"coordinate {k + 1}" for k in range(m)])
    ax.axhline(0, color="k", lw=0.6)
    ax.set_ylabel("velocity (rad/s)")
    ax.set_title(f"{v.name}: consensus velocity, predicted and simulated")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=2, frameon=False, fontsize=6)
    return fig


def bode_figure(v: Verification):
    """Bode magnitude and phase of chosen entries of G(jω) = M(jω)^{-1} (eq. 15) with the exact
    delays, and the largest singular value σ̄(G(jω))."""
    fd = v.frequency
    fig, (ax_m, ax_p) = plt.subplots(2, 1, figsize=(6.4, 5.4), sharex=True)
    if fd is None:
        ax_m.set_axis_off()
        ax_p.set_axis_off()
        ax_m.text(0.5, 0.5, "no frequency response (the graph conditions fail)", ha="center", transform=ax_m.transAxes)
        return fig
    colors = plt.get_cmap("tab10")
    for c, (label, g) in enumerate(fd.entries.items()):
        ax_m.semilogx(fd.omega, 20 * np.log10(np.maximum(np.abs(g), 1e-300)), color=colors(c), label=f"|{label}(jω)|")
        ax_p.semilogx(fd.omega, np.degrees(np.unwrap(np.angle(g))), color=colors(c), label=f"∠{label}(jω)")
    if fd.sigma_max is not None:
        ax_m.semilogx(fd.omega, 20 * np.log10(fd.sigma_max), color="k", lw=1.4, ls="--", label="σ̄(G(jω))")
    ax_m.set_ylabel("magnitude (dB)")
    ax_p.set_ylabel("phase (deg)")
    ax_p.set_xlabel("ω (rad/s)")
    grounded = " (grounded by the leader)" if v.leader else " (the 1/p of the zero root shows at low ω)"
    ax_m.set_title(f"{v.name}: G(jω) of eq. (15) with the exact delays{grounded}")
    ax_m.legend(loc="best", fontsize=7)
    ax_p.legend(loc="best", fontsize=7)
    return fig


#: name -> (drawing function, caption)
FIGURES = {
    "network": (network_figure, "The network: agents, links with w/b/T, the leader (vertex 0)."),
    "spectrum": (spectrum_figure, "Rightmost characteristic roots, the zero root and the delay-independent certificate."),
    "bode": (bode_figure, "Bode magnitude and phase of G(jω) entries with the exact delays, and σ̄(G(jω))."),
    "sweeps": (sweep_figure, "Frequency sweeps: jωG(jω) against its limit, and the observer's v̄ recovery."),
    "positions_first": (positions_first_figure, "First coordinate of the positions (paper Fig. 2 / 4)."),
    "velocities_first": (velocities_first_figure, "First coordinate of the velocities (paper Fig. 3 / 5)."),
    "all_coordinates": (all_coordinates_figure, "All coordinates of positions and velocities."),
    "observer": (observer_figure, "Observer signals v_i."),
    "velocity_comparison": (velocity_comparison_figure, "Consensus velocity: predicted and simulated, side by side."),
    "convergence": (convergence_figure, "The judged errors, their decision levels and the predicted rates."),
    "disagreement": (disagreement_figure, "Position disagreement over time."),
    "torques": (torques_figure, "Control torques τ and parameter estimates â over time."),
    "remark3": (remark3_figure, "Remark 3: the same network with double integrators, continuous mode."),
}


def draw_figures(v: Verification) -> Mapping[str, object]:
    """All figures of one verification, name -> matplotlib Figure (the caller closes them)."""
    out = {}
    with plt.rc_context(RC):
        for name, (fn, _) in FIGURES.items():
            out[name] = fn(v)
    return out


def encode(fig) -> tuple[bytes, bytes]:
    """(PNG bytes, SVG bytes) of a figure, byte-identical between runs, then close it."""
    with plt.rc_context(RC):
        png, svg = io.BytesIO(), io.BytesIO()
        fig.savefig(png, format="png", metadata={"Software": None}, bbox_inches="tight")
        fig.savefig(svg, format="svg", metadata={"Date": None, "Creator": None}, bbox_inches="tight")
    plt.close(fig)
    return png.getvalue(), svg.getvalue()
