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

:class:`ArmHoldKernel` is the planar arm's zero-order-hold step (classical RK4 under a held
torque, written in its Runge-Kutta-Nystroem form) for arms without gravity; the batched plant
(:class:`simulation.models.Plant`) uses it for small groups and its elementwise step otherwise.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["ArmHoldKernel", "DENSE_AGENTS", "DiagonalMap"]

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

    # input buffer B of the linear maps: q1, the four stage accelerations (2 rows each, the
    # last stage first, so that the map after stage s reads one slice: a_s and what follows),
    # q2, q̇1, q̇2, 1
    _Q1, _Q2, _U, _ONE, _B_ROWS = 0, 9, 10, 12, 13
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
        return 1 + 2 * (3 - s)

    def __init__(self, a: np.ndarray, h: float):
        a = np.asarray(a, dtype=float)
        n = self.n = a.shape[0]
        a1, a2, a3, a4 = (a[:, i] for i in range(4))
        rho, delta = np.hypot(a3, a4), np.arctan2(a4, a3)
        self.h = float(h)
        c, wq, wu = _rk4_nystroem(self.h)
        Q1, Q2, U, ONE, nb = self._Q1, self._Q2, self._U, self._ONE, self._B_ROWS
        half_pi = 0.5 * math.pi

        def trig_rows(m: DiagonalMap, first: int, base: int, q2_terms) -> None:
            """Output rows first.. of m (input rows from ``base``): the 9 arguments whose sines
            are F's trig rows, for the stage angle q2 = sum of (input row, coefficient) in q2_terms."""
            # rows: 2x + pi/2, x + pi/2 (x2), pi/2 (x2), x (x2), 2x (x2), with x = q2 - delta
            scale = (2.0, 1.0, 1.0, 0.0, 0.0, 1.0, 1.0, 2.0, 2.0)
            shift = (half_pi - 2.0 * delta, half_pi - delta, half_pi - delta, half_pi, half_pi,
                     -delta, -delta, -2.0 * delta, -2.0 * delta)
            for k, (sc, sh) in enumerate(zip(scale, shift)):
                m.add(first + k, ONE - base, sh)
                if sc:
                    for row, coef in q2_terms:
                        m.add(first + k, row - base, sc * coef)

        def velocity_rows(m: DiagonalMap, base: int, acc) -> None:
            """Output rows 0..3 of m: W twice, for the stage velocity U = u + coef a (acc =
            (first row of a, coef), or None for U = u); input rows from ``base``."""
            for copy in (0, 2):
                m.add(copy, U - base, 1.0)            # q̇1
                m.add(copy + 1, U - base, 1.0)        # q̇1 + q̇2
                m.add(copy + 1, U + 1 - base, 1.0)
                if acc is not None:
                    row, coef = acc
                    m.add(copy, row - base, coef)
                    m.add(copy + 1, row - base, coef)
                    m.add(copy + 1, row + 1 - base, coef)

        # setup, from B rows q2.. : W of stage 1 and the trig arguments of stages 1 and 2
        # (Q_2 = q2 + h/2 u2)
        setup = DiagonalMap(4 + 2 * self._TRIG_ROWS, nb - Q2, n)
        velocity_rows(setup, Q2, None)
        trig_rows(setup, 4, Q2, ((Q2, 1.0),))
        trig_rows(setup, 4 + self._TRIG_ROWS, Q2, ((Q2, 1.0), (U + 1, c[1])))
        self._setup = setup.matrix
        # after stage s (a_s known), from B rows a_s.. : W of stage s + 1 and the trig
        # arguments of stage s + 2, Q_{s+2} = q2 + c_{s+2} h U_{s+1}, U_{s+1} = u + c_{s+1} h a_s
        self._next = []
        for s in range(3):
            base = self._acc_row(s)
            m = DiagonalMap(4 + (self._TRIG_ROWS if s < 2 else 0), nb - base, n)
            velocity_rows(m, base, (base, c[s + 1]))
            if s < 2:
                trig_rows(m, 4, base, ((Q2, 1.0), (U + 1, c[s + 2]), (base + 1, c[s + 2] * c[s + 1])))
            self._next.append(m.matrix)
        # features -> (N1, N2, det, det)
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
        fin = DiagonalMap(4, nb, n)
        for j, (q_row, u_row) in enumerate(((Q1, U), (Q2, U + 1))):
            fin.add(j, q_row, 1.0)
            fin.add(j, u_row, self.h)
            fin.add(2 + j, u_row, 1.0)
            for s in range(4):
                fin.add(j, self._acc_row(s) + j, wq[s])
                fin.add(2 + j, self._acc_row(s) + j, wu[s])
        self._final = fin.matrix

        self._b = np.zeros(nb * n)
        self._b[ONE * n:] = 1.0
        # O followed by the trig arguments of two stages
        self._o = np.zeros((8 + 2 * self._TRIG_ROWS) * n)
        self._f = np.zeros(self._F_ROWS * n)
        self._nd_out = np.empty(4 * n)
        # views made once (a view costs a quarter of a small operation)
        o, f, b = self._o, self._f, self._b
        self._o_tau = o[:4 * n].reshape(2, 2, n)
        self._o_all = o[:8 * n]
        self._o_w = o[4 * n:8 * n]
        self._o_next = o[4 * n:(8 + self._TRIG_ROWS) * n]
        self._o_setup = o[4 * n:]
        self._trig_now = o[8 * n:(8 + self._TRIG_ROWS) * n]
        self._trig_later = o[(8 + self._TRIG_ROWS) * n:]
        self._f_used = f[:self._F_USED * n]
        self._f_prod = f[:8 * n]
        self._f_trig = f[8 * n:]
        self._f_mult = f[(8 + 1) * n:]               # the eight rows that multiply O
        self._nd_num, self._nd_den = self._nd_out[:2 * n], self._nd_out[2 * n:]
        self._b_from = [b[self._acc_row(s) * n:] for s in range(3)]
        self._b_setup = b[Q2 * n:]
        self._b_q1, self._b_rest = b[Q1 * n:(Q1 + 1) * n], b[Q2 * n:ONE * n].reshape(3, n)
        self._b_acc = [b[self._acc_row(s) * n:(self._acc_row(s) + 2) * n] for s in range(4)]

    def step(self, y: np.ndarray, tau: np.ndarray, substeps: int) -> None:
        """Advance y = [q; q̇] (4, n) in place by ``substeps`` RK4 steps of h under τ (2, n)."""
        sin, div, mul, square = np.sin, np.divide, np.multiply, np.square
        b, nd, w, operands, products, mult = self._b, self._nd_out, self._o_w, self._o_all, self._f_prod, self._f_mult
        trig, now, later, num, den = self._f_trig, self._trig_now, self._trig_later, self._nd_num, self._nd_den
        m_nd, f_used, (a1, a2, a3, a4), (m1, m2, m3), (b1, b2, b3) = (self._nd, self._f_used, self._b_acc,
                                                                       self._next, self._b_from)
        self._o_tau[...] = tau                    # τ twice: the operands of c τ and of τ
        state = y
        for _ in range(substeps):
            self._b_q1[...] = state[0]
            self._b_rest[...] = state[1:]
            self._setup.dot(self._b_setup, out=self._o_setup)
            sin(now, out=trig)
            # stage 1; then the sines of stage 2 (stage 1's are used up)
            square(w, out=w)
            mul(mult, operands, out=products)
            m_nd.dot(f_used, out=nd)
            sin(later, out=trig)
            div(num, den, out=a1)
            m1.dot(b1, out=self._o_next)
            # stage 2
            square(w, out=w)
            mul(mult, operands, out=products)
            m_nd.dot(f_used, out=nd)
            sin(now, out=trig)
            div(num, den, out=a2)
            m2.dot(b2, out=self._o_next)
            # stage 3
            square(w, out=w)
            mul(mult, operands, out=products)
            m_nd.dot(f_used, out=nd)
            sin(now, out=trig)
            div(num, den, out=a3)
            m3.dot(b3, out=w)
            # stage 4
            square(w, out=w)
            mul(mult, operands, out=products)
            m_nd.dot(f_used, out=nd)
            div(num, den, out=a4)
            state = self._final.dot(b).reshape(4, self.n)
        y[...] = state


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
