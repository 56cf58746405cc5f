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
RC = {"svg.hashsalt": "delaycons", "figure.dpi": 100, "savefig.dpi": 110, "font.size": 9,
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
    fig, ax = plt.subplots(figsize=(6.4, 5.2))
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
        ax.plot([], [], " ", label=f"v̄ by Neville extrapolation to ω = 0: differs from eq. (5) by "
                f"{a.vbar_frequency.difference:.1e}")
    ax.set_xlabel("ω (rad/s)")
    ax.set_ylabel("error")
    ax.set_title(f"{v.name}: frequency-domain limits with the exact delays (error ∝ ω as ω → 0)")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=1, frameon=False)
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
    return _all_coordinates(v, v.simulation, f"{v.name}: all coordinates ({v.simulation.settings.mode} run)")


def remark3_figure(v: Verification):
    return _all_coordinates(v, v.remark3,
                            f"{v.name}: Remark 3 run, double integrators ({v.remark3.settings.mode} mode)")


def observer_figure(v: Verification):
    """The observer states v_i,k(t) (eq. 4 / 21) with the predicted limit."""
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


def decay_figure(v: Verification):
    """e(t) = max |q̇_i - predicted| for both runs, with the predicted exp(alpha t) slope."""
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    if v.predicted_velocity is None:
        ax.text(0.5, 0.5, "no predicted velocity (no spanning tree)", ha="center", transform=ax.transAxes)
        return fig
    for s, cmp, label, color in ((v.simulation, v.simulation_comparison, f"{v.simulation.settings.mode} run", "#1f77b4"),
                                 (v.remark3, v.remark3_comparison, "Remark 3 (double integrators)", "#ff7f0e")):
        e = np.abs(s.qdot - v.predicted_velocity[None, None, :]).max(axis=(1, 2))
        rate = "" if cmp.decay_rate_simulated is None else f", fitted rate {cmp.decay_rate_simulated:.3g} 1/s"
        ax.semilogy(s.t, np.maximum(e, 1e-300), color=color, lw=1.1, label=label + rate)
    alpha = v.analysis.decay_rate_predicted
    s = v.simulation
    if alpha is not None and np.isfinite(alpha):
        e0 = np.abs(s.qdot[0] - v.predicted_velocity[None, :]).max()
        ax.semilogy(s.t, e0 * np.exp(alpha * s.t), "k:", lw=1.0,
                    label=f"exp(α t), α = spectral abscissa {alpha:.3g} 1/s")
    floor = np.finfo(float).eps
    ax.set_ylim(bottom=max(floor, ax.get_ylim()[0]))
    _time_axes(ax, f"{v.name}: velocity consensus error max |q̇_i − {'q̇_L' if v.leader else 'v̄'}|", "error")
    ax.legend(loc="best")
    return fig


#: name -> (drawing function, caption)
FIGURES = {
    "network": (network_figure, "The network: agents, links with w/b/T, the leader (vertex 0)."),
    "spectrum": (spectrum_figure, "Rightmost characteristic roots, the zero root and the delay-independent certificate."),
    "sweeps": (sweep_figure, "Frequency sweeps: jωG(jω) against its limit, and the observer's v̄ recovery."),
    "positions_first": (positions_first_figure, "First coordinate of the positions (paper Fig. 2 / 4)."),
    "velocities_first": (velocities_first_figure, "First coordinate of the velocities (paper Fig. 3 / 5)."),
    "all_coordinates": (all_coordinates_figure, "All coordinates of positions and velocities."),
    "observer": (observer_figure, "Observer signals v_i."),
    "decay": (decay_figure, "Velocity consensus error against the predicted exponential rate."),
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
