"""Independent references for delay equations: scipy's DOP853 by the method of steps (a module,
not a test file: pytest does not collect it).

Written from the equations, agent by agent and link by link, sharing no code with
delaycons.simulation. The time axis is cut at every breakpoint t = T_i1j1 + T_j1j2 + ... (sums
of delays along walks of up to ``depth`` links, where an input or one of its first derivatives
jumps) and into pieces no longer than the shortest delay, so each piece is an ODE driven by the
dense output of earlier pieces. Which side of a switch-on a piece reads is decided by its
midpoint, so no piece mixes the history with the signal.
"""
from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp


def breakpoints(network, t_end: float, depth: int = 4, *, own: bool = False) -> np.ndarray:
    """Sums of delays along walks of 1..depth received links (ending at any agent), below t_end;
    a walk may start on a leader link.

    ``own``: the law also reads each receiver's own signal delayed by its links' delays, so a
    walk may also step from agent i to itself with the delay of any link into i."""
    links = list(zip(network.to.tolist(), network.frm.tolist(), network.delay.tolist()))
    if own:
        links += [(i, i, T) for i, _, T in links]
    level = {(i, T) for i, _, T in links}                  # (receiver, time) of a one-link walk
    if network.leader is not None:
        level |= {(i, T) for i, T in zip(network.leader.to.tolist(), network.leader.delay.tolist())}
    found = {T for _, T in level}
    for _ in range(depth - 1):
        nxt = set()
        for sender, t in level:
            for i, j, T in links:
                if j == sender and t + T < t_end:
                    nxt.add((i, round(t + T, 12)))
        level = nxt
        found |= {t for _, t in level}
    return np.array(sorted(t for t in found if 0 < t < t_end))


def solve_by_steps(rhs, y0: np.ndarray, network, t_end: float, *, rtol: float = 1e-12, atol: float = 1e-14,
                   depth: int = 4, own: bool = False, extra=()) -> np.ndarray:
    """y(t_end) of the delay equation y' = rhs(t, y, past, mid) with y(0) = y0.

    ``past(s)`` is the solution at an earlier time s; ``mid`` the midpoint of the current piece,
    so that ``mid - T < 0`` tells the right-hand side a link with delay T still delivers its
    (zero) history on the whole piece. ``own`` adds the receivers' own delayed signals'
    breakpoints (:func:`breakpoints`).
    """
    shortest = float(min(np.min(network.delay), *extra)) if len(extra) else float(np.min(network.delay))
    cuts = set(breakpoints(network, t_end, depth, own=own).tolist()) | {0.0, t_end}
    grid = sorted(cuts)
    edges = [grid[0]]
    for a, b in zip(grid[:-1], grid[1:]):
        pieces = int(np.ceil((b - a) / shortest - 1e-12))
        edges.extend(np.linspace(a, b, pieces + 1)[1:].tolist())
    starts, sols = [], []

    def past(s: float) -> np.ndarray:
        piece = int(np.searchsorted(starts, s, side="right")) - 1
        return sols[piece](s)

    y = np.asarray(y0, dtype=float)
    for a, b in zip(edges[:-1], edges[1:]):
        mid = 0.5 * (a + b)
        sol = solve_ivp(lambda t, yy: rhs(t, yy, past, mid), (a, b), y, method="DOP853", rtol=rtol, atol=atol,
                        dense_output=True)
        assert sol.success, sol.message
        starts.append(a)
        sols.append(sol.sol)
        y = sol.y[:, -1]
    return y


