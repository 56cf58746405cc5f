"""Steppers: how the closed loop advances from one grid point t_k = k h to the next.

Every stepper has the same two-call interface, which the simulator drives::

    tau = stepper.evaluate(k, x)   # at t_k: record what agents transmit, return the torques τ(t_k)
    stepper.advance(k, x)          # x(t_k) -> x(t_k + h), in place

``"sampled"`` (:class:`SampledStepper`, the paper's 5 ms digital controller)
    At each sample t_k the protocol (observer, reference velocity), the sliding vector and
    the torque are evaluated from the sampled states and the delayed samples; the observer
    and the parameter estimates advance by forward Euler; τ is held (zero-order hold) and the
    plant is integrated over [t_k, t_k + h] by ``substeps`` classical RK4 steps. With delays
    that are multiples of h, forward Euler conserves sum_i gamma_i v_i + h sum gamma_i b_ij
    sum_{l=k-D_ij}^{k-1} v_j,l exactly, so v settles on v̄ of eq. (5). Other delays: linear
    interpolation between samples.
``"continuous"`` (:class:`ContinuousStepper`)
    The closed loop as a delay differential equation, classical RK4 with step h (h must not
    exceed the smallest delay, so a step only reads the past) and cubic-Hermite history.
    Fourth order for any delays: every step that contains a breakpoint of an agent's inputs
    (an input switching on at t = T_ij, or such a jump arriving through up to
    :attr:`ContinuousStepper.breakpoint_order` further links) is split there for that agent,
    with one-sided inputs on each piece, and the piece ends are stored as extra history points.
"""
from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from delaycons.threads import beside, kernel_threads

from .names import MODES

__all__ = ["ContinuousStepper", "MODES", "RK4_REAL_STABILITY", "STEPPERS", "SampledStepper", "Stepper"]

#: |h λ| limit of classical RK4 on the negative real axis: the root of |1 + z + z²/2 + z³/6 + z⁴/24| = 1.
RK4_REAL_STABILITY = 2.785293563405282
#: |h λ| limit of forward Euler on the negative real axis: |1 + z| <= 1.
EULER_REAL_STABILITY = 2.0
#: Links a split piece reads from at least, for its two reads to go in two threads (fewer: the
#: reads' Python steps, which hold the GIL, outweigh what runs at once).
CONCURRENT_READS = 20_000


class Stepper(ABC):
    """Advances the closed loop on the grid t_k = k h (see the module docstring).

    Parameters
    ----------
    loop : ClosedLoop
    lines : DelayLines
        Built with the stepper's :attr:`interpolation`.
    step : float
        h (s).
    steps : int
        Grid points after t = 0 the run will take.
    substeps : int
        Plant RK4 steps per sample (sampled mode).

    Class attributes
    ----------------
    name : str
    interpolation : str
        What its delay lines interpolate with ("linear" or "hermite").
    stability : float
        |h λ| limit of its explicit update on the negative real axis.
    method : str
        The update whose limit that is (for messages).
    packets : bool
        Whether it reads the links only at the sample instants, so that links can deliver
        samples (time-varying delays, losses, receiver buffers; :mod:`simulation.packets`).
    """

    name: ClassVar[str]
    packets: ClassVar[bool] = False
    interpolation: ClassVar[str]
    stability: ClassVar[float]
    method: ClassVar[str]

    def __init__(self, loop, lines, step: float, steps: int, *, substeps: int = 1):
        self.loop, self.lines, self.h, self.steps, self.substeps = loop, lines, float(step), int(steps), int(substeps)
        self.statistics = {"rhs_evaluations": 0}

    @abstractmethod
    def evaluate(self, k: int, x: np.ndarray) -> np.ndarray:
        """At t_k: record the transmitted signals of x (width, N); return τ(t_k) (m, N)."""

    @abstractmethod
    def advance(self, k: int, x: np.ndarray) -> None:
        """Move x from t_k to t_{k+1} in place (after :meth:`evaluate` at the same k)."""

    def stable_step(self) -> tuple[float, int, str, float]:
        """The largest step that keeps the update stable on the closed loop's undelayed part.

        Returns (h_max, col, label, rate): h_max = :attr:`stability` / max_i r_i with r_i the
        largest undelayed closed-loop rate of agent i (the protocol's d_w,i and d_b,i, the
        controller's k or K / λ_min(M_i); see the subclass docstrings), the state column of the
        agent attaining it, which rate it is and its value (1/s). A necessary condition: the
        delayed couplings are left out.
        """
        values, labels = self.loop.local_rates()
        flat = int(np.argmax(values))
        which, col = np.unravel_index(flat, values.shape)
        rate = float(values[which, col])
        h_max = self.stability / rate if rate > 0 else math.inf
        return h_max, int(col), str(labels[which, col]), rate


