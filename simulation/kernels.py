"""Small-network kernels: one sampled step of a few agents in a few dense products.

For a handful of agents every numpy call costs the same (about half a microsecond) whatever
its size, so a step's cost is its number of calls. These kernels rewrite the step's maths as
a short chain of

* **linear maps with per-agent coefficients**, evaluated for every agent and every output at
  once as one product of a dense block-diagonal matrix with a stacked buffer
  (:class:`DiagonalMap`; the matrix has (rows x n) x (columns x n) entries, so this pays only
  for small n, see :data:`DENSE_AGENTS`), and
* **elementwise products, one sine and one division** on stacked buffers of equal shapes
  (broadcasting costs about twice a same-shape operation at this size).

Each buffer is one flat array of ``rows x n`` numbers, row r holding one quantity for agents
0..n-1; the maps read and write whole buffers, so no array is sliced or copied in the loop.
Products and gathers are called as array methods (``m.dot(x, out=)``, ``a.take(i, out=)``):
the functions ``np.dot`` and ``np.take`` add numpy's dispatch, 0.3 and 1.5 us a call here.

:class:`ArmHoldKernel` is the planar arm's zero-order-hold step (classical RK4 under a held
torque, written in its Runge-Kutta-Nystroem form) for arms without gravity; the batched plant
(:class:`simulation.models.Plant`) uses it for small groups and its elementwise step otherwise.
:class:`SampledArmStep` is the whole sampled step; where the compiled step
(:mod:`simulation.native`) is built, that one runs instead.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["ArmHoldKernel", "DENSE_AGENTS", "DiagonalMap", "RegressorKernel", "SampledArmStep"]

#: Largest group of agents the dense kernels are used for: their matrices grow as n^2 while
#: the elementwise code's calls grow as n, and they cross near 16 agents on a 2-core machine.
DENSE_AGENTS = 12


class DiagonalMap:
    """A linear map between stacked buffers with per-agent coefficients.

    Maps an input buffer of ``cols`` rows to an output buffer of ``rows`` rows (each row n
    numbers, one per agent): output row o of agent i is sum_r coef[o, r][i] * input row r of
    agent i. Stored as a dense (rows n) x (cols n) matrix whose blocks are diagonal, so that
    the whole map is one matrix-vector product.

    Parameters
    ----------
    rows, cols : int
        Rows of the output and input buffers.
    n : int
        Agents.
    """

    def __init__(self, rows: int, cols: int, n: int):
        self.rows, self.cols, self.n = rows, cols, n
        self.matrix = np.zeros((rows * n, cols * n))
        self._diag = np.arange(n)

    def add(self, out_row: int, in_row: int, coef) -> None:
        """Add ``coef`` (scalar or (n,)) to the coefficient of input row ``in_row`` in output row ``out_row``."""
        d = self._diag
        self.matrix[out_row * self.n + d, in_row * self.n + d] += coef


def _rk4_nystroem(h: float) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
    """Classical RK4 on y = (q, u), u = q̇, q̈ = f(q, u), written on accelerations only.

    With stage accelerations a_s = f(Q_s, U_s):
        U_1 = u,              Q_1 = q
        U_s = u + c_s h a_{s-1},  Q_s = q + c_s h U_{s-1}        (c = 0, 1/2, 1/2, 1)
        q(h) = q + h u + h^2/6 (a_1 + a_2 + a_3),  u(h) = u + h/6 (a_1 + 2 a_2 + 2 a_3 + a_4),
    which is y + h/6 (k1 + 2 k2 + 2 k3 + k4) with k_s = (U_s, a_s) expanded (the same
    polynomial in h; only the rounding differs). Returns (c, q weights, u weights).
    """
    return (0.0, 0.5 * h, 0.5 * h, h), (h * h / 6.0,) * 3 + (0.0,), (h / 6.0, h / 3.0, h / 3.0, h / 6.0)


class ArmHoldKernel:
    """Classical RK4 steps of n planar arms without gravity under held torques, in few calls.

    The arm (:mod:`simulation.arm`) with x = q2 - delta, where a3 = rho cos delta and
    a4 = rho sin delta, has A = rho cos x and E = rho sin x, so with p = q̇1^2 and
    r = (q̇1 + q̇2)^2 its acceleration is q̈ = N / det with

        N1 = a2 τ1 - a2 τ2 - rho c τ2 + rho s a2 r + rho^2 c s p,
        N2 = a1 τ2 - a2 τ1 + rho c (2 τ2 - τ1) - rho s ((a1 - a2) p + a2 r) - rho^2 c s (p + r),
        det = a1 a2 - a2^2 - rho^2 c^2 = a1 a2 - a2^2 - rho^2 / 2 - rho^2 cos(2x) / 2,

    (c = cos x, s = sin x): linear, with per-agent coefficients, in the features
    c τ, τ, s p, s r, c s p, c s r, cos 2x and 1. One stage is then: square the stage
    velocities, one elementwise product with the stage's trigonometric rows, one product to N
    and det, one division; the stage velocities and the next trigonometric arguments are one
    more product (all linear in the accelerations), and the sines of a stage come from one call
    (sin(pi/2) = 1 gives the constant rows). The step is the Runge-Kutta-Nystroem form of
    classical RK4 (:func:`_rk4_nystroem`): the same update as the elementwise
    :meth:`Plant.held_step`, up to rounding.

    Parameters
    ----------
    a : (n, 4) array
        Minimal parameters (no gravity).
    h : float
        The RK4 step (s): the sample period over the number of substeps.
    """

    # input buffer B (rows, n) of the linear maps: the four stage accelerations (2 rows each,
    # the last stage first, so that the map after stage s reads rows from a_s on), then the
    # state q1, q2, q̇1, q̇2 (one copy in), 1 and delta (so that every map but the one to
    # (N, det) is shared by all agents)
    _Q1, _Q2, _U, _ONE, _DELTA, _B_ROWS = 8, 9, 10, 12, 13, 14
    # O: operands of the feature product, [τ, τ, W, W] with W = (q̇1, q̇1 + q̇2); then the
    # trigonometric arguments of the next stage (9 rows) and, at setup, of the stage after
    _TRIG_ROWS = 9
    # F: features [c τ (2), τ (2), s G (2), sin(2x) G (2)] with G = W^2 = (p, r), then the sines
    # [cos 2x, c, c, 1, 1, s, s, sin 2x, sin 2x] (the last eight multiply O row by row)
    _F_ROWS = 8 + _TRIG_ROWS
    _F_USED = 12                 # the map to (N, det) reads F up to the first constant row

    @classmethod
    def _acc_row(cls, s: int) -> int:
        """First row of B holding stage s's acceleration (0-based s)."""
        return 2 * (3 - s)

    def __init__(self, a: np.ndarray, h: float, *, operands: np.ndarray | None = None):
        a = np.asarray(a, dtype=float)
        n = self.n = a.shape[0]
        a1, a2, a3, a4 = (a[:, i] for i in range(4))
        rho, delta = np.hypot(a3, a4), np.arctan2(a4, a3)
        self.h = float(h)
        c, wq, wu = _rk4_nystroem(self.h)
        Q1, Q2, U, ONE, DELTA, nb = self._Q1, self._Q2, self._U, self._ONE, self._DELTA, self._B_ROWS
        half_pi = 0.5 * math.pi

        def trig_rows(m: np.ndarray, first: int, base: int, q2_terms) -> None:
            """Rows first.. of m (input rows from ``base``): the 9 arguments whose sines are F's
            trig rows, for the stage angle q2 = sum of (input row, coefficient) in q2_terms."""
            # rows: 2x + pi/2, x + pi/2 (x2), pi/2 (x2), x (x2), 2x (x2), with x = q2 - delta
            scale = (2.0, 1.0, 1.0, 0.0, 0.0, 1.0, 1.0, 2.0, 2.0)
            shift = (half_pi,) * 5 + (0.0,) * 4
            for k, (sc, sh) in enumerate(zip(scale, shift)):
                m[first + k, ONE - base] += sh
                m[first + k, DELTA - base] -= sc
                for row, coef in q2_terms:
                    m[first + k, row - base] += sc * coef

        def velocity_rows(m: np.ndarray, base: int, acc) -> None:
            """Rows 0..3 of m: W twice, for the stage velocity U = u + coef a (acc = (first row
            of a, coef), or None for U = u); input rows from ``base``."""
            for copy in (0, 2):
                m[copy, U - base] += 1.0              # q̇1
                m[copy + 1, U - base] += 1.0          # q̇1 + q̇2
                m[copy + 1, U + 1 - base] += 1.0
                if acc is not None:
                    row, coef = acc
                    m[copy, row - base] += coef
                    m[copy + 1, row - base] += coef
                    m[copy + 1, row + 1 - base] += coef

        # setup, from B rows q2.. : W of stage 1 and the trig arguments of stages 1 and 2
        # (Q_2 = q2 + h/2 u2)
        setup = np.zeros((4 + 2 * self._TRIG_ROWS, nb - Q2))
        velocity_rows(setup, Q2, None)
        trig_rows(setup, 4, Q2, ((Q2, 1.0),))
        trig_rows(setup, 4 + self._TRIG_ROWS, Q2, ((Q2, 1.0), (U + 1, c[1])))
        self._setup = setup
        # after stage s (a_s known), from B rows a_s.. : W of stage s + 1 and the trig
        # arguments of stage s + 2, Q_{s+2} = q2 + c_{s+2} h U_{s+1}, U_{s+1} = u + c_{s+1} h a_s
        self._next = []
        for s in range(3):
            base = self._acc_row(s)
            m = np.zeros((4 + (self._TRIG_ROWS if s < 2 else 0), nb - base))
            velocity_rows(m, base, (base, c[s + 1]))
            if s < 2:
                trig_rows(m, 4, base, ((Q2, 1.0), (U + 1, c[s + 2]), (base + 1, c[s + 2] * c[s + 1])))
            self._next.append(m)
        # features -> (N1, N2, det, det): the one map with per-agent coefficients
        nd = DiagonalMap(4, self._F_USED, n)
        ct1, ct2, t1, t2, sp, sr, csp, csr, cos2, one = 0, 1, 2, 3, 4, 5, 6, 7, 8, 11
        # F rows 6, 7 hold sin(2x) p and sin(2x) r = 2 c s p, 2 c s r
        nd.add(0, t1, a2); nd.add(0, t2, -a2); nd.add(0, ct2, -rho)
        nd.add(0, sr, rho * a2); nd.add(0, csp, 0.5 * rho**2)
        nd.add(1, t2, a1); nd.add(1, t1, -a2); nd.add(1, ct2, 2.0 * rho); nd.add(1, ct1, -rho)
        nd.add(1, sp, -rho * (a1 - a2)); nd.add(1, sr, -rho * a2)
        nd.add(1, csp, -0.5 * rho**2); nd.add(1, csr, -0.5 * rho**2)
        for row in (2, 3):
            nd.add(row, one, a1 * a2 - a2 * a2 - 0.5 * rho**2)
            nd.add(row, cos2, -0.5 * rho**2)
        self._nd = nd.matrix
        # final, from all of B: (q, q̇) at t + h
        fin = np.zeros((4, nb))
        for j, (q_row, u_row) in enumerate(((Q1, U), (Q2, U + 1))):
            fin[j, q_row] += 1.0
            fin[j, u_row] += self.h
            fin[2 + j, u_row] += 1.0
            for s in range(4):
                fin[j, self._acc_row(s) + j] += wq[s]
                fin[2 + j, self._acc_row(s) + j] += wu[s]
        self._final = fin

        b = self._b = np.zeros((nb, n))
        b[ONE] = 1.0
        b[DELTA] = delta
        # O followed by the trig arguments of two stages (a caller's buffer: it writes τ there)
        shape = (8 + 2 * self._TRIG_ROWS, n)
        if operands is None:
            operands = np.zeros(shape)
        elif operands.shape != shape or not operands.flags.c_contiguous:
            raise ValueError(f"operands must be a C-contiguous {shape} array, got {operands.shape}")
        o = self._o = operands
        f = self._f = np.zeros((self._F_ROWS, n))
        self._nd_out = np.empty(4 * n)
        self._state = np.empty((4, n))
        # views made once (a view costs a quarter of a small operation)
        self._o_tau = o[:4].reshape(2, 2, n)
        self._o_all = o[:8]
        self._o_w = o[4:8]
        self._o_next = o[4:8 + self._TRIG_ROWS]
        self._o_setup = o[4:]
        self._trig_now = o[8:8 + self._TRIG_ROWS]
        self._trig_later = o[8 + self._TRIG_ROWS:]
        self._f_used = f[:self._F_USED].reshape(-1)
        self._f_prod = f[:8]
        self._f_trig = f[8:]
        self._f_mult = f[8 + 1:]                     # the eight rows that multiply O
        self._nd_num, self._nd_den = self._nd_out[:2 * n].reshape(2, n), self._nd_out[2 * n:].reshape(2, n)
        self._b_from = [b[self._acc_row(s):] for s in range(3)]
        self._b_setup = b[Q2:]
        self._b_plant = b[Q1:ONE]
        self._b_acc = [b[self._acc_row(s):self._acc_row(s) + 2] for s in range(4)]
        # stages 1-3: the sines read next (stage 1's are used up by then), where k_s goes, the map
        # to the next stage's operands and where they go (stage 3's is w itself)
        self._stages = tuple(zip((self._trig_later, self._trig_now, self._trig_now), self._b_acc[:3], self._next,
                                 self._b_from, (self._o_next, self._o_next, self._o_w)))

        self.step, self.held_step = self._compile()

    def _compile(self):
        """(step, held_step): the step as closures over its buffers and bound methods, so that
        each numpy call costs only itself (looking up an attribute and binding a method add about
        a third to a small operation; 24 -> 21 us a step for six arms).

        ``step(y, tau, substeps)`` advances y = [q; q̇] (4, n) in place by ``substeps`` RK4 steps
        of h under τ (2, n); ``held_step(y, substeps)`` does the same with τ already written
        into rows 0..3 of the operands (τ twice), as :class:`SampledArmStep` writes it."""
        sin, div, mul, square = np.sin, np.divide, np.multiply, np.square
        b, w, operands, products, mult = self._b, self._o_w, self._o_all, self._f_prod, self._f_mult
        trig, now, num, den = self._f_trig, self._trig_now, self._nd_num, self._nd_den
        nd, f_used, a4 = self._nd_out, self._f_used, self._b_acc[3]
        nd_dot, setup_dot, final_dot = self._nd.dot, self._setup.dot, self._final.dot
        b_setup, o_setup, b_plant, o_tau, spare = self._b_setup, self._o_setup, self._b_plant, self._o_tau, self._state
        stages = tuple((sines, acc, m_next.dot, b_next, out) for sines, acc, m_next, b_next, out in self._stages)

        def held_step(y, substeps):
            # the last product writes the new state into y itself when y is one block of memory
            state = y if y.flags.c_contiguous else spare
            b_plant[...] = y
            for sub in range(substeps):
                if sub:
                    b_plant[...] = state
                setup_dot(b_setup, out=o_setup)
                sin(now, out=trig)
                # stages 1-3: features, (N, det), the sines of the stage after next, the
                # acceleration, the next stage's operands
                for sines, acc, next_dot, b_next, out in stages:
                    square(w, out=w)
                    mul(mult, operands, out=products)
                    nd_dot(f_used, out=nd)
                    sin(sines, out=trig)
                    div(num, den, out=acc)
                    next_dot(b_next, out=out)
                # stage 4
                square(w, out=w)
                mul(mult, operands, out=products)
                nd_dot(f_used, out=nd)
                div(num, den, out=a4)
                final_dot(b, out=state)
            if state is not y:
                y[...] = state

        def step(y, tau, substeps):
            o_tau[...] = tau                      # τ twice: the operands of c τ and of τ
            held_step(y, substeps)

        return step, held_step


