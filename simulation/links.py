"""Per-link delay buffers: the delayed signals q_j(t - T_ij), q̇_j(t - T_ij), v_j(t - T_ij).

Every agent's transmitted signals z_j = [q_j, q̇_j, v_j] (and, for Hermite interpolation,
their time derivatives) are stored once per grid point in a ring buffer of
``ceil(max T / h) + 3`` slots. A link reads its sender's row at its own delay; all links are read
with one ``np.take`` and summed into their receivers with one (sparse or dense) matrix
product, so no Python loop over agents or links runs inside a time step.

Delays that are not whole multiples of the step are read between grid points:

* ``"linear"`` (sampled mode): linear interpolation between the two neighbouring samples;
* ``"hermite"`` (continuous mode): cubic Hermite interpolation from values and derivatives at
  the two neighbouring grid points (local error O(h^4), matching RK4).

When every delay is a multiple of the step the reads are exact grid values and the result
records ``"exact"``.

History (t - T_ij < 0): ``"zero"`` (the paper's convention, Section III-A) or ``"constant"``
(z_j(0)); its derivative is zero in both cases. A step uses the history for the whole step when
``t_k + offset h < T_ij`` (offset 0 in sampled mode, 1/2 in continuous mode), so that each
RK4 step sees a smooth input when the delays are multiples of the step.
"""
from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp

__all__ = ["DelayLines", "hermite_weights"]

#: Relative tolerance for calling T / h a whole number.
WHOLE_STEP_TOL = 1e-9
#: Receivers x links products up to this size use a dense matrix (faster for small networks).
DENSE_LIMIT = 65536