class SampledStepper(Stepper):
    """Zero-order hold at the sample instants (the paper's digital controller).

    Stability of the step: at a sample, forward Euler on v̇_i = -d_b,i v_i + (delayed) needs
    h d_b,i < 2; the held reference q̇_r = ... - d_w,i q_i gives q_i the factor 1 - h d_w,i per
    sample (h d_w,i < 2); a held torque -K s_i on M_i ṡ_i needs h K < 2 λ_min(M_i), and -k s_i
    on a double integrator h k < 2.
    """

    name: ClassVar[str] = "sampled"
    interpolation: ClassVar[str] = "linear"
    stability: ClassVar[float] = EULER_REAL_STABILITY
    method: ClassVar[str] = "zero-order hold with forward-Euler observer"
    packets: ClassVar[bool] = True

    def __init__(self, loop, lines, step, steps, *, substeps=1):
        super().__init__(loop, lines, step, steps, substeps=substeps)
        self.rates = np.zeros((loop.layout.width, loop.n))
        self.tau = np.zeros((loop.m, loop.n))
        # the forward-Euler increment's buffer, and h as a 0-d array (a Python float operand
        # takes numpy's scalar promotion, half a microsecond more per call)
        self._increment = np.empty_like(self.rates[loop.layout.internal])
        self._h = np.array(self.h)
        #: the fused step of arms (:class:`native.NativeArmStep` or :class:`kernels.SampledArmStep`), or None
        self.fused = fused_arm_step(loop, lines, self.h, self.substeps)
        if self.fused is not None:
            # the same update in a few calls: the generic pieces are not used
            self.evaluate, self.advance, self.statistics = self.fused.evaluate, self.fused.advance, self.fused.statistics

    def evaluate(self, k, x):
        self.lines.record(k, x[self.loop.transmitted])
        self.loop.controls(x, self.lines.sums(k, 0.0), self.rates, self.tau)
        self.statistics["rhs_evaluations"] += 1
        return self.tau

    def advance(self, k, x):
        internal = self.loop.layout.internal
        # observer and adaptation: forward Euler at the sample instant
        np.multiply(self.rates[internal], self._h, self._increment)
        states = x[internal]
        np.add(states, self._increment, states)
        # the plant under the held torque
        self.loop.held_plant_step(x, self.tau, self.h, self.substeps)