class RegressorKernel:
    """Slotine-Li's (Y â, Y^T s) for n planar arms without gravity, in few calls.

    With c, sn = cos q2, sin q2, x = (2 ζ̇1 + ζ̇2, ζ̇1) and y = (q̇2 ζ1 + (q̇1 + q̇2) ζ2, -q̇1 ζ1)
    the regressor of eq. (3) (:func:`simulation.arm.regressor`) gives, with the rotated pair
    w_r = (c x_r - sn y_r) + i (sn x_r + c y_r),

        Y â   = (â1 ζ̇1 + â2 ζ̇2 + â3 Re w1 + â4 Im w1,  â2 (ζ̇1 + ζ̇2) + â3 Re w2 + â4 Im w2),
        Y^T s = (s1 ζ̇1,  s1 ζ̇2 + s2 (ζ̇1 + ζ̇2),  s1 Re w1 + s2 Re w2,  s1 Im w1 + s2 Im w2):

    a map gathers the inputs, the angles and x; one product gives y's terms and one sine the
    rotation's rows; one product rotates; a map forms (ζ̇, w) twice, one product multiplies them
    by the matching â and s entries and a last map sums (:class:`DiagonalMap` throughout).

    Parameters
    ----------
    n : int
        Arms.
    """

    # IN: q2, q̇1, q̇2, ζ1, ζ2, ζ̇1, ζ̇2, â1..â4, s1, s2, 1
    _Q2, _QD, _Z, _ZD, _AH, _S, _ONE, _IN = 0, 1, 3, 5, 7, 11, 13, 14
    # dot 1 output: angles (10), operands of the rotation (10), y factors (6 + 6), â/s gathers (14)
    _ANG, _OPR, _UU, _ZZ, _LEFT, _OUT1 = 0, 10, 20, 26, 32, 46

    def __init__(self, n: int):
        self.n = n
        half_pi = 0.5 * math.pi
        Q2, QD, Z, ZD, AH, S, ONE, IN = self._Q2, self._QD, self._Z, self._ZD, self._AH, self._S, self._ONE, self._IN
        ANG, OPR, UU, ZZ, LEFT = self._ANG, self._OPR, self._UU, self._ZZ, self._LEFT
        m1 = DiagonalMap(self._OUT1, IN, n)
        # angles: the rotation's rows are [c, c, sn, sn, c, c, c, sn, sn, sn]
        for k, is_cos in enumerate((1, 1, 0, 0, 1, 1, 1, 0, 0, 0)):
            m1.add(ANG + k, Q2, 1.0)
            if is_cos:
                m1.add(ANG + k, ONE, half_pi)
        # operands of the rotation: [x1, x2, x1, x2, P0, P1, P2, P0, P1, P2] (P written later)
        for base in (OPR, OPR + 2):
            m1.add(base, ZD, 2.0); m1.add(base, ZD + 1, 1.0)          # x1 = 2 ζ̇1 + ζ̇2
            m1.add(base + 1, ZD, 1.0)                                  # x2 = ζ̇1
        # y1 = q̇2 ζ1 + (q̇1 + q̇2) ζ2 = P0 + P1, y2 = -q̇1 ζ1 = P2, each twice
        for base in (0, 3):
            m1.add(UU + base, QD + 1, 1.0); m1.add(ZZ + base, Z, 1.0)
            m1.add(UU + base + 1, QD, 1.0); m1.add(UU + base + 1, QD + 1, 1.0); m1.add(ZZ + base + 1, Z + 1, 1.0)
            m1.add(UU + base + 2, QD, -1.0); m1.add(ZZ + base + 2, Z, 1.0)
        # â and s entries matching V = [ζ̇1, ζ̇2, ζ̇12, Re w1, Re w2, Im w1, Im w2]
        for k, row in enumerate((AH, AH + 1, AH + 1, AH + 2, AH + 2, AH + 3, AH + 3)):
            m1.add(LEFT + k, row, 1.0)
        for k, row in enumerate((S, S, S + 1, S, S + 1, S, S + 1)):
            m1.add(LEFT + 7 + k, row, 1.0)
        self._m1 = m1.matrix
        # rotation products R = [c x1, c x2, sn x1, sn x2, c P0, c P1, c P2, sn P0, sn P1, sn P2]
        # after IN in one buffer; map 2 forms [V, V]
        m2 = DiagonalMap(14, IN + 10, n)
        R = IN
        for base in (0, 7):
            m2.add(base, ZD, 1.0)
            m2.add(base + 1, ZD + 1, 1.0)
            m2.add(base + 2, ZD, 1.0); m2.add(base + 2, ZD + 1, 1.0)
            for r in range(2):
                # Re w_r = c x_r - sn y_r, Im w_r = sn x_r + c y_r
                y_terms = ((R + 7, R + 8), (R + 9,))[r]         # sn y_r
                cy_terms = ((R + 4, R + 5), (R + 6,))[r]        # c y_r
                m2.add(base + 3 + r, R + r, 1.0)
                for t in y_terms:
                    m2.add(base + 3 + r, t, -1.0)
                m2.add(base + 5 + r, R + 2 + r, 1.0)
                for t in cy_terms:
                    m2.add(base + 5 + r, t, 1.0)
        self._m2 = m2.matrix
        # sums of the 14 products: Y â (2 rows), Y^T s (4 rows)
        m3 = DiagonalMap(6, 14, n)
        for k in (0, 1, 3, 5):
            m3.add(0, k, 1.0)                                          # â1ζ̇1 + â2ζ̇2 + â3 Re w1 + â4 Im w1
        for k in (2, 4, 6):
            m3.add(1, k, 1.0)
        m3.add(2, 7, 1.0)
        m3.add(3, 8, 1.0); m3.add(3, 9, 1.0)
        m3.add(4, 10, 1.0); m3.add(4, 11, 1.0)
        m3.add(5, 12, 1.0); m3.add(5, 13, 1.0)
        self._m3 = m3.matrix

        self._in = np.zeros((IN + 10) * n)
        self._in[ONE * n:IN * n] = 1.0
        self._out1 = np.zeros(self._OUT1 * n)
        self._trig = np.empty(10 * n)
        self._right = np.empty(14 * n)
        self._prod = np.empty(14 * n)
        self._out = np.empty((6, n))
        b, o = self._in, self._out1
        self._in_q2 = b[:n]
        self._in_qd, self._in_z, self._in_zd = (b[k * n:(k + 2) * n].reshape(2, n) for k in (QD, Z, ZD))
        self._in_ah, self._in_s = b[AH * n:(AH + 4) * n].reshape(4, n), b[S * n:(S + 2) * n].reshape(2, n)
        self._in_main, self._rot = b[:IN * n], b[IN * n:]
        self._ang, self._opr, self._p_slots = o[:10 * n], o[OPR * n:(OPR + 10) * n], o[(OPR + 4) * n:(OPR + 10) * n]
        self._uu, self._zz, self._left = o[UU * n:(UU + 6) * n], o[ZZ * n:(ZZ + 6) * n], o[LEFT * n:]

    def products(self, q, qdot, zeta, zeta_dot, ahat, s):
        """(Y â (2, n), Y^T s (4, n)): views of one buffer, valid until the next call."""
        self._in_q2[...] = q[1]
        self._in_qd[...] = qdot
        self._in_z[...] = zeta
        self._in_zd[...] = zeta_dot
        self._in_ah[...] = ahat
        self._in_s[...] = s
        self._m1.dot(self._in_main, out=self._out1)
        np.multiply(self._uu, self._zz, out=self._p_slots)
        np.sin(self._ang, out=self._trig)
        np.multiply(self._trig, self._opr, out=self._rot)
        self._m2.dot(self._in, out=self._right)
        np.multiply(self._left, self._right, out=self._prod)
        self._m3.dot(self._prod, out=self._out.reshape(-1))
        return self._out[:2], self._out[2:]


