"""The network integrator: every agent of every scenario of a batch in one vectorised loop.

A batch of scenarios is run as the disjoint union of their networks: agents are flattened
(scenario x agent) and links are offset, so one time step is a fixed, small number of numpy
operations whatever the number of agents, links or scenarios.

Modes
-----
``"sampled"`` (the paper's 5 ms digital controller)
    At each sample t_k = k h the observer (eq. 4/21), the reference velocity (eq. 6/23), the
    sliding vector (eq. 7), the torque (eq. 10 or Remark 3) and the adaptation (eq. 11) are
    evaluated from the sampled states and the delayed samples; v and â are advanced by forward
    Euler, τ is held (zero-order hold) and the plant (arm under constant τ) is integrated over
    [t_k, t_k + h] by ``substeps`` classical RK4 steps. With delays that are multiples of h,
    forward Euler conserves sum_i gamma_i v_i + h sum gamma_i b_ij sum_{l=k-D_ij}^{k-1} v_j,l
    exactly, so v settles on v̄ of eq. (5). Other delays: linear interpolation between samples.
``"continuous"``
    The closed loop (q, q̇, v, â) as a delay differential equation, classical RK4 with step h
    (order 4; h must not exceed the smallest delay) and cubic-Hermite history between grid
    points. With delays that are multiples of h, every discontinuity of the zero history falls
    on the grid and the order is kept.
"""
from __future__ import annotations

import sys

import numpy as np

from delaycons.analysis.graph import consensus_gamma, leader_check, sigma, spanning_tree, vbar as eq5_vbar
from .controller import (adaptation_rate, double_integrator_torque, observer_rate,
                         reference_acceleration, reference_velocity, slotine_li_torque)
from .dynamics import ArmBatch, arm_regressor
from .links import DelayLines
from .results import FLOOR_EPS_MULTIPLE, SimulationResult, consensus_error, fit_decay_rate
from .scenario import HISTORIES, MODES, Scenario

__all__ = ["DIVERGENCE_BOUND", "SimulationDiverged", "simulate"]

#: Any |state| or |τ| above this (or non-finite) stops the run with SimulationDiverged.
DIVERGENCE_BOUND = 1e8
#: Default recording: at most about this many time points per run.
DEFAULT_RECORDS = 2000

_QUANTITIES = ("q", "qdot", "v", "ahat")


class SimulationDiverged(ArithmeticError):
    """A state or torque became non-finite or exceeded the divergence bound.

    Attributes: ``agent`` (1-based label), ``t`` (s), ``quantity`` ("q", "qdot", "v", "ahat"
    or "tau"), ``scenario`` (name) and ``value``.
    """

    def __init__(self, *, agent: int, t: float, quantity: str, scenario: str = "", value: float = float("nan")):
        self.agent, self.t, self.quantity, self.scenario, self.value = agent, t, quantity, scenario, value
        where = f" in scenario {scenario!r}" if scenario else ""
        super().__init__(f"simulation diverged{where}: agent {agent}, {quantity} = {value:.6g} at t = {t:.6g} s")