def fused_arm_step(loop, lines, step: float, substeps: int):
    """The fused sampled step when it computes exactly what :class:`SampledStepper` does, else
    None: the paper's protocol and Slotine-Li's law on one group of planar arms without gravity,
    on constant links whose delays are whole multiples of the step (no interpolation), without
    a leader. The compiled step (:class:`native.NativeArmStep`) when it is built and allowed,
    for any number of arms; else the numpy kernel (:class:`kernels.SampledArmStep`) for arms
    that use the dense kernels."""
    from . import native
    from .controllers import SlotineLi
    from .kernels import SampledArmStep
    from .links import ConstantDelayLines
    from .models import _Planar2Plant
    from .protocol import PaperProtocol

    if type(loop.protocol) is not PaperProtocol or len(loop.groups) != 1:
        return None
    grp = loop.groups[0]
    plant = grp.plant
    if not (type(grp.controller) is SlotineLi and isinstance(plant, _Planar2Plant) and not plant.gravity):
        return None
    kernel = native.NativeArmStep if native.available() else SampledArmStep
    if kernel is SampledArmStep and not plant.dense:
        return None
    if not (type(lines) is ConstantDelayLines and lines.interpolation == "exact"):
        return None
    links, lay = loop.links, loop.layout
    if links.leader_to.size or lay.names != ("q", "qdot", "v", "ahat") or lay.width != 10:
        return None
    if loop.transmitted != slice(0, 6):
        return None
    proto, gains = loop.protocol, grp.controller.gains
    return kernel(a=plant.a, K=gains["K"], Gamma=gains["Gamma"], d_w=proto.d_w, d_b=proto.d_b,
                  d_t=proto.d_t, to=links.to, frm=links.frm, w=links.w, b=links.b,
                  lag=np.rint(lines.lag).astype(np.int64), history=lines.history, h=step, substeps=substeps)


@dataclass
class _Split:
    """The agents whose step k holds breakpoints, and the pieces their step is cut into.

    cols : (R,) sorted state columns of those agents; pieces : (R, P + 1) piece ends in steps
    (padded with the step's end); count : (R,) pieces per agent; node : (R, P - 1) ids of the
    stored points at the inner piece ends (-1 padding); jump : (R, P - 1) whether an input of
    the agent jumps at that inner end (order 0), so that its inputs from above differ from
    those from below there.
    """

    cols: np.ndarray
    pieces: np.ndarray
    count: np.ndarray
    node: np.ndarray
    jump: np.ndarray