class SampledArmStep:
    """The paper's whole sampled step for a few planar arms without gravity, in few calls.

    At the sample t_k = k h every agent transmits (q, q̇, v); the link sums
    S = (sum_j w_ij q_j, sum_j w_ij q̇_j, sum_j b_ij v_j) at t_k - T_ij (delays T_ij = L_ij h,
    whole multiples of h) give the observer (eq. 4), the reference (eq. 6) and Slotine-Li's law
    (eqs. 7, 10, 11):

        v̇ = S_v - d_b v,   ζ = q̇_r = d_T v - d_w q + S_q,   ζ̇ = q̈_r = d_T v̇ - d_w q̇ + S_q̇,
        s = q̇ - ζ,   τ = Y(q, q̇, ζ, ζ̇) â - K s,   â(t_k + h) = â - h Γ Y^T s,
        v(t_k + h) = v + h v̇,

    then the plant moves under the held τ by :class:`ArmHoldKernel` (the same RK4 steps as
    :meth:`Plant.held_step`). This is the update of :class:`simulation.steppers.SampledStepper`
    with :class:`simulation.protocol.PaperProtocol` and :class:`simulation.controllers.SlotineLi`,
    up to rounding.

    Buffers are (rows, n) arrays, row r one quantity for agents 0..n-1. The link reads are one
    gather from a ring of the last L + 1 samples (L the longest lag; slots not yet written hold
    the links' history) with precomputed flat indices for each ring position, one weighting and
    one product to the receivers. The linear parts with per-agent coefficients (ζ, ζ̇, -K s,
    -h Γ s, v(t_k + h) from S, q, q̇, v) are one :class:`DiagonalMap`; the regressor's terms
    (see :class:`RegressorKernel`) are small matrices shared by every agent times the (rows, n)
    buffer, so their cost does not grow as n^2.

    Parameters
    ----------
    a : (n, 4) array
        Minimal parameters (no gravity).
    K, Gamma, d_w, d_b, d_t : (n,) arrays
        Gains and the protocol's in-degrees d_w,i, d_b,i and D_T,i = 1 + sum_j w_ij T̂_ij.
    to, frm : (E,) int arrays
        Receiver and sender (0-based agents) of every link.
    w, b : (E,) arrays
        Link weights.
    lag : (E,) int array
        T_ij / h.
    history : (6, n) array
        What each agent's links deliver before their delay has passed (q, q̇, v rows).
    h : float
        The sample period (s).
    substeps : int
        RK4 steps of the plant per sample.
    """

    # rows of the buffer P: link sums S, the state x, the linear terms L, a row of ones, and
    # the rotation products of the regressor
    _S, _X, _L, _ONE, _R, _P_ROWS = 0, 6, 16, 26, 27, 37
    _X_ROWS = 10                 # q1, q2, q̇1, q̇2, v1, v2, â1..â4 (the state's layout)
    # rows of L: ζ (2), ζ̇ (2), t = -K s (2), σ = -h Γ s (2), v(t_k + h) (2)
    _ZETA, _ZETA_D, _T, _SIGMA, _VN = 0, 2, 4, 6, 8
    # rows of the regressor's first buffer: angles, rotation operands, factors of y, left factors
    _ANG, _OPR, _UU, _ZZ, _LEFT, _OUT1 = 0, 10, 20, 26, 32, 54
    _RIGHT = 22                  # [V, V, 1 x 8]: the right factors of the 22 products

    def __init__(self, *, a, K, Gamma, d_w, d_b, d_t, to, frm, w, b, lag, history, h, substeps):
        a = np.asarray(a, dtype=float)
        n = self.n = a.shape[0]
        to, frm, lag = (np.asarray(v, dtype=np.int64) for v in (to, frm, lag))
        e = to.size
        self.h, self.substeps = float(h), int(substeps)
        # controls: v, â at t_k + h (6 rows), then τ twice, which are the plant's first operand
        # rows, so the controls' last product hands τ to the plant without a copy
        self._controls = np.zeros((6 + 8 + 2 * ArmHoldKernel._TRIG_ROWS, n))
        self._plant = ArmHoldKernel(a, self.h / self.substeps, operands=self._controls[6:])
        # ring of the transmitted rows: slots k mod R, R = L + 1, so a read at t_k - L h never
        # meets a slot written after it; unwritten slots hold the history
        slots = self._slots = int(lag.max(initial=0)) + 1
        self._ring = np.tile(np.asarray(history, dtype=float)[None], (slots, 1, 1))
        self._ring_flat = self._ring.reshape(-1)
        ring_pos = (np.arange(slots)[:, None, None] - lag[None, None, :]) % slots
        rows = np.arange(6)[None, :, None]
        self._table = np.ascontiguousarray((ring_pos * (6 * n) + rows * n + frm[None, None, :]).reshape(slots, 6 * e))
        self._gathered = np.empty((6, e))
        self._gathered_flat = self._gathered.reshape(-1)
        self._link_weights = np.vstack([np.tile(np.asarray(w, dtype=float), (4, 1)),
                                        np.tile(np.asarray(b, dtype=float), (2, 1))])
        self._to_receiver = np.zeros((e, n))
        self._to_receiver[np.arange(e), to] = 1.0

        P = self._p = np.zeros((self._P_ROWS, n))
        P[self._ONE] = 1.0
        S, X, L, ONE, R = self._S, self._X, self._L, self._ONE, self._R
        self._p_sums = P[S:S + 6]
        self._p_x = P[X:X + self._X_ROWS]
        self._p_linear_in = P[S:X + 6].reshape(-1)          # S, q, q̇, v
        self._p_linear_out = P[L:L + 10].reshape(-1)
        self._p_m1_in = P[X:ONE + 1]
        self._p_m2_in = P[X:R + 10]
        self._p_rot = P[R:R + 10]

        # the linear terms, per-agent coefficients, from the input rows S (0..5), q (6, 7),
        # q̇ (8, 9), v (10, 11)
        K, Gamma, d_w, d_b, d_t = (np.asarray(v, dtype=float) for v in (K, Gamma, d_w, d_b, d_t))
        lin = DiagonalMap(10, 12, n)
        for r in range(2):
            sq, sqd, sv, q, qd, v = r, 2 + r, 4 + r, 6 + r, 8 + r, 10 + r
            zeta = ((sq, 1.0), (q, -d_w), (v, d_t))                       # eq. (6)
            s = ((qd, 1.0),) + tuple((row, -coef) for row, coef in zeta)  # eq. (7)
            for row, coef in zeta:
                lin.add(self._ZETA + r, row, coef)
            for row, coef in ((sqd, 1.0), (sv, d_t), (qd, -d_w), (v, -d_t * d_b)):   # d/dt eq. (6), eq. (4)
                lin.add(self._ZETA_D + r, row, coef)
            for row, coef in s:
                lin.add(self._T + r, row, -K * coef)
                lin.add(self._SIGMA + r, row, -self.h * Gamma * coef)
            lin.add(self._VN + r, v, 1.0 - self.h * d_b)
            lin.add(self._VN + r, sv, self.h)
        self._linear = lin.matrix

        # the regressor's maps, shared by every agent (rows of their inputs relative to x's first)
        q2, qd1, qd2, ah = 1, 2, 3, 6
        zeta, zeta_d, t_row, sigma, vn = (10 + off for off in (self._ZETA, self._ZETA_D, self._T, self._SIGMA,
                                                              self._VN))
        one = ONE - X
        half_pi = 0.5 * math.pi
        m1 = np.zeros((self._OUT1, one + 1))
        for k, is_cos in enumerate((1, 1, 0, 0, 1, 1, 1, 0, 0, 0)):   # [c, c, sn, sn, c, c, c, sn, sn, sn]
            m1[self._ANG + k, q2] = 1.0
            m1[self._ANG + k, one] = half_pi if is_cos else 0.0
        for base in (self._OPR, self._OPR + 2):                        # x1 = 2 ζ̇1 + ζ̇2, x2 = ζ̇1
            m1[base, zeta_d] = 2.0
            m1[base, zeta_d + 1] = 1.0
            m1[base + 1, zeta_d] = 1.0
        for base in (0, 3):            # y1 = q̇2 ζ1 + (q̇1 + q̇2) ζ2 = P0 + P1, y2 = -q̇1 ζ1 = P2
            uu, zz = self._UU + base, self._ZZ + base
            m1[uu, qd2] = 1.0
            m1[zz, zeta] = 1.0
            m1[uu + 1, qd1] = m1[uu + 1, qd2] = 1.0
            m1[zz + 1, zeta + 1] = 1.0
            m1[uu + 2, qd1] = -1.0
            m1[zz + 2, zeta] = 1.0
        left = self._LEFT
        for k, row in enumerate((ah, ah + 1, ah + 1, ah + 2, ah + 2, ah + 3, ah + 3)):   # â against V
            m1[left + k, row] = 1.0
        for k, row in enumerate((sigma, sigma, sigma + 1, sigma, sigma + 1, sigma, sigma + 1)):   # σ against V
            m1[left + 7 + k, row] = 1.0
        for k, row in enumerate((t_row, t_row + 1, ah, ah + 1, ah + 2, ah + 3, vn, vn + 1)):   # carried on
            m1[left + 14 + k, row] = 1.0
        self._m1 = m1
        # V = [ζ̇1, ζ̇2, ζ̇1 + ζ̇2, Re w1, Re w2, Im w1, Im w2] twice, then ones, from x, L, 1 and the
        # rotation products [c x1, c x2, sn x1, sn x2, c P0, c P1, c P2, sn P0, sn P1, sn P2]
        rot = R - X
        m2 = np.zeros((self._RIGHT, rot + 10))
        for base in (0, 7):
            m2[base, zeta_d] = 1.0
            m2[base + 1, zeta_d + 1] = 1.0
            m2[base + 2, zeta_d] = m2[base + 2, zeta_d + 1] = 1.0
            m2[base + 3, rot + 0] = 1.0                                      # Re w1 = c x1 - sn y1
            m2[base + 3, rot + 7] = m2[base + 3, rot + 8] = -1.0
            m2[base + 4, rot + 1] = 1.0                                      # Re w2 = c x2 - sn y2
            m2[base + 4, rot + 9] = -1.0
            m2[base + 5, rot + 2] = 1.0                                      # Im w1 = sn x1 + c y1
            m2[base + 5, rot + 4] = m2[base + 5, rot + 5] = 1.0
            m2[base + 6, rot + 3] = 1.0                                      # Im w2 = sn x2 + c y2
            m2[base + 6, rot + 6] = 1.0
        m2[14:, one] = 1.0
        self._m2 = m2
        # the products [â V, σ V, t, â, v(t_k + h)] -> [v(t_k + h) (2), â(t_k + h) (4), τ, τ]
        m3 = np.zeros((10, self._RIGHT))
        m3[0, 20] = m3[1, 21] = 1.0
        for j, terms in enumerate(((7,), (8, 9), (10, 11), (12, 13))):      # â - h Γ Y^T s (eq. 11)
            m3[2 + j, 16 + j] = 1.0
            m3[2 + j, list(terms)] = 1.0
        for copy in (6, 8):
            m3[copy, [0, 1, 3, 5, 14]] = 1.0                 # τ1 = (Y â)_1 - K s1 (eq. 10)
            m3[copy + 1, [2, 4, 6, 15]] = 1.0
        self._m3 = m3

        self._out1 = np.zeros((self._OUT1, n))
        o = self._out1
        self._ang, self._opr, self._p_slots = o[:10], o[self._OPR:self._OPR + 10], o[self._OPR + 4:self._OPR + 10]
        self._uu, self._zz = o[self._UU:self._UU + 6], o[self._ZZ:self._ZZ + 6]
        self._left = o[self._LEFT:]
        self._trig = np.empty((10, n))
        self._right = np.empty((self._RIGHT, n))
        self._prod = np.empty((self._RIGHT, n))
        #: τ(t_k) after :meth:`evaluate` (a view of the controls)
        self.tau = self._controls[6:8]
        #: evaluations of the controls so far (one per sample)
        self.statistics = {"rhs_evaluations": 0}
        self.evaluate, self.advance = self._compile()

    def _compile(self):
        """(evaluate, advance) as closures over the buffers and bound methods (see
        :meth:`ArmHoldKernel._compile`).

        ``evaluate(k, x)`` at t_k records the transmitted rows of x (10, n) and forms the
        controls: it returns τ (2, n) (a view, valid until the next call) and keeps v, â at
        t_k + h. ``advance(k, x)`` then moves x from t_k to t_k + h in place."""
        mul, sin = np.multiply, np.sin
        slots, ring, ring_take, table = self._slots, self._ring, self._ring_flat.take, self._table
        gathered, gathered_flat, link_weights = self._gathered, self._gathered_flat, self._link_weights
        gathered_dot, to_receiver, sums = gathered.dot, self._to_receiver, self._p_sums
        p_x, linear_dot, linear_in, linear_out = self._p_x, self._linear.dot, self._p_linear_in, self._p_linear_out
        m1_dot, m1_in, out1 = self._m1.dot, self._p_m1_in, self._out1
        m2_dot, m2_in, right = self._m2.dot, self._p_m2_in, self._right
        m3_dot, prod, controls = self._m3.dot, self._prod, self._controls[:10]
        uu, zz, p_slots, ang, trig, opr, rot, left = (self._uu, self._zz, self._p_slots, self._ang, self._trig,
                                                      self._opr, self._p_rot, self._left)
        internal, held_step, substeps, tau = self._controls[:6], self._plant.held_step, self.substeps, self.tau
        statistics = self.statistics

        def evaluate(k, x):
            statistics["rhs_evaluations"] += 1
            slot = k % slots
            ring[slot] = x[:6]
            ring_take(table[slot], out=gathered_flat, mode="clip")          # unbuffered
            mul(gathered, link_weights, out=gathered)
            gathered_dot(to_receiver, out=sums)
            p_x[...] = x
            linear_dot(linear_in, out=linear_out)
            m1_dot(m1_in, out=out1)
            mul(uu, zz, out=p_slots)
            sin(ang, out=trig)
            mul(trig, opr, out=rot)
            m2_dot(m2_in, out=right)
            mul(left, right, out=prod)
            m3_dot(prod, out=controls)
            return tau

        def advance(k, x):
            x[4:] = internal
            held_step(x[:4], substeps)

        return evaluate, advance
