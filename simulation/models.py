"""Agent models: one class per kind of mechanical agent (eq. 2), registered in :data:`MODELS`.

A model class knows its file name (``kind``), its dof rule, how to read and validate its
entry of a scenario file, its parameter vector (Property 3) and the tracking controller it is
driven by, and it builds a **batched plant**: the dynamics of every agent of that kind at once,
vectorised over agents. The loader (``reports.load``) and the simulator both go through this
registry, so adding a kind is one class here and one line in :data:`MODELS`.

Kinds
-----
``planar2``
    The 2-DOF planar arm of Slotine & Li (:mod:`simulation.arm`), dof 2, minimal parameters
    a (4 entries, 6 with gravity), Slotine-Li adaptive control (eqs. 10-11).
``double_integrator``
    q̈ = τ (Remark 3), any dof, Remark 3's controller.
"""
from __future__ import annotations

import math
import reprlib
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from . import arm

if TYPE_CHECKING:
    from .kernels import ArmHoldKernel

__all__ = ["AgentModel", "DoubleIntegrator", "MODELS", "ModelSpecError", "Planar2Arm", "Plant",
           "default_kind", "standard_arms"]


class ModelSpecError(ValueError):
    """A model entry of a scenario file that cannot be used; the message names the entry."""


# ---------------------------------------------------------------------- batched plants
class Plant(ABC):
    """The dynamics of N agents of one kind, vectorised over the agents (eq. 2).

    Arrays are coordinate-major, like the simulator's state: one row per coordinate, one column
    per agent, so q is (m, N) and the packed plant state y = [q; q̇] is (2m, N).

    Attributes
    ----------
    n : int
        Number of agents.
    m : int
        Degrees of freedom per agent.
    p : int
        Length of the parameter vector a_i (Property 3).
    """

    n: int
    m: int
    p: int

    @abstractmethod
    def acceleration(self, q: np.ndarray, qdot: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """q̈ = M(q)^-1 (τ - C(q, q̇) q̇ - g(q)); (m, N) arrays in and out."""

    def rate(self, y: np.ndarray, tau: np.ndarray, out: np.ndarray) -> None:
        """d/dt of y = [q; q̇] (2m, N) under torque τ (m, N), written into ``out`` (2m, N)."""
        m = self.m
        out[:m] = y[m:]
        out[m:] = self.acceleration(y[:m], y[m:], tau)

    def held_step(self, y: np.ndarray, tau: np.ndarray, h: float, substeps: int) -> None:
        """Advance y = [q; q̇] (2m, N) in place over h seconds under the held torque τ, by
        ``substeps`` classical RK4 steps (the sampled controller's zero-order hold)."""
        hs = h / substeps
        k1, k2, k3, k4 = (np.empty(y.shape) for _ in range(4))
        for _ in range(substeps):
            self.rate(y, tau, k1)
            self.rate(y + (0.5 * hs) * k1, tau, k2)
            self.rate(y + (0.5 * hs) * k2, tau, k3)
            self.rate(y + hs * k3, tau, k4)
            y += (hs / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)

    @abstractmethod
    def regressor(self, q, qdot, zeta, zeta_dot) -> np.ndarray:
        """Y(q, q̇, ζ, ζ̇) of eq. (3) as an (m, p, N) array: M(q) ζ̇ + C(q, q̇) ζ + g(q) = Y a."""

    def regressor_products(self, q, qdot, zeta, zeta_dot, ahat, s) -> tuple[np.ndarray, np.ndarray]:
        """(Y â, Y^T s) with Y = Y(q, q̇, ζ, ζ̇): (m, N) and (p, N), for â (p, N) and s (m, N).

        What the adaptive law (eqs. 10-11) needs; a kind may compute them without forming Y,
        and may return views of its own buffers, which the next call overwrites."""
        y = self.regressor(q, qdot, zeta, zeta_dot)
        return np.einsum("ijn,jn->in", y, ahat), np.einsum("ijn,in->jn", y, s)

    @abstractmethod
    def smallest_inertia(self) -> np.ndarray:
        """(N,) min over q of λ_min(M(q)) (kg m^2): the sampled-step condition h K < 2 λ_min(M)."""

    @abstractmethod
    def subset(self, idx: np.ndarray) -> "Plant":
        """The plant of the agents at positions ``idx`` (0-based, within this plant)."""


class _Planar2Plant(Plant):
    """N planar arms sharing one parameter count (4, or 6 with gravity).

    Written on contiguous coordinate rows with few array operations, since numpy's per-call
    overhead dominates for small networks. With A = a3 cos q2 + a4 sin q2 and
    E = a3 sin q2 - a4 cos q2 (see :mod:`simulation.arm`):

        M q̈ = τ - C q̇ - g,   -C q̇ = E [(2 q̇1 + q̇2) q̇2, -q̇1^2],
        M^-1 = [[a2, -(a2 + A)], [-(a2 + A), a1 + 2A]] / (a1 a2 - a2^2 - A^2).

    With a3 = rho cos delta and a4 = rho sin delta (rho = m2 l1 lc2, delta the centre of mass's
    angle off link 2's axis), A = rho cos(q2 - delta) and E = rho sin(q2 - delta): one cosine
    and one sine of one angle give both, whatever a4 (the held step of arms without gravity).
    """

    def __init__(self, a: np.ndarray):
        a = np.ascontiguousarray(a, dtype=float)
        self.a = a
        self.n, self.m, self.p = a.shape[0], 2, a.shape[1]
        self.a1, self.a2, self.a3, self.a4 = (a[:, i].copy() for i in range(4))
        self.offset = bool(np.any(self.a4 != 0.0))      # centre of mass off link 2's axis
        self.det0 = self.a1 * self.a2 - self.a2 * self.a2  # det M = det0 - A^2
        self.rho = np.hypot(self.a3, self.a4)              # A = rho cos(q2 - delta)
        self.delta = np.arctan2(self.a4, self.a3)
        self._inv_a2 = 1.0 / self.a2                       # a2 = M22 > 0 (Property 1)
        self.gravity = self.p == 6
        if self.gravity:
            self.a5, self.a6 = a[:, 4].copy(), a[:, 5].copy()
        # scratch rows reused by every evaluation (no allocation in the inner loop); their row
        # views are made once, as a view costs about a quarter of a small array operation
        self._scratch = tuple(np.empty((8, self.n)))
        self._work = None
        self._hold: _NystroemWork | None = None          # the held step without gravity
        self._trig_of: bytes | None = None               # q2 of the regressor's cos q2, sin q2
        self._reg = None
        from .kernels import DENSE_AGENTS, RegressorKernel   # loaded when a plant is built, not by a file's check

        self._kernels: dict[float, ArmHoldKernel] = {}
        # a few arms without gravity: the dense kernels (simulation.kernels)
        self._dense = not self.gravity and self.n <= DENSE_AGENTS
        self._regressor_kernel = RegressorKernel(self.n) if self._dense else None

    @property
    def dense(self) -> bool:
        """Whether the group uses the dense kernels (a few arms without gravity)."""
        return self._dense

    def _accel(self, q1, q2, u1, u2, t1, t2, out1, out2) -> None:
        """q̈ of every arm from contiguous rows q1, q2, q̇1 = u1, q̇2 = u2, τ1, τ2 into out1, out2."""
        big_a, e, r1, r2, m12, det, tmp, c = self._scratch
        np.cos(q2, out=c)
        np.sin(q2, out=e)
        if self.offset:
            np.multiply(self.a3, c, out=big_a)
            big_a += np.multiply(self.a4, e, out=tmp)
            np.multiply(self.a3, e, out=e)
            e -= np.multiply(self.a4, c, out=tmp)
        else:
            np.multiply(self.a3, c, out=big_a)
            e *= self.a3
        np.add(u1, u1, out=r1)
        r1 += u2
        r1 *= u2
        r1 *= e
        r1 += t1                                   # τ1 - (C q̇)_1
        np.multiply(u1, u1, out=r2)
        r2 *= e
        np.subtract(t2, r2, out=r2)                # τ2 - (C q̇)_2
        if self.gravity:
            g12 = self.a6 * np.cos(q1 + q2)
            r1 -= self.a5 * np.cos(q1) + g12
            r2 -= g12
        np.add(big_a, self.a2, out=m12)
        np.multiply(big_a, big_a, out=det)
        np.subtract(self.det0, det, out=det)       # det M
        np.multiply(self.a2, r1, out=tmp)
        tmp -= np.multiply(m12, r2, out=c)
        np.divide(tmp, det, out=out1)
        big_a += big_a
        big_a += self.a1                           # M11
        big_a *= r2
        big_a -= np.multiply(m12, r1, out=c)
        np.divide(big_a, det, out=out2)

    def acceleration(self, q, qdot, tau):
        out = np.empty((2, q.shape[1]))
        self._accel(q[0], q[1], qdot[0], qdot[1], tau[0], tau[1], out[0], out[1])
        return out

    def rate(self, y, tau, out):
        out[:2] = y[2:]
        self._accel(y[0], y[1], y[2], y[3], tau[0], tau[1], out[2], out[3])

    def held_step(self, y, tau, h, substeps):
        hs = h / substeps
        if self._dense:
            # the same RK4 step in a few dense products
            kernel = self._kernels.get(hs)
            if kernel is None:
                from .kernels import ArmHoldKernel

                kernel = self._kernels[hs] = ArmHoldKernel(self.a, hs)
            kernel.step(y, tau, substeps)
            return
        if not self.gravity:
            self._nystroem_held_step(y, tau, hs, substeps)
            return
        self._elementwise_held_step(y, tau, hs, substeps)

    def _hold_accel(self, x, u1, u2, t1, t2, out1, out2) -> None:
        """q̈ of every arm without gravity at the angle x = q2 - delta (A = rho cos x,
        E = rho sin x), velocities q̇ = (u1, u2) and torques τ = (t1, t2), into out1, out2;
        x None: A and E are in the first two scratch rows already.

        The class docstring's expressions, q̈2 taken from M's second row once q̈1 is known
        (three calls instead of six), each numpy call given its output positionally: on
        rows of a thousand agents a keyword ``out=`` or an in-place operator costs a fifth more
        per call, and a stage is some twenty calls besides its cosine and sine.
        """
        big_a, e, r1, r2, m12, det, tmp = self._hold.rows
        add, sub, mul = np.add, np.subtract, np.multiply
        rho, a2 = self.rho, self.a2
        if x is not None:
            np.cos(x, big_a)
            np.sin(x, e)
            mul(big_a, rho, big_a)                 # A
            mul(e, rho, e)                         # E
        add(u1, u1, r1)
        add(r1, u2, r1)
        mul(r1, u2, r1)
        mul(r1, e, r1)
        add(r1, t1, r1)                            # τ1 - (C q̇)_1
        mul(u1, u1, r2)
        mul(r2, e, r2)
        sub(t2, r2, r2)                            # τ2 - (C q̇)_2
        add(big_a, a2, m12)
        mul(big_a, big_a, det)
        sub(self.det0, det, det)                   # det M
        mul(a2, r1, out1)
        mul(m12, r2, tmp)
        sub(out1, tmp, out1)
        np.divide(out1, det, out1)                 # q̈1 = (a2 r1 - (a2 + A) r2) / det M
        mul(m12, out1, tmp)
        sub(r2, tmp, out2)
        mul(out2, self._inv_a2, out2)              # q̈2 from M's second row: (r2 - (a2 + A) q̈1) / a2

    def _nystroem_held_step(self, y, tau, hs, substeps):
        """Classical RK4 under the held torque for arms without gravity, on accelerations only.

        The Runge-Kutta-Nystroem form of classical RK4 (:func:`kernels._rk4_nystroem`): with
        stage accelerations a_s = q̈(Q_s, U_s), U_s = u + c_s h a_{s-1}, Q_s = q + c_s h U_{s-1}
        (c = 0, 1/2, 1/2, 1; U_1 = u, Q_1 = q), the step is q += h u + h^2/6 (a_1 + a_2 + a_3)
        and u += h/6 (a_1 + 2 a_2 + 2 a_3 + a_4): the update of :meth:`_elementwise_held_step`
        up to rounding, without its four position rates. Without gravity q̈ depends on q only
        through q2 - delta, so a stage forms that angle, x_s = x_1 + c_s h U2_{s-1}, not Q_s,
        and the update is one product of a constant (4, 10) matrix with [u; a_1; ...; a_4].

        The sampled controller evaluates the regressor at the sample's state, then holds its
        torque from that same state: when q2 is, bit for bit, the one the last
        :meth:`regressor_products` saw, the first stage takes A = a3 cos q2 + a4 sin q2 and
        E = a3 sin q2 - a4 cos q2 from its cosine and sine instead of computing them again
        (a fifth of a stage's cost).
        """
        z = y if y.flags.c_contiguous else np.array(y)
        t = tau if tau.flags.c_contiguous else np.array(tau)
        work = self._hold
        if work is None or work.h != hs:
            work = self._hold = _NystroemWork(self.n, hs)
        u, vel, step, x1, xs = work.terms[0], work.vel, work.step, work.angle[0], work.angle[1]
        (u1, u2), (vel1, vel2) = work.u_rows, work.vel_rows
        t1, t2 = t[0], t[1]
        accel = self._hold_accel
        add, mul = np.add, np.multiply
        for substep in range(substeps):
            u[...] = z[2:]
            np.subtract(z[1], self.delta, x1)
            angle = x1
            if substep == 0 and self._trig_of is not None and self._trig_of == z[1].tobytes():
                self._regressor_a_e(work.rows[0], work.rows[1])
                angle = None
            accel(angle, u1, u2, t1, t2, *work.outputs[0])
            before = u2                                        # U2_{s-1}
            for c, previous, (out1, out2) in work.stages:
                mul(before, c, xs)
                add(xs, x1, xs)                                # x_s = Q2_s - delta
                mul(previous, c, vel)
                add(vel, u, vel)                               # U_s
                accel(xs, vel1, vel2, t1, t2, out1, out2)
                before = vel2
            work.weights.dot(work.flat, step)
            add(z, step, z)
        if z is not y:
            y[...] = z

    def _regressor_a_e(self, big_a, e) -> None:
        """A = a3 c + a4 s and E = a3 s - a4 c from the last regressor's c = cos q2, s = sin q2."""
        c, sn, tmp = self._reg[4][0], self._reg[4][1], self._hold.rows[6]
        mul = np.multiply
        mul(self.a3, c, big_a)
        mul(self.a3, sn, e)
        if self.offset:
            mul(self.a4, sn, tmp)
            np.add(big_a, tmp, big_a)
            mul(self.a4, c, tmp)
            np.subtract(e, tmp, e)

    def _elementwise_held_step(self, y, tau, hs, substeps):
        # classical RK4 on the packed (4, N) state, in preallocated buffers; a strided view of
        # the network state is copied first so that every row operation is one contiguous array
        z = y if y.flags.c_contiguous else np.array(y)
        t = tau if tau.flags.c_contiguous else np.array(tau)
        if self._work is None:
            self._work = np.empty((5, 4, self.n))
        k1, k2, k3, k4, st = self._work
        t1, t2 = t[0], t[1]
        accel = self._accel
        for _ in range(substeps):
            for src, dst, scale in ((z, k1, 0.5 * hs), (st, k2, 0.5 * hs), (st, k3, hs), (st, k4, None)):
                dst[:2] = src[2:]
                accel(src[0], src[1], src[2], src[3], t1, t2, dst[2], dst[3])
                if scale is not None:
                    np.multiply(dst, scale, out=st)
                    st += z
            k2 += k3
            k2 *= 2.0
            k2 += k1
            k2 += k4
            k2 *= hs / 6.0
            z += k2
        if z is not y:
            y[...] = z

    def regressor(self, q, qdot, zeta, zeta_dot):
        return np.transpose(arm.regressor(q.T, qdot.T, zeta.T, zeta_dot.T, p=self.p), (1, 2, 0))

    def regressor_products(self, q, qdot, zeta, zeta_dot, ahat, s):
        """(Y â, Y^T s) without forming Y; views of the plant's buffers.

        Y's columns (eq. 3, :func:`arm.regressor`) are, row 1, [ζ̇1, ζ̇2, Re w1, Im w1
        (, cos q1, cos q12)] and, row 2, [0, ζ̇1 + ζ̇2, Re w2, Im w2 (, 0, cos q12)], with
        w = (x + i y) e^{i q2} for x = [2 ζ̇1 + ζ̇2, ζ̇1] and y = [q̇2 ζ1 + (q̇1 + q̇2) ζ2, -q̇1 ζ1].
        The two terms in w then fold into per-agent numbers shared by both rows,

            â3 Re w + â4 Im w = alpha x + beta y,   alpha = â3 cos q2 + â4 sin q2,
                                                    beta = â4 cos q2 - â3 sin q2,
            s1 w1 + s2 w2 = e^{i q2} (X + i Yy),    X = s1 x1 + s2 x2,   Yy = s1 y1 + s2 y2,

        so that each product is a few elementwise calls on rows of agents (outputs given
        positionally, see :meth:`_hold_accel`).
        """
        if self._dense:
            return self._regressor_kernel.products(q, qdot, zeta, zeta_dot, ahat, s)
        if self._reg is None:
            n = self.n
            ya, yts = np.empty((2, n)), np.empty((self.p, n))
            self._reg = (ya, yts, tuple(ya), tuple(yts), tuple(np.empty((9, n))))
        ya, yts, (ya1, ya2), yts_rows, rows = self._reg
        c, sn, x1, y1, m, zsum, alpha, beta, tmp = rows
        yts0, yts1, yts2, yts3 = yts_rows[:4]
        add, sub, mul = np.add, np.subtract, np.multiply
        zd1, zd2 = zeta_dot[0], zeta_dot[1]
        s1, s2 = s[0], s[1]
        ah1, ah2, ah3, ah4 = ahat[0], ahat[1], ahat[2], ahat[3]
        np.cos(q[1], c)
        np.sin(q[1], sn)
        if not self.gravity:
            self._trig_of = q[1].tobytes()         # (see _nystroem_held_step)
        add(zd1, zd1, x1)
        add(x1, zd2, x1)                           # x1 = 2 ζ̇1 + ζ̇2 (x2 = ζ̇1)
        add(qdot[0], qdot[1], y1)
        mul(y1, zeta[1], y1)
        mul(qdot[1], zeta[0], tmp)
        add(y1, tmp, y1)                           # y1
        mul(qdot[0], zeta[0], m)                   # y2 = -m
        add(zd1, zd2, zsum)
        mul(ah3, c, alpha)
        mul(ah4, sn, tmp)
        add(alpha, tmp, alpha)
        mul(ah4, c, beta)
        mul(ah3, sn, tmp)
        sub(beta, tmp, beta)
        mul(ah1, zd1, ya1)                         # Y a, row 1
        mul(ah2, zd2, tmp)
        add(ya1, tmp, ya1)
        mul(alpha, x1, tmp)
        add(ya1, tmp, ya1)
        mul(beta, y1, tmp)
        add(ya1, tmp, ya1)
        mul(ah2, zsum, ya2)                        # row 2
        mul(alpha, zd1, tmp)
        add(ya2, tmp, ya2)
        mul(beta, m, tmp)
        sub(ya2, tmp, ya2)
        mul(s1, zd1, yts0)                         # Y^T s
        mul(s1, zd2, yts1)
        mul(s2, zsum, tmp)
        add(yts1, tmp, yts1)
        mul(s1, x1, alpha)                         # X, in alpha's row (alpha and beta are done)
        mul(s2, zd1, tmp)
        add(alpha, tmp, alpha)
        mul(s1, y1, beta)                          # Yy, in beta's
        mul(s2, m, tmp)
        sub(beta, tmp, beta)
        mul(c, alpha, yts2)
        mul(sn, beta, tmp)
        sub(yts2, tmp, yts2)
        mul(sn, alpha, yts3)
        mul(c, beta, tmp)
        add(yts3, tmp, yts3)
        if self.gravity:
            c1, c12 = np.cos(q[0]), np.cos(q[0] + q[1])
            ya1 += ahat[4] * c1 + ahat[5] * c12
            ya2 += ahat[5] * c12
            np.multiply(s1, c1, out=yts[4])
            np.multiply(s1 + s2, c12, out=yts[5])
        return ya, yts

    def smallest_inertia(self):
        return arm.smallest_inertia_eigenvalue(self.a)

    def subset(self, idx):
        return _Planar2Plant(self.a[idx])


class _NystroemWork:
    """Buffers and constants of :meth:`_Planar2Plant._nystroem_held_step` for one RK4 step h.

    ``terms`` (5, 2, N) holds [u; a_1; ...; a_4], ``weights`` (4, 10) maps it to the step's
    change of [q; u] (:func:`kernels._rk4_nystroem`'s weights, h for q's u term); ``stages``
    holds, for stages 2 to 4, c_s h, the previous stage's acceleration rows and the stage's
    output rows; ``rows`` are the acceleration's scratch rows. Row views are made once (a view
    costs a quarter of a row operation), and the scalars are 0-d arrays: numpy takes a Python
    float operand through its scalar promotion, half a microsecond more per call.
    """

    def __init__(self, n: int, h: float):
        from .kernels import _rk4_nystroem

        c, wq, wu = _rk4_nystroem(h)
        weights = np.zeros((4, 5, 2))                 # rows of [q; u] x terms x coordinates
        for row in range(2):
            weights[row, 0, row] = h
            weights[row, 1:, row] = wq
            weights[2 + row, 1:, row] = wu
        self.h = h
        self.weights = weights.reshape(4, 10)
        self.terms = np.empty((5, 2, n))
        self.flat = self.terms.reshape(10, n)
        self.vel, self.angle, self.step = np.empty((2, n)), np.empty((2, n)), np.empty((4, n))
        self.rows = tuple(np.empty((7, n)))
        self.u_rows, self.vel_rows = tuple(self.terms[0]), tuple(self.vel)
        self.outputs = tuple(tuple(self.terms[s]) for s in range(1, 5))
        self.stages = tuple((np.array(cs), self.terms[s], self.outputs[s]) for s, cs in enumerate(c[1:], start=1))

class _DoubleIntegratorPlant(Plant):
    """N unit-mass double integrators q̈ = τ (Remark 3): M = I, C = 0, g = 0, a = [1]."""

    def __init__(self, n: int, m: int):
        self.n, self.m, self.p = n, m, 1

    def acceleration(self, q, qdot, tau):
        return tau

    def held_step(self, y, tau, h, substeps):
        # q̈ = τ constant over the sample: the exact update (RK4 gives the same polynomial)
        m = self.m
        y[:m] += h * y[m:] + (0.5 * h * h) * tau
        y[m:] += h * tau

    def regressor(self, q, qdot, zeta, zeta_dot):
        return np.asarray(zeta_dot, dtype=float)[:, None, :]

    def smallest_inertia(self):
        return np.ones(self.n)

    def subset(self, idx):
        return _DoubleIntegratorPlant(int(np.size(idx)), self.m)


# ---------------------------------------------------------------------- model classes
class AgentModel(ABC):
    """One agent's dynamics; one subclass per kind (see :data:`MODELS`).

    Class attributes
    ----------------
    kind : str
        The name in scenario files (``model.kind``).
    fixed_dof : int or None
        The dof the kind requires (None: any dof).
    spec_keys : frozenset of str
        Keys its file entry may hold besides ``kind``.
    identifying_keys : frozenset of str
        Keys that only this kind uses: an entry without ``kind`` holding one is of this kind.
    controller : str
        The tracking controller that drives it (a key of ``controllers.CONTROLLERS``).
    """

    kind: ClassVar[str]
    fixed_dof: ClassVar[int | None] = None
    spec_keys: ClassVar[frozenset[str]] = frozenset()
    identifying_keys: ClassVar[frozenset[str]] = frozenset()
    controller: ClassVar[str]

    @classmethod
    def check_dof(cls, dof: int) -> None:
        """Raise :class:`ModelSpecError` when the kind cannot have ``dof`` degrees of freedom."""
        if cls.fixed_dof is not None and dof != cls.fixed_dof:
            raise ModelSpecError(f"dof = {dof}, but {cls.kind} agents have dof {cls.fixed_dof}")

    @classmethod
    @abstractmethod
    def from_spec(cls, spec: Mapping, *, where: str, agent: int | None, number=None,
                  origins: Mapping[str, str] | None = None) -> "AgentModel":
        """Build the model from its file entry ``spec`` (without ``kind``).

        ``where`` names the entry in messages (``agents[3].model``, or ``model`` for the entry
        every agent shares); ``agent`` is its label (None: the shared entry, no one agent's);
        ``origins`` names, for a key of ``spec`` that another entry wrote (an agent's own entry
        updates the shared ``model:``), the entry it came from; a message about one key names
        that key's entry, a message about the entry as a whole names ``where``.
        ``number(value, where, positive=..., nonnegative=...)`` reads one number (the loader
        passes its own, so that every number of a file is read by the same rules; default a
        plain finite-float check). Raises :class:`ModelSpecError` naming the entry.
        """

    @property
    @abstractmethod
    def parameters(self) -> np.ndarray:
        """The parameter vector a of Property 3 (read-only)."""

    @property
    def group_key(self) -> tuple:
        """Agents with equal keys share one batched plant."""
        return (self.kind, self.parameters.shape[0])

    @classmethod
    @abstractmethod
    def plant(cls, models: Sequence["AgentModel"], dof: int) -> Plant:
        """The batched plant of ``models`` (all of this kind and of one :attr:`group_key`)."""


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def _key_entry(where: str, origins: Mapping[str, str] | None, key: str) -> str:
    """The entry a key of a model's spec was written in (see :meth:`AgentModel.from_spec`)."""
    return (origins or {}).get(key, where)


def _spec_number(value, where: str, *, positive: bool = False, nonnegative: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ModelSpecError(f"{where} must be a number, got {reprlib.repr(value)}")
    try:
        value = float(value)
    except OverflowError:
        raise ModelSpecError(f"{where} is too large for a float") from None
    if not math.isfinite(value):
        raise ModelSpecError(f"{where} must be finite, got {value}")
    if positive and value <= 0:
        raise ModelSpecError(f"{where} must be > 0, got {value}")
    if nonnegative and value < 0:
        raise ModelSpecError(f"{where} must be >= 0, got {value}")
    return value


@dataclass(frozen=True, eq=False)
class Planar2Arm(AgentModel):
    """The 2-DOF planar arm (eq. 2) with minimal parameters ``a`` (4 entries, 6 with gravity).

    Build with :meth:`from_links` (physical data) or :meth:`from_parameters`; both check
    Property 1 (M(q) positive definite for every q). ``links`` keeps the physical data it came
    from, when it did.
    """

    a: np.ndarray
    links: Mapping | None = field(default=None, compare=False)

    kind: ClassVar[str] = "planar2"
    fixed_dof: ClassVar[int | None] = 2
    spec_keys: ClassVar[frozenset[str]] = frozenset({"links", "a", "gravity"})
    identifying_keys: ClassVar[frozenset[str]] = frozenset({"links", "a"})
    controller: ClassVar[str] = "slotine-li"
    #: keys of ``links`` in a file: the physical data and the centre-of-mass offset angle
    LINK_SPEC_KEYS: ClassVar[frozenset[str]] = frozenset(arm.LINK_KEYS) | {"delta"}

    def __post_init__(self):
        object.__setattr__(self, "a", _frozen(arm.check_minimal_parameters(self.a)))

    @classmethod
    def from_links(cls, *, gravity: float = 0.0, **links) -> "Planar2Arm":
        """From masses (kg), lengths (m), inertias (kg m^2), ``delta`` (rad) and ``gravity`` (m/s^2)."""
        return cls(arm.minimal_parameters(**links, gravity=gravity), links=dict(links))

    @classmethod
    def from_parameters(cls, a) -> "Planar2Arm":
        """From the minimal vector a (4 entries, or 6 with gravity)."""
        return cls(np.asarray(a, dtype=float))

    @classmethod
    def from_spec(cls, spec, *, where, agent, number=None, origins=None):
        number = _spec_number if number is None else number
        at = {key: f"{_key_entry(where, origins, key)}.{key}" for key in cls.spec_keys}
        gravity = number(spec.get("gravity", 0.0), at["gravity"], nonnegative=True)
        if "links" in spec and "a" in spec:
            entries = sorted({_key_entry(where, origins, "links"), _key_entry(where, origins, "a")})
            raise ModelSpecError(f"{' and '.join(entries)}: give either 'links' or 'a', not both")
        if "links" in spec:
            links = spec["links"]
            if not isinstance(links, Mapping):
                raise ModelSpecError(f"{at['links']} must be a mapping, got {type(links).__name__}")
            unknown = sorted(str(k) for k in links if k not in cls.LINK_SPEC_KEYS)
            if unknown:
                raise ModelSpecError(f"{at['links']}: unknown key {unknown[0]!r} "
                                     f"(allowed: {', '.join(sorted(cls.LINK_SPEC_KEYS))})")
            missing = [k for k in arm.LINK_KEYS if k not in links]
            if missing:
                raise ModelSpecError(f"{at['links']}: missing {missing[0]!r} (needs {', '.join(arm.LINK_KEYS)})")
            values = {k: number(links[k], f"{at['links']}.{k}", positive=k != "delta") for k in links}
            try:
                return cls.from_links(**values, gravity=gravity)
            except ValueError as exc:
                raise ModelSpecError(f"{where}: {exc}") from None
        if "a" in spec:
            a = spec["a"]
            if not isinstance(a, list):
                raise ModelSpecError(f"{at['a']} must be a list of 4 numbers (6 with gravity), got {reprlib.repr(a)}")
            a = [number(x, f"{at['a']}[{k}]") for k, x in enumerate(a)]
            if gravity and len(a) == 4:
                raise ModelSpecError(f"{where}: gravity = {gravity} needs a with 6 entries (a5, a6), got 4")
            try:
                return cls.from_parameters(a)
            except ValueError as exc:
                raise ModelSpecError(f"{where if agent is None else f'agent {agent}'}: {exc}") from None
        raise ModelSpecError(f"{where}: a planar2 arm needs 'links' (physical data) or 'a' (minimal parameters)")

    @property
    def parameters(self) -> np.ndarray:
        return self.a

    @property
    def gravity(self) -> bool:
        """Whether a carries the gravity parameters a5, a6."""
        return self.a.shape[0] == 6

    @classmethod
    def plant(cls, models, dof):
        return _Planar2Plant(np.stack([mod.a for mod in models]))

    def __eq__(self, other):
        if not isinstance(other, Planar2Arm):
            return NotImplemented
        return self.a.shape == other.a.shape and bool(np.array_equal(self.a, other.a))

    def __hash__(self):
        return hash((self.kind, self.a.tobytes()))

    def __repr__(self):
        return f"Planar2Arm(a={self.a.tolist()})"


@dataclass(frozen=True)
class DoubleIntegrator(AgentModel):
    """q̈ = τ in every coordinate (Remark 3): unit mass, so a = [1] and Y(ζ̇) = ζ̇."""

    kind: ClassVar[str] = "double_integrator"
    spec_keys: ClassVar[frozenset[str]] = frozenset({"gravity"})
    controller: ClassVar[str] = "remark3"

    @classmethod
    def from_spec(cls, spec, *, where, agent, number=None, origins=None):
        number = _spec_number if number is None else number
        # a shared `model:` entry may set gravity for the arms; a double integrator has none
        at = f"{_key_entry(where, origins, 'gravity')}.gravity"
        if "gravity" in spec and number(spec["gravity"], at) != 0.0:
            raise ModelSpecError(f"{at} must be 0 for a double_integrator (it has no gravity term)")
        return cls()

    @property
    def parameters(self) -> np.ndarray:
        return _UNIT_MASS

    @classmethod
    def plant(cls, models, dof):
        return _DoubleIntegratorPlant(len(models), dof)


_UNIT_MASS = _frozen([1.0])

#: kind -> model class: the one registry the loader and the simulator use
MODELS: Mapping[str, type[AgentModel]] = {cls.kind: cls for cls in (Planar2Arm, DoubleIntegrator)}


def default_kind(spec: Mapping) -> str:
    """The kind of a file entry without ``kind``: the one kind whose own keys it uses, else
    ``double_integrator`` (a graph-only file is valid: its agents are Remark 3's)."""
    users = [kind for kind, cls in MODELS.items() if set(spec) & cls.identifying_keys]
    return users[0] if len(users) == 1 else DoubleIntegrator.kind


def standard_arms(factors: Sequence[float] = (1.0, 1.2, 0.9, 1.4, 1.1, 1.3)) -> tuple[Planar2Arm, ...]:
    """Slotine & Li's textbook arm (m1 = 1, m2 = 2 kg, l1 = 1, lc1 = 0.5, lc2 = 0.6 m,
    I1 = 0.12, I2 = 0.25 kg m^2, delta = 30 deg) with masses and inertias scaled by each factor:
    non-identical "standard two-DOF planar robots", heavy enough for K = 40 at a 5 ms hold."""
    return tuple(Planar2Arm.from_links(m1=f, m2=2.0 * f, l1=1.0, lc1=0.5, lc2=0.6, I1=0.12 * f, I2=0.25 * f,
                                       delta=math.pi / 6) for f in factors)