class _Batch:
    """The flattened batch: per-agent parameters, links and leader terms."""

    def __init__(self, scenarios: list[Scenario], *, mode: str, step: float, duration: float):
        self.scenarios = scenarios
        dofs = {sc.network.dof for sc in scenarios}
        if len(dofs) != 1:
            raise ValueError(f"a batch must share one dof, got {sorted(dofs)}")
        m = self.m = dofs.pop()
        sizes = [sc.network.n for sc in scenarios]
        self.offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
        n = self.n = int(self.offsets[-1])
        kinds = np.array([mod.kind for sc in scenarios for mod in sc.models])
        if kinds.size != n:
            raise ValueError("every agent needs a model")
        self.is_arm = kinds == "planar2"
        if self.is_arm.any() and m != 2:
            raise ValueError(f"planar2 arms need dof 2, got {m}")
        self.arm_idx = np.flatnonzero(self.is_arm)
        self.di_idx = np.flatnonzero(~self.is_arm)
        all_arm, all_di = self.arm_idx.size == n, self.di_idx.size == n
        self.ia = slice(None) if all_arm else self.arm_idx
        self.idi = slice(None) if all_di else self.di_idx
        arm_a = [mod.a for sc in scenarios for mod in sc.models if mod.kind == "planar2"]
        self.p = max((a.shape[0] for a in arm_a), default=0)
        self.a = np.zeros((len(arm_a), self.p))
        for r, a in enumerate(arm_a):
            self.a[r, : a.shape[0]] = a
        has_g = np.array([a.shape[0] == 6 for a in arm_a], dtype=bool)
        # gravity columns of the regressor must stay zero for arms without gravity
        self.gravity_mask = None
        if self.p == 6 and not has_g.all():
            mask = np.ones((len(arm_a), 1, 6))
            mask[~has_g, :, 4:] = 0.0
            self.gravity_mask = mask

        def per_agent(values):
            return np.repeat(np.asarray(values, dtype=float), sizes)[:, None]

        self.K = per_agent([sc.controller.K for sc in scenarios])
        self.Gamma = per_agent([sc.controller.Gamma for sc in scenarios])
        self.kgain = per_agent([sc.controller.k for sc in scenarios])
        ahat0 = per_agent([sc.controller.ahat0 for sc in scenarios])
        hist_const = np.repeat([sc.simulation.history == "constant" for sc in scenarios], sizes)
        for sc in scenarios:
            if sc.simulation.history not in HISTORIES:
                raise ValueError(f"scenario {sc.name!r}: history must be one of {HISTORIES}, got {sc.simulation.history!r}")
        self.histories = [sc.simulation.history for sc in scenarios]

        # ---- initial state X = [q, qdot, v, ahat]
        q0 = np.concatenate([np.asarray(sc.q0, dtype=float).reshape(sc.network.n, m) for sc in scenarios])
        qd0 = np.concatenate([np.asarray(sc.qdot0, dtype=float).reshape(sc.network.n, m) for sc in scenarios])
        self.ncol = 3 * m + self.p
        x0 = np.zeros((n, self.ncol))
        x0[:, :m], x0[:, m:2 * m], x0[:, 2 * m:3 * m] = q0, qd0, qd0  # v_i(0) = q̇_i(0) (eq. 4)
        if self.p:
            x0[self.arm_idx, 3 * m:] = ahat0[self.arm_idx]
        self.x0 = x0

        # ---- links of the disjoint union
        to = np.concatenate([sc.network.to + off for sc, off in zip(scenarios, self.offsets)])
        frm = np.concatenate([sc.network.frm + off for sc, off in zip(scenarios, self.offsets)])
        w = np.concatenate([sc.network.w for sc in scenarios])
        b = np.concatenate([sc.network.b for sc in scenarios])
        delay = np.concatenate([sc.network.delay for sc in scenarios])
        cw = np.concatenate([np.repeat(w[:, None], 2 * m, axis=1), np.repeat(b[:, None], m, axis=1)], axis=1)
        z0 = x0[:, :3 * m]
        history = np.where(hist_const[frm][:, None], z0[frm], 0.0)
        self.lines = DelayLines(n, to, frm, delay, cw, history, step,
                                interpolation="hermite" if mode == "continuous" else "linear",
                                switch_offset=0.5 if mode == "continuous" else 0.0, initial=z0)

        # ---- leader terms and the degree / compensation diagonals (eqs. 4, 6, 21, 23)
        w0, b0, t0 = np.zeros(n), np.zeros(n), np.zeros(n)
        ql0, qdl = np.zeros((n, m)), np.zeros((n, m))
        for sc, off in zip(scenarios, self.offsets):
            lead = sc.network.leader
            if lead is None:
                continue
            sl = slice(off, off + sc.network.n)
            lw, lb, lt = lead.dense(sc.network.n)
            w0[sl], b0[sl], t0[sl] = lw, lb, lt
            ql0[sl], qdl[sl] = lead.position, lead.velocity
        self.has_leader = bool(np.any(w0 > 0) or np.any(b0 > 0))
        self.d_w = (np.bincount(to, weights=w, minlength=n) + w0)[:, None]
        self.d_b = (np.bincount(to, weights=b, minlength=n) + b0)[:, None]
        self.d_t = (1.0 + np.bincount(to, weights=w * delay, minlength=n) + w0 * t0)[:, None]
        if self.has_leader:
            linked = (w0 > 0) | (b0 > 0)
            self.lead_ratio = np.where(linked, t0 / step, -np.inf)
            self.lead_steps = int(np.ceil(self.lead_ratio.max())) + 1
            # after T_i0: [w0 (qL(0) + q̇L (t - T0)), w0 q̇L, b0 q̇L] = L0 + L1 t
            self.lead_l0 = np.concatenate([w0[:, None] * (ql0 - qdl * t0[:, None]), w0[:, None] * qdl,
                                           b0[:, None] * qdl], axis=1)
            self.lead_l1 = np.concatenate([w0[:, None] * qdl, np.zeros((n, 2 * m))], axis=1)
            hq = np.where(hist_const[:, None], ql0, 0.0)
            hqd = np.where(hist_const[:, None], qdl, 0.0)
            self.lead_hist = np.concatenate([w0[:, None] * hq, w0[:, None] * hqd, b0[:, None] * hqd], axis=1)
        self.step = step
        self.switch_offset = self.lines.switch_offset
        self.ybuf = np.zeros((self.arm_idx.size, 2, self.p)) if self.p else None
        self.arms = ArmBatch(self.a) if self.p else None

    # ------------------------------------------------------------------ pieces of a step
    def leader_terms(self, k: int, t: float) -> np.ndarray:
        terms = self.lead_l0 + self.lead_l1 * t
        if k <= self.lead_steps:
            early = (k + self.switch_offset) < self.lead_ratio
            if early.any():
                terms = np.where(early[:, None], self.lead_hist, terms)
        return terms

    def controls(self, x: np.ndarray, agg: np.ndarray):
        """vdot, s, tau, ahat_dot for state rows ``x`` (N, ncol) and link sums ``agg`` (N, 3m)."""
        m = self.m
        q, qd, v = x[:, :m], x[:, m:2 * m], x[:, 2 * m:3 * m]
        vdot = observer_rate(v, agg[:, 2 * m:], self.d_b)
        qr_d = reference_velocity(q, v, agg[:, :m], self.d_w, self.d_t)
        qr_dd = reference_acceleration(qd, vdot, agg[:, m:2 * m], self.d_w, self.d_t)
        s = qd - qr_d
        ahat_dot = None
        if self.arm_idx.size == self.n:
            y = arm_regressor(q, qd, qr_d, qr_dd, p=self.p, out=self.ybuf)
            if self.gravity_mask is not None:
                y *= self.gravity_mask
            tau = slotine_li_torque(y, x[:, 3 * m:], s, self.K)
            ahat_dot = adaptation_rate(y, s, self.Gamma)
        elif self.arm_idx.size == 0:
            tau = double_integrator_torque(qr_dd, s, self.kgain)
        else:
            ia, idi = self.arm_idx, self.di_idx
            tau = np.empty_like(s)
            sa = s[ia]
            y = arm_regressor(q[ia], qd[ia], qr_d[ia], qr_dd[ia], p=self.p, out=self.ybuf)
            if self.gravity_mask is not None:
                y *= self.gravity_mask
            tau[ia] = slotine_li_torque(y, x[ia, 3 * m:], sa, self.K[ia])
            ahat_dot = adaptation_rate(y, sa, self.Gamma[ia])
            tau[idi] = double_integrator_torque(qr_dd[idi], s[idi], self.kgain[idi])
        return vdot, tau, ahat_dot

    def plant_rate(self, y: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """d/dt [q, q̇] for y = [q, q̇] (N, 2m) under torque τ: eq. (2) for arms, q̈ = τ otherwise."""
        if self.arm_idx.size == self.n:
            return self.arms.plant_rate(y, tau)
        m = self.m
        out = np.empty_like(y)
        out[:, :m] = y[:, m:]
        out[:, m:] = tau
        if self.arm_idx.size:
            ia = self.arm_idx
            out[ia] = self.arms.plant_rate(y[ia], tau[ia])
        return out

    def link_sums(self, k: int, c: float) -> np.ndarray:
        agg = self.lines.aggregate(k, c)
        if self.has_leader:
            agg = agg + self.leader_terms(k, (k + c) * self.step)
        return agg


def _check(x: np.ndarray, tau: np.ndarray, batch: _Batch, t: float, bound: float) -> None:
    if np.abs(x).max() < bound and np.abs(tau).max() < bound:
        return
    m = batch.m
    blocks = [("q", x[:, :m]), ("qdot", x[:, m:2 * m]), ("v", x[:, 2 * m:3 * m])]
    if batch.p:
        blocks.append(("ahat", x[:, 3 * m:]))
    blocks.append(("tau", tau))
    for name, arr in blocks:
        bad = ~(np.abs(arr) < bound)
        rows = np.flatnonzero(bad.any(axis=1))
        if rows.size:
            row = int(rows[0])
            s = int(np.searchsorted(batch.offsets, row, side="right") - 1)
            value = float(arr[row][bad[row]][0])
            raise SimulationDiverged(agent=row - int(batch.offsets[s]) + 1, t=t, quantity=name,
                                     scenario=batch.scenarios[s].name, value=value)


def _progress_bar(total: int, enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm
    return tqdm(total=total, file=sys.stderr, unit="step", desc="simulate")


def simulate(scenario_or_sequence, *, mode: str | None = None, sample_period: float | None = None,
             duration: float | None = None, record_every: int | None = None, progress: bool = False,
             substeps: int = 1, divergence_bound: float = DIVERGENCE_BOUND):
    """Simulate the adaptive consensus scheme (eqs. 4, 6, 7, 10, 11; 21, 23 with a leader).

    Parameters
    ----------
    scenario_or_sequence : Scenario or sequence of Scenario
        A sequence runs as ONE vectorised integration (disjoint union of the networks) and
        returns one result per scenario, in order. Scenarios of a batch must share dof, mode,
        step and duration (after the overrides below).
    mode : "sampled" or "continuous", optional
        Default: the scenario's ``simulation.mode``.
    sample_period : float, optional
        h (s): the sample period (sampled) or the RK4 step (continuous, must be <= min delay).
        Default: the scenario's ``simulation.sample_period``.
    duration : float, optional
        Simulated time (s), rounded to a whole number of steps. Default: the scenario's.
    record_every : int, optional
        Record every this many steps (and the last). Default: ceil(steps / 2000).
    progress : bool
        A tqdm bar on stderr.
    substeps : int
        RK4 substeps of the plant per sample (sampled mode).
    divergence_bound : float
        |state| or |τ| beyond it (or non-finite) raises :class:`SimulationDiverged`.

    Returns
    -------
    SimulationResult, or a list of them for a sequence.
    """
    single = isinstance(scenario_or_sequence, Scenario)
    scenarios = [scenario_or_sequence] if single else list(scenario_or_sequence)
    if not scenarios or not all(isinstance(sc, Scenario) for sc in scenarios):
        raise TypeError("simulate takes a Scenario or a non-empty sequence of Scenario")

    def common(name, override, get):
        if override is not None:
            return override
        values = {get(sc) for sc in scenarios}
        if len(values) != 1:
            raise ValueError(f"the scenarios of a batch have different {name} {sorted(values)}; pass {name}=")
        return values.pop()

    mode = common("mode", mode, lambda sc: sc.simulation.mode)
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    step = float(common("sample_period", sample_period, lambda sc: sc.simulation.sample_period))
    duration = float(common("duration", duration, lambda sc: sc.simulation.duration))
    if not (np.isfinite(step) and step > 0):
        raise ValueError(f"sample_period must be a finite number > 0, got {step}")
    if not (np.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a finite number > 0, got {duration}")
    if isinstance(substeps, bool) or int(substeps) != substeps or substeps < 1:
        raise ValueError(f"substeps must be a whole number >= 1, got {substeps!r}")
    steps = max(1, int(round(duration / step)))
    if record_every is None:
        record_every = max(1, -(-steps // DEFAULT_RECORDS))
    if isinstance(record_every, bool) or int(record_every) != record_every or record_every < 1:
        raise ValueError(f"record_every must be a whole number >= 1, got {record_every!r}")
    record_every = int(record_every)

    batch = _Batch(scenarios, mode=mode, step=step, duration=duration)
    rec_k = np.unique(np.concatenate([np.arange(0, steps + 1, record_every), [steps]]))
    nrec = rec_k.size
    rec_x = np.empty((nrec, batch.n, batch.ncol))
    rec_tau = np.empty((nrec, batch.n, batch.m))
    runner = _run_sampled if mode == "sampled" else _run_continuous
    bar = _progress_bar(steps, progress)
    try:
        runner(batch, steps, step, rec_k, rec_x, rec_tau, int(substeps), float(divergence_bound), bar)
    finally:
        if bar is not None:
            bar.close()
    t = rec_k * step
    results = [_result(batch, s, t, rec_x, rec_tau, mode=mode, step=step, substeps=int(substeps),
                       duration=steps * step, record_every=record_every, bound=float(divergence_bound))
               for s in range(len(scenarios))]
    return results[0] if single else results


# ---------------------------------------------------------------------- the two runners
def _run_sampled(batch: _Batch, steps, h, rec_k, rec_x, rec_tau, substeps, bound, bar):
    m = batch.m
    x = batch.x0.copy()
    lines = batch.lines
    plant = x[:, :2 * m]  # view: (q, q̇)
    v = x[:, 2 * m:3 * m]
    ahat = x[:, 3 * m:] if batch.p else None
    arms = batch.arm_idx.size > 0
    ahat_rows = batch.ia
    hs = h / substeps
    next_rec = 0
    tick = max(1, steps // 100)
    for k in range(steps + 1):
        lines.push(k, x[:, :3 * m])
        agg = batch.link_sums(k, 0.0)
        vdot, tau, ahat_dot = batch.controls(x, agg)
        next_rec = _check_and_record(k, k * h, x, tau, batch, bound, rec_k, rec_x, rec_tau, next_rec)
        if k == steps:
            break
        # observer and adaptation: forward Euler at the sample instant
        v += h * vdot
        if arms:
            ahat[ahat_rows] += h * ahat_dot
        # plant under the held torque: classical RK4
        for _ in range(substeps):
            plant[:] = _rk4_plant(batch, plant, tau, hs, m)
        if bar is not None and k % tick == 0:
            bar.update(min(tick, steps - bar.n))
    if bar is not None:
        bar.update(steps - bar.n)



def _check_and_record(k, t, x, tau, batch, bound, rec_k, rec_x, rec_tau, next_rec) -> int:
    """Stop on divergence at step k (time t), store the state when k is a recorded step; return
    the index of the next recorded step."""
    _check(x, tau, batch, t, bound)
    if k == rec_k[next_rec]:
        rec_x[next_rec] = x
        rec_tau[next_rec] = tau
        next_rec += 1
    return next_rec

def _rk4_plant(batch: _Batch, y: np.ndarray, tau: np.ndarray, h: float, m: int) -> np.ndarray:
    """One classical RK4 step of y = (q, q̇) with τ held constant."""
    if batch.arm_idx.size == 0:  # q̈ = τ constant: the exact update
        out = y.copy()
        out[:, :m] += h * y[:, m:] + 0.5 * h * h * tau
        out[:, m:] += h * tau
        return out
    f = batch.plant_rate
    half = 0.5 * h
    k1 = f(y, tau)
    k2 = f(y + half * k1, tau)
    k3 = f(y + half * k2, tau)
    k4 = f(y + h * k3, tau)
    return y + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)


def _run_continuous(batch: _Batch, steps, h, rec_k, rec_x, rec_tau, substeps, bound, bar):
    m = batch.m
    x = batch.x0.copy()
    lines = batch.lines
    next_rec = 0
    tick = max(1, steps // 100)
    cached = None  # link sums at t_k + h of the previous step = t_k of this one

    def rhs(z, agg):
        vdot, tau, ahat_dot = batch.controls(z, agg)
        dz = np.empty_like(z)
        dz[:, :2 * m] = batch.plant_rate(z[:, :2 * m], tau)
        dz[:, 2 * m:3 * m] = vdot
        if batch.p:
            if ahat_dot is None:
                dz[:, 3 * m:] = 0.0
            elif batch.arm_idx.size == batch.n:
                dz[:, 3 * m:] = ahat_dot
            else:
                dz[:, 3 * m:] = 0.0
                dz[batch.arm_idx, 3 * m:] = ahat_dot
        return dz, tau

    early = max(lines.history_steps, batch.lead_steps if batch.has_leader else 0) + 1
    for k in range(steps + 1):
        agg0 = cached if (cached is not None and k > early) else batch.link_sums(k, 0.0)
        k1, tau = rhs(x, agg0)
        k1_left = None
        if cached is not None and k <= early:
            # left-limit derivative at t_k: the inputs of the previous step (zero history may switch here)
            k1_left = rhs(x, cached)[0][:, :3 * m]
        lines.push(k, x[:, :3 * m], k1[:, :3 * m], k1_left)
        next_rec = _check_and_record(k, k * h, x, tau, batch, bound, rec_k, rec_x, rec_tau, next_rec)
        if k == steps:
            break
        agg_half = batch.link_sums(k, 0.5)
        k2, _ = rhs(x + (0.5 * h) * k1, agg_half)
        k3, _ = rhs(x + (0.5 * h) * k2, agg_half)
        cached = batch.link_sums(k, 1.0)
        k4, _ = rhs(x + h * k3, cached)
        x = x + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
        if bar is not None and k % tick == 0:
            bar.update(min(tick, steps - bar.n))
    if bar is not None:
        bar.update(steps - bar.n)


# ---------------------------------------------------------------------- results
def _predicted_velocity(sc: Scenario):
    net = sc.network
    qd0 = np.asarray(sc.qdot0, dtype=float)
    if net.leader is not None:
        ok = leader_check(net).spanning_tree
        return (np.asarray(net.leader.velocity, dtype=float) if ok else None,
                "leader velocity (Corollary 1)")
    # the pieces of analysis.graph.check_network that eq. (5) needs, without its dense eigenvalues
    tree = spanning_tree(net)
    if not tree.holds:
        return None, "none (no spanning tree)"
    g = consensus_gamma(net, "b", tree)
    if sc.simulation.history == "zero":
        return np.asarray(eq5_vbar(net, g, qd0)), "eq. (5), gamma of L_b (zero history)"
    # constant history: the conserved sum gamma_i v_i + sum gamma_i b_ij int_{t-T}^t v_j starts
    # with the history's integral T_ij v_j(0)
    start = g @ qd0 + np.sum((g[net.to] * net.b * net.delay)[:, None] * qd0[net.frm], axis=0)
    return sigma(net, g, "b") * start, "eq. (5) conserved quantity with constant history"


def _result(batch: _Batch, s: int, t, rec_x, rec_tau, *, mode, step, substeps, duration, record_every, bound):
    sc = batch.scenarios[s]
    lo, hi = int(batch.offsets[s]), int(batch.offsets[s + 1])
    m = batch.m
    xs = rec_x[:, lo:hi]
    q, qd, v = xs[:, :, :m].copy(), xs[:, :, m:2 * m].copy(), xs[:, :, 2 * m:3 * m].copy()
    ahat = xs[:, :, 3 * m:].copy() if (batch.p and batch.is_arm[lo:hi].any()) else None
    tau = rec_tau[:, lo:hi].copy()
    vbar, reference = _predicted_velocity(sc)
    final_v = qd[-1]
    vel_err = None if vbar is None else float(np.abs(final_v - vbar).max())
    spread = float((q[-1].max(axis=0) - q[-1].min(axis=0)).max())
    lead_err = None
    if sc.network.leader is not None:
        ql = np.asarray(sc.network.leader.position) + np.asarray(sc.network.leader.velocity) * t[-1]
        lead_err = float(np.abs(q[-1] - ql).max())
    rate, window = None, None
    if vbar is not None:
        err = consensus_error(qd, vbar)
        floor = FLOOR_EPS_MULTIPLE * np.finfo(float).eps * max(1.0, float(np.abs(qd).max()))
        rate, window = fit_decay_rate(t, err, floor)
    for arr in (t, q, qd, v, tau) + ((ahat,) if ahat is not None else ()):
        arr.setflags(write=False)
    return SimulationResult(
        scenario_name=sc.name, t=t.copy(), q=q, qdot=qd, v=v, tau=tau, ahat=ahat, mode=mode, step=step,
        substeps=substeps if mode == "sampled" else 1, interpolation=batch.lines.interpolation,
        history=batch.histories[s], duration=duration, record_every=record_every,
        divergence_bound=bound, final_velocity=final_v, vbar_predicted=vbar,
        velocity_reference=reference, velocity_error=vel_err, position_spread=spread,
        leader_tracking_error=lead_err, decay_rate_simulated=rate, decay_fit_window=window)