class ContinuousStepper(Stepper):
    """Classical RK4 on the closed-loop delay equation, fourth order for any constant delays.

    Stability of the step: the undelayed part of agent i's loop has the real eigenvalues
    -d_b,i (observer), -d_w,i (positions, through q̇_r) and -k (Remark 3's ṡ = -k s) or about
    -K / λ(M_i) (Slotine-Li's M ṡ = -K s); RK4 is stable on -λ h only for λ h < 2.785.

    Breakpoints. With zero history the input w_ij q_j(t - T_ij) jumps at t = T_ij, so the
    receiver's q̈ jumps there; that kink reaches the next receiver at T_ij + T_jk as a jump of
    its input's derivative, and so on, one derivative smoother per link. A step across a
    breakpoint of order d (jump in the d-th derivative of an input) has a local error
    O(h^(d+1)), so orders 0, 1 and 2 are split at (order 3 already gives O(h^4)). With the
    constant history the input is continuous at T_ij and only its derivative jumps, so every
    order is one higher and one level of sums of delays fewer is split at.
    """

    name: ClassVar[str] = "continuous"
    interpolation: ClassVar[str] = "hermite"
    stability: ClassVar[float] = RK4_REAL_STABILITY
    method: ClassVar[str] = "classical RK4"
    #: highest order of input breakpoints the steps are split at
    breakpoint_order: ClassVar[int] = 2

    def __init__(self, loop, lines, step, steps, *, substeps=1, breakpoint_order=None):
        super().__init__(loop, lines, step, steps, substeps=substeps)
        if breakpoint_order is not None:
            self.breakpoint_order = int(breakpoint_order)
        shortest = lines.shortest_delay
        if self.h > shortest * (1.0 + 1e-12):
            raise ValueError(f"the step {self.h} s must not exceed the smallest delay {shortest} s in continuous mode")
        self.tau = np.zeros((loop.m, loop.n))
        self._cached = None
        self._k1 = None
        self._plan_breakpoints()
        self.statistics["split_steps"] = len(self._splits)
        # a split piece's two link reads (midpoint, end) are independent; with several threads
        # allowed, pieces of many links read them at once (numpy's gathers release the GIL)
        links_per_agent = loop.links.to.size / max(1, loop.n)
        self._concurrent_agents = (math.ceil(CONCURRENT_READS / max(links_per_agent, 1e-300))
                                   if kernel_threads() > 1 else math.inf)

    # ------------------------------------------------------------------ breakpoints
    def _plan_breakpoints(self):
        rows, tau, order = self.lines.breakpoints(self.breakpoint_order, float(self.steps))
        near = np.rint(tau)
        aligned = np.abs(tau - near) <= 1e-9 * np.maximum(1.0, tau)
        # on the grid: only a jump of an input needs care (one-sided derivatives at that point)
        self._jumps = {int(k) for k in near[aligned & (order == 0)]}
        rows, tau, order = rows[~aligned], tau[~aligned], order[~aligned]
        ids = self.lines.plan_nodes(rows, tau) if rows.size else np.zeros(0, dtype=np.int64)
        self._splits: dict[int, _Split] = {}
        if rows.size == 0:
            return
        step = np.floor(tau).astype(np.int64)
        srt = np.lexsort((tau, rows, step))
        rows, tau, step, ids, order = rows[srt], tau[srt], step[srt], ids[srt], order[srt]
        bounds = np.flatnonzero(np.diff(step)) + 1
        for chunk in np.split(np.arange(rows.size), bounds):
            k = int(step[chunk[0]])
            r, t, i = rows[chunk], tau[chunk], ids[chunk]
            uniq, first, count = np.unique(r, return_index=True, return_counts=True)
            width = int(count.max())
            pieces = np.full((uniq.size, width + 2), float(k + 1))
            pieces[:, 0] = k
            node = np.full((uniq.size, width), -1, dtype=np.int64)
            jump = np.zeros((uniq.size, width), dtype=bool)
            pos = np.arange(r.size) - np.repeat(first, count)
            owner = np.repeat(np.arange(uniq.size), count)
            pieces[owner, pos + 1] = t
            node[owner, pos] = i
            jump[owner, pos] = order[chunk] == 0
            self._splits[k] = _Split(cols=uniq, pieces=pieces, count=count + 1, node=node, jump=jump)

    # ------------------------------------------------------------------ the step
    def _rate(self, loop, x, sums):
        self.statistics["rhs_evaluations"] += 1
        tau = np.empty((self.loop.m, x.shape[1]))
        return loop.rate(x, sums, tau), tau

    def evaluate(self, k, x):
        lines, trans = self.lines, self.loop.transmitted
        jump = k in self._jumps
        sums = self._cached if (self._cached is not None and not jump) else lines.sums(k, 0.0, side="right")
        self._k1, self.tau = self._rate(self.loop, x, sums)
        left = None
        if jump and self._cached is not None:
            # an input switches on exactly at t_k: the derivative from below uses the inputs before it
            left = self._rate(self.loop, x, self._cached)[0][trans]
        lines.record(k, x[trans], self._k1[trans], left)
        return self.tau

    def advance(self, k, x):
        h, lines, loop = self.h, self.lines, self.loop
        k1 = self._k1
        split = self._splits.get(k)
        if split is not None and 2 * split.cols.size > x.shape[1]:
            self._advance_mostly_split(k, x, split)
            return
        half = lines.sums(k, 0.5)
        k2, _ = self._rate(loop, x + (0.5 * h) * k1, half)
        k3, _ = self._rate(loop, x + (0.5 * h) * k2, half)
        end = lines.sums(k, 1.0, side="left")
        k4, _ = self._rate(loop, x + h * k3, end)
        if split is not None:
            y0, k1_cols = x[:, split.cols], k1[:, split.cols]
        k2 += k3
        k2 *= 2.0
        k2 += k1
        k2 += k4
        x += (h / 6.0) * k2
        if split is not None:
            x[:, split.cols] = self._split_step(split, y0, k1_cols)[0]
        self._cached = end

    def _advance_mostly_split(self, k: int, x: np.ndarray, split: _Split) -> None:
        """Step k when most agents' step holds breakpoints: the others take the plain RK4 step
        on their own, their link sums read for them only, and the split agents their pieces,
        instead of every agent stepping first and the split ones again (in this part of a run
        most reads see an extra point and go the general way, so that first step cost two
        general reads of all links: 10,000 double integrators, the first 2.5 s took 5.9-8.0 s
        instead of 6.5-10.6 s in interleaved runs)."""
        k1 = self._k1
        n = x.shape[1]
        rest = np.setdiff1d(np.arange(n), split.cols, assume_unique=True)
        ends = np.empty((self.lines.width, n))       # every agent's inputs at t_{k+1} from below
        # the others' step is a split step of one piece, [t_k, t_{k+1}]
        whole = _Split(cols=rest, pieces=np.tile([float(k), float(k + 1)], (rest.size, 1)),
                       count=np.ones(rest.size, dtype=np.int64), node=np.zeros((rest.size, 0), dtype=np.int64),
                       jump=np.zeros((rest.size, 0), dtype=bool))
        for part in (whole, split):
            if part.cols.size:
                x[:, part.cols], ends[:, part.cols] = self._split_step(part, x[:, part.cols], k1[:, part.cols])
        self._cached = ends

    def _split_step(self, split: _Split, y: np.ndarray, k1_first: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """RK4 over each piece of the split agents' step, inputs one-sided at the piece ends.

        ``y`` (width, R) is their state at t_k and ``k1_first`` its derivative there (valid for
        the first piece); returns their state at t_{k+1} and their inputs there from below (the
        link sums their last piece ended with). Where no input jumps at a piece end the
        inputs are continuous there, so the next piece starts from the inputs and the derivative
        the previous piece ended with (one read of the links fewer per piece)."""
        lines, trans, h = self.lines, self.loop.transmitted, self.h
        y = y.copy()
        last = np.empty((self.lines.width, split.cols.size))     # each agent's inputs at t_{k+1}
        ends = np.zeros((self.lines.width, split.cols.size))     # each agent's inputs at its last piece end
        below = np.zeros_like(y)                                  # and its derivative from below there
        for piece in range(int(split.count.max())):
            act = np.flatnonzero(split.count > piece)
            cols = split.cols[act]
            sub = self.loop.restricted(cols)
            a, b = split.pieces[act, piece], split.pieces[act, piece + 1]
            delta = (b - a) * h
            ya = y[:, act]
            if piece == 0:
                k1 = k1_first[:, act]
            else:
                jumps = split.jump[act, piece - 1]
                if jumps.any():
                    start = ends[:, act]
                    start[:, jumps] = lines.sums_at(cols[jumps], a[jumps], side="right")
                    k1, _ = self._rate(sub, ya, start)
                else:
                    k1 = below[:, act]
                lines.record_nodes(split.node[act, piece - 1], ya[trans], below[trans][:, act], k1[trans])
            if cols.size >= self._concurrent_agents:
                later = beside(lines.sums_at, cols, b, side="left")
                mid = lines.sums_at(cols, 0.5 * (a + b), side="right")
                end = later.result()
            else:
                mid = lines.sums_at(cols, 0.5 * (a + b), side="right")
                end = None
            k2, _ = self._rate(sub, ya + (0.5 * delta) * k1, mid)
            k3, _ = self._rate(sub, ya + (0.5 * delta) * k2, mid)
            if end is None:
                end = lines.sums_at(cols, b, side="left")
            k4, _ = self._rate(sub, ya + delta * k3, end)
            yb = ya + (delta / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
            y[:, act] = yb
            inner = split.count[act] > piece + 1
            last[:, act[~inner]] = end[:, ~inner]
            if inner.any():
                # the derivative from below at the piece end, for the stored point there
                at = act[inner]
                ends[:, at] = end[:, inner]
                below[:, at] = self._rate(self.loop.restricted(cols[inner]), yb[:, inner], end[:, inner])[0]
        return y, last


#: mode name -> stepper class
STEPPERS = {cls.name: cls for cls in (SampledStepper, ContinuousStepper)}