def remark3_reference(scenario, t_end: float, *, history: str = "zero", **options) -> np.ndarray:
    """(q, q̇, v) at t_end, (3, n, m), for double integrators under Remark 3's law:

        v̇_i = sum_j b_ij v_j(t - T_ij) + b_i0 q̇_L(t - T_i0) - d_b,i v_i               (eqs. 4, 21)
        q̇_r,i = D_T,i v_i - d_w,i q_i + sum_j w_ij q_j(t - T_ij) + w_i0 q_L(t - T_i0)     (eqs. 6, 23)
        q̈_i = q̈_r,i - k (q̇_i - q̇_r,i),  q̈_r,i = D_T,i v̇_i - d_w,i q̇_i + sum_j w_ij q̇_j(t - T_ij)
              + w_i0 q̇_L(t - T_i0)                                                   (Remark 3)

    with d_w, d_b, D_T including the leader's w_i0, b_i0, w_i0 T_i0, and every delayed signal
    (the leader's q_L(t) = q_L(0) + q̇_L t included) zero for t < T_ij (Section III-A), or, with
    ``history="constant"``, equal to its value at t = 0 there.
    """
    net = scenario.network
    n, m, k = net.n, net.dof, scenario.controller.k
    links = list(zip(net.to.tolist(), net.frm.tolist(), net.w.tolist(), net.b.tolist(), net.delay.tolist()))
    lead = net.leader
    lead_links = [] if lead is None else list(zip(lead.to.tolist(), lead.w.tolist(), lead.b.tolist(),
                                                  lead.delay.tolist()))
    d_w, d_b, d_t = np.zeros(n), np.zeros(n), np.ones(n)
    for i, _, w, b, T in links + [(i, None, w, b, T) for i, w, b, T in lead_links]:
        d_w[i] += w
        d_b[i] += b
        d_t[i] += w * T

    def rhs(t, yy, past, mid):
        q, qd, v = yy.reshape(3, n, m)
        sq, sqd, sv = np.zeros((n, m)), np.zeros((n, m)), np.zeros((n, m))
        for i, j, w, b, T in links:
            if mid - T < 0:
                if history == "zero":
                    continue
                zq, zqd, zv = y0.reshape(3, n, m)[:, j]     # constant history: the value at t = 0
            else:
                zq, zqd, zv = past(t - T).reshape(3, n, m)[:, j]
            sq[i] += w * zq
            sqd[i] += w * zqd
            sv[i] += b * zv
        for i, w, b, T in lead_links:
            if mid - T < 0:
                if history == "constant":
                    sq[i] += w * lead.position
                    sqd[i] += w * lead.velocity
                    sv[i] += b * lead.velocity
                continue
            sq[i] += w * (lead.position + lead.velocity * (t - T))
            sqd[i] += w * lead.velocity
            sv[i] += b * lead.velocity
        vdot = sv - d_b[:, None] * v
        qr_d = d_t[:, None] * v - d_w[:, None] * q + sq
        qr_dd = d_t[:, None] * vdot - d_w[:, None] * qd + sqd
        qdd = qr_dd - k * (qd - qr_d)
        return np.concatenate([qd.ravel(), qdd.ravel(), vdot.ravel()])

    y0 = np.concatenate([np.ravel(scenario.q0), np.ravel(scenario.qdot0), np.ravel(scenario.qdot0)])
    return solve_by_steps(rhs, y0, net, t_end, extra=[T for *_, T in lead_links], **options).reshape(3, n, m)


def remark3_jitcdde(scenario, t_end: float, *, rtol: float) -> np.ndarray:
    """(q, q̇, v) at t_end, (3, n, m), from JiTCDDE (compiled, adaptive Bogacki-Shampine) for the
    delay equation of :func:`remark3_reference` without a leader and with the constant history
    (JiTCDDE's past is one Hermite spline: it holds a constant past, not a jump at t = 0). The
    initial kinks are left to its error control; rtol = atol."""
    from jitcdde import jitcdde, t, y

    net = scenario.network
    n, m, k = net.n, net.dof, scenario.controller.k
    assert net.leader is None
    links = list(zip(net.to.tolist(), net.frm.tolist(), net.w.tolist(), net.b.tolist(), net.delay.tolist()))
    d_w, d_b, d_t = np.zeros(n), np.zeros(n), np.ones(n)
    for i, _, w, b, T in links:
        d_w[i] += w
        d_b[i] += b
        d_t[i] += w * T

    def index(block, agent, axis):              # state order: q, q̇, v blocks, each (n, m) row-major
        return (block * n + agent) * m + axis

    def rhs():
        for block in range(3):
            for i in range(n):
                for a in range(m):
                    q, qd, v = (y(index(bl, i, a)) for bl in range(3))
                    sq = sum(w * y(index(0, j, a), t - T) for ii, j, w, b, T in links if ii == i)
                    sqd = sum(w * y(index(1, j, a), t - T) for ii, j, w, b, T in links if ii == i)
                    sv = sum(b * y(index(2, j, a), t - T) for ii, j, w, b, T in links if ii == i)
                    vdot = sv - float(d_b[i]) * v
                    qr_d = float(d_t[i]) * v - float(d_w[i]) * q + sq
                    qr_dd = float(d_t[i]) * vdot - float(d_w[i]) * qd + sqd
                    yield (qd, qr_dd - k * (qd - qr_d), vdot)[block]

    dde = jitcdde(rhs, n=3 * n * m, max_delay=float(np.max(net.delay)), verbose=False)
    dde.compile_C(simplify=False, do_cse=False, verbose=False)
    y0 = np.concatenate([np.ravel(scenario.q0), np.ravel(scenario.qdot0), np.ravel(scenario.qdot0)])
    dde.constant_past(y0, time=0.0)
    dde.set_integration_parameters(rtol=rtol, atol=rtol)
    dde.initial_discontinuities_handled = True
    return dde.integrate(t_end).reshape(3, n, m)