def hermite_weights(s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Cubic Hermite basis h00, h10, h01, h11 at local coordinate s in [0, 1]."""
    s2, s3 = s * s, s * s * s
    return 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, -2 * s3 + 3 * s2, s3 - s2


class DelayLines:
    """Ring buffer of transmitted signals and the weighted sums over received links.

    Parameters
    ----------
    n : int
        Number of (flattened) agents N.
    to, frm : (E,) int arrays
        Receiver and sender of each link.
    delay : (E,) array
        T_ij (s); each must be >= ``step`` when ``interpolation="hermite"``.
    column_weights : (E, c) array
        Weight of each link for each signal column (w_ij for q and q̇ columns, b_ij for v).
    history : (E, c) array
        Value a link delivers while t - T_ij < 0.
    step : float
        Grid spacing h (s).
    interpolation : "linear" or "hermite"
    switch_offset : float
        Grid offset of the history switch (0 sampled, 0.5 continuous).
    initial : (N, c) array
        z(0), written at grid point 0; older slots hold the history.
    """

    def __init__(self, n: int, to, frm, delay, column_weights, history, step: float, *,
                 interpolation: str, switch_offset: float, initial: np.ndarray):
        self.n = int(n)
        self.step = float(step)
        self.to = np.asarray(to, dtype=np.int64)
        self.frm = np.asarray(frm, dtype=np.int64)
        ratio = np.asarray(delay, dtype=float) / self.step
        whole = np.floor(ratio + WHOLE_STEP_TOL * np.maximum(1.0, ratio))
        theta = ratio - whole
        theta[np.abs(theta) <= WHOLE_STEP_TOL * np.maximum(1.0, ratio)] = 0.0
        self.whole = whole.astype(np.int64)
        self.theta = theta
        self.ratio = whole + theta
        self.exact = bool(np.all(theta == 0.0))
        if interpolation not in ("linear", "hermite"):
            raise ValueError(f"interpolation must be 'linear' or 'hermite', got {interpolation!r}")
        self.hermite = interpolation == "hermite"
        if self.to.size and self.hermite and np.any(self.ratio < 1.0):
            raise ValueError(f"the step {self.step} s must not exceed the smallest delay "
                             f"{float(np.min(delay))} s in continuous mode")
        self.interpolation = "exact" if self.exact else ("cubic Hermite" if self.hermite else "linear")
        self.weights = np.asarray(column_weights, dtype=float)
        self.history = np.asarray(history, dtype=float)
        self.switch_offset = float(switch_offset)
        self.history_steps = int(math.ceil(float(self.ratio.max()))) + 1 if self.to.size else 0
        self.slots = (int(self.whole.max()) if self.to.size else 0) + 3
        cols = self.weights.shape[1]
        self.ncols = cols
        init = np.asarray(initial, dtype=float)
        # prefill: history rows of the senders in every slot (finite values with zero weight at most)
        fill = np.zeros((self.n, cols))
        if self.to.size:
            fill[self.frm] = self.history
        self.values = np.tile(fill, (self.slots, 1))
        self.values[: self.n] = init
        # derivatives at grid points: right limits (left end of an interval) and left limits (right
        # end); they differ only where the zero history switches on (t = T_ij), where q̈ and v̇ jump
        self.derivs = np.zeros((self.slots * self.n, cols)) if self.hermite else None
        self.derivs_left = np.zeros((self.slots * self.n, cols)) if self.hermite else None
        e = self.to.size
        if self.n * max(e, 1) <= DENSE_LIMIT:
            mat = np.zeros((self.n, e))
            mat[self.to, np.arange(e)] = 1.0
            self.sum_matrix = mat
        else:
            self.sum_matrix = sp.csr_matrix((np.ones(e), (self.to, np.arange(e))), shape=(self.n, e))
        self._plans = {}

    # ------------------------------------------------------------------ grid bookkeeping
    def _plan(self, c: float):
        """Per-link read plan for stage time t_k + c h: (left offset, s, weights or None)."""
        plan = self._plans.get(c)
        if plan is not None:
            return plan
        x = c - self.theta
        pos = x > 0
        left = np.where(pos, -self.whole, -self.whole - 1)
        s = np.where(pos, x, 1.0 + x)
        size = self.slots * self.n
        base_left = (left * self.n + self.frm) % size
        base_right = ((left + 1) * self.n + self.frm) % size
        if np.all(s == 1.0):
            plan = ("node", base_right, None)
        elif self.hermite:
            h00, h10, h01, h11 = hermite_weights(s)
            plan = ("hermite", (base_left, base_right),
                    (h00[:, None], self.step * h10[:, None], h01[:, None], self.step * h11[:, None]))
        else:
            plan = ("linear", (base_left, base_right), ((1.0 - s)[:, None], s[:, None]))
        self._plans[c] = plan
        return plan

    def push(self, k: int, values: np.ndarray, derivs: np.ndarray | None = None,
             derivs_left: np.ndarray | None = None) -> None:
        """Store z(t_k) and, in Hermite mode, its derivative at grid point k (right limit
        ``derivs`` and left limit ``derivs_left``, default equal)."""
        start = (k % self.slots) * self.n
        self.values[start: start + self.n] = values
        if self.hermite:
            self.derivs[start: start + self.n] = derivs
            self.derivs_left[start: start + self.n] = derivs if derivs_left is None else derivs_left

    def delayed(self, k: int, c: float = 0.0) -> np.ndarray:
        """(E, c) delayed signals z_frm(t_k + c h - T) of every link."""
        kind, idx, wts = self._plan(c)
        size = self.slots * self.n
        shift = (k % self.slots) * self.n
        if kind == "node":
            out = np.take(self.values, (idx + shift) % size, axis=0)
        else:
            il = (idx[0] + shift) % size
            ir = (idx[1] + shift) % size
            vals = self.values
            if kind == "linear":
                out = wts[0] * np.take(vals, il, axis=0) + wts[1] * np.take(vals, ir, axis=0)
            else:
                out = (wts[0] * np.take(vals, il, axis=0) + wts[1] * np.take(self.derivs, il, axis=0)
                       + wts[2] * np.take(vals, ir, axis=0) + wts[3] * np.take(self.derivs_left, ir, axis=0))
        if k <= self.history_steps:
            early = (k + self.switch_offset) < self.ratio
            if early.any():
                out = np.where(early[:, None], self.history, out)
        return out

    def aggregate(self, k: int, c: float = 0.0) -> np.ndarray:
        """(N, c) weighted sums over received links of the delayed signals at t_k + c h."""
        if not self.to.size:
            return np.zeros((self.n, self.ncols))
        return self.sum_matrix @ (self.weights * self.delayed(k, c))
