"""The one owner of a linear delay system and its characteristic matrix.

A :class:`DelaySystem` is the retarded delay differential equation

    x'(t) = A_0 x(t) + sum_k A_k x(t - tau_k),          x in R^N,

with characteristic matrix

    M(p) = p I - A_0 - sum_k A_k exp(-tau_k p).

It is stored in a canonical sparse form: the undelayed diagonal ``d`` of A_0 and a list of
*coupling entries* (row, col, value, delay) holding everything else (off-diagonal entries of A_0
with delay 0, and every delayed entry, diagonal ones included), so that

    M(p) = diag(p - d) - C(p),     C(p) = sum_e value_e exp(-delay_e p) E_{row_e, col_e}.

The consensus network of the paper gives two such systems (:meth:`DelaySystem.from_network`):

* positions, eq. (15): x = Delta q, d_i = -sum_j w_ij, entries (i, j, w_ij, T_ij), so
  M(p) = p I + D_w - W_T(p) and G(p) = M(p)^{-1};
* observer, eq. (4): the same with b_ij;

and, with a leader (Corollary 1, eq. 25), their grounded versions with d_i -= x_i0. Any other
linear delay system (the closed loops of baseline consensus protocols, say) is built with
:meth:`DelaySystem.from_matrices` or :meth:`DelaySystem.from_entries`, and every analysis
(roots, argument counts, certificates, frequency responses, Padé models, sympy) takes it the
same way.

Example
-------
A directed 3-ring of the position system, and a hand-built scalar DDE x' = -x + 0.5 x(t - 1):

>>> from delaycons.analysis import Network, DelaySystem
>>> net = Network.from_edges(3, [(1, 3, 1.0, 1.0, 0.5), (2, 1, 1.0, 1.0, 0.5), (3, 2, 1.0, 1.0, 0.5)])
>>> sys_w = net.system("w")                      # == DelaySystem.from_network(net, "w")
>>> sys_w.matrix(0.0).real                       # M(0) = L_w
array([[ 1.,  0., -1.],
       [-1.,  1.,  0.],
       [ 0., -1.,  1.]])
>>> dde = DelaySystem.from_matrices([[-1.0]], [(1.0, [[0.5]])])
>>> complex(dde.matrix(0.0)[0, 0])               # p + 1 - 0.5 exp(-p) at p = 0
(0.5+0j)
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from types import MappingProxyType
from typing import Mapping

import numpy as np
import scipy.sparse as sp

from .network import Network, _which

__all__ = ["DelaySystem", "DelaySystemError", "as_system"]


class DelaySystemError(ValueError):
    """A delay system that cannot be built as given; the message names the entry."""


def _ro(arr, dtype) -> np.ndarray:
    out = np.array(arr, dtype=dtype, copy=True).reshape(-1)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class DelaySystem:
    """x'(t) = A_0 x(t) + sum_k A_k x(t - tau_k), in canonical sparse form (module docstring).

    Build one with :meth:`from_network`, :meth:`from_matrices` or :meth:`from_entries`, or take
    a network's own with :meth:`Network.system`.

    Attributes
    ----------
    diagonal : (N,) array
        d, the undelayed diagonal of A_0 (d_i = -(sum_j x_ij + x_i0) for a network system).
    rows, cols : (E,) int arrays
        0-based positions of the coupling entries.
    values : (E,) array
        Their values a_e (x_ij for a network system).
    delays : (E,) array
        Their delays (s), >= 0 (0: an off-diagonal entry of A_0).
    name : str
    labels : tuple of str
        One label per state, for messages ("agent 3", "x[2]", "v[4]").
    zero_multiplicity : int or None
        The algebraic multiplicity of the root p = 0 when it is known from the structure (the
        consensus zero roots of a protocol); None: not known a priori (a network system derives
        it from its graph, see ``analysis.spectrum.zero_root``).
    network, which, leader :
        The network, ``"w"`` or ``"b"`` and the grounding a network system was built from
        (None, None, False otherwise).
    """

    diagonal: np.ndarray
    rows: np.ndarray
    cols: np.ndarray
    values: np.ndarray
    delays: np.ndarray
    name: str = "delay system"
    labels: tuple[str, ...] = ()
    zero_multiplicity: int | None = None
    network: Network | None = field(default=None, repr=False)
    which: str | None = None
    leader: bool = False

    def __post_init__(self):
        d = _ro(self.diagonal, float)
        rows, cols = _ro(self.rows, np.int64), _ro(self.cols, np.int64)
        values, delays = _ro(self.values, float), _ro(self.delays, float)
        size = d.shape[0]
        if size < 1:
            raise DelaySystemError("a delay system needs at least one state")
        if not (rows.shape == cols.shape == values.shape == delays.shape):
            raise DelaySystemError("coupling entry arrays must have equal lengths")
        if not np.all(np.isfinite(d)):
            k = int(np.flatnonzero(~np.isfinite(d))[0])
            raise DelaySystemError(f"diagonal[{k}] must be finite, got {d[k]}")
        for label, idx in (("rows", rows), ("cols", cols)):
            bad = np.flatnonzero((idx < 0) | (idx >= size))
            if bad.size:
                raise DelaySystemError(f"{label}[{bad[0]}] = {idx[bad[0]]} is outside 0..{size - 1}")
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise DelaySystemError(f"values[{bad[0]}] must be finite, got {values[bad[0]]}")
        bad = np.flatnonzero(~np.isfinite(delays) | (delays < 0))
        if bad.size:
            raise DelaySystemError(f"delays[{bad[0]}] must be a finite number >= 0, got {delays[bad[0]]}")
        undelayed_diag = (rows == cols) & (delays == 0)
        if np.any(undelayed_diag):
            raise DelaySystemError("undelayed diagonal entries belong in `diagonal` (use from_entries)")
        labels = tuple(self.labels) if self.labels else tuple(f"x[{i + 1}]" for i in range(size))
        if len(labels) != size:
            raise DelaySystemError(f"labels must name each of the {size} states, got {len(labels)}")
        if self.zero_multiplicity is not None and (int(self.zero_multiplicity) != self.zero_multiplicity
                                                   or self.zero_multiplicity < 0):
            raise DelaySystemError(f"zero_multiplicity must be a whole number >= 0, got {self.zero_multiplicity!r}")
        for name, value in (("diagonal", d), ("rows", rows), ("cols", cols), ("values", values),
                            ("delays", delays), ("labels", labels)):
            object.__setattr__(self, name, value)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_entries(cls, size: int, rows, cols, values, delays, *, name: str = "delay system",
                     labels=(), zero_multiplicity: int | None = None) -> "DelaySystem":
        """Build from (row, col, value, delay) entries with 0-based positions; delay 0 means A_0.

        Entries with the same (row, col, delay) are summed; undelayed diagonal entries form
        ``diagonal``; entries that sum to zero are dropped.
        """
        rows = np.asarray(rows, dtype=np.int64).reshape(-1)
        cols = np.asarray(cols, dtype=np.int64).reshape(-1)
        values = np.asarray(values, dtype=float).reshape(-1)
        delays = np.asarray(delays, dtype=float).reshape(-1)
        if not (rows.shape == cols.shape == values.shape == delays.shape):
            raise DelaySystemError("entry arrays must have equal lengths")
        for label, idx in (("rows", rows), ("cols", cols)):
            bad = np.flatnonzero((idx < 0) | (idx >= size))
            if bad.size:
                raise DelaySystemError(f"{label}[{bad[0]}] = {idx[bad[0]]} is outside 0..{size - 1}")
        diag_mask = (rows == cols) & (delays == 0)
        d = np.bincount(rows[diag_mask], weights=values[diag_mask], minlength=size).astype(float)
        keep = ~diag_mask
        rows, cols, values, delays = rows[keep], cols[keep], values[keep], delays[keep]
        if rows.size:
            keys = np.stack([rows, cols, delays.view(np.int64)], axis=1)
            uniq, inverse = np.unique(keys, axis=0, return_inverse=True)
            summed = np.bincount(inverse.reshape(-1), weights=values, minlength=uniq.shape[0])
            nonzero = summed != 0
            rows, cols = uniq[nonzero, 0], uniq[nonzero, 1]
            delays = uniq[nonzero, 2].copy().view(float)
            values = summed[nonzero]
        return cls(diagonal=d, rows=rows, cols=cols, values=values, delays=delays, name=name,
                   labels=tuple(labels), zero_multiplicity=zero_multiplicity)

    @classmethod
    def from_matrices(cls, A0, delayed=(), *, name: str = "delay system", labels=(),
                      zero_multiplicity: int | None = None) -> "DelaySystem":
        """Build from dense or sparse A_0 and ``delayed = [(tau_k, A_k), ...]`` (tau_k > 0 in s)."""
        a0 = sp.coo_matrix(A0)
        if a0.shape[0] != a0.shape[1]:
            raise DelaySystemError(f"A0 must be square, got shape {a0.shape}")
        size = a0.shape[0]
        parts = [(a0.row, a0.col, a0.data.astype(float), np.zeros(a0.nnz))]
        for k, item in enumerate(delayed):
            try:
                tau, mat = item
            except (TypeError, ValueError):
                raise DelaySystemError(f"delayed[{k}] must be a (tau, A) pair") from None
            tau = float(tau)
            if not np.isfinite(tau) or tau <= 0:
                raise DelaySystemError(f"delayed[{k}]: tau must be a finite number > 0, got {tau}")
            ak = sp.coo_matrix(mat)
            if ak.shape != (size, size):
                raise DelaySystemError(f"delayed[{k}]: A must have shape ({size}, {size}), got {ak.shape}")
            parts.append((ak.row, ak.col, ak.data.astype(float), np.full(ak.nnz, tau)))
        rows, cols, values, delays = (np.concatenate([p[i] for p in parts]) for i in range(4))
        return cls.from_entries(size, rows, cols, values, delays, name=name, labels=labels,
                                zero_multiplicity=zero_multiplicity)

    @classmethod
    def from_network(cls, network: Network, which: str = "w", *, leader: bool = False) -> "DelaySystem":
        """The position system (``"w"``, eq. 15) or the observer (``"b"``, eq. 4) of ``network``,
        grounded by the leader's links when ``leader`` (Corollary 1, eq. 25).

        Prefer :meth:`Network.system`, which returns one cached object per (which, leader).
        """
        _which(which)
        x = network.weights(which)
        c = network.in_degree_weights(which).astype(float)
        if leader:
            if network.leader is None:
                raise DelaySystemError("leader=True but the network has no leader")
            ground = np.zeros(network.n)
            ground[network.leader.to] = network.leader.weights(which)
            c = c + ground
        kind = {"w": "positions (W, eq. 15)", "b": "observer (B, eq. 4)"}[which]
        name = f"{network.name}: {kind}" + (", leader-grounded (eq. 25)" if leader else "")
        return cls(diagonal=-c, rows=network.to, cols=network.frm, values=x, delays=network.delay,
                   name=name, labels=tuple(f"agent {i}" for i in range(1, network.n + 1)),
                   network=network, which=which, leader=bool(leader))

    # ------------------------------------------------------------------ shape and data
    @property
    def size(self) -> int:
        """N, the number of states."""
        return int(self.diagonal.shape[0])

    @property
    def num_entries(self) -> int:
        return int(self.rows.shape[0])

    @property
    def tau_max(self) -> float:
        """The largest delay (s); 0 for an ODE."""
        return float(self.delays.max()) if self.delays.size else 0.0

    @cached_property
    def distinct_delays(self) -> np.ndarray:
        """Sorted distinct delays > 0 (s)."""
        out = np.unique(self.delays[self.delays > 0])
        out.setflags(write=False)
        return out

    @property
    def is_network(self) -> bool:
        return self.network is not None

    @cached_property
    def grounding(self) -> np.ndarray:
        """(N,) x_i0 of a leader-grounded network system, zeros otherwise."""
        out = np.zeros(self.size)
        if self.network is not None and self.leader:
            out[self.network.leader.to] = self.network.leader.weights(self.which)
        out.setflags(write=False)
        return out

    def gershgorin_radii(self, line: float = 0.0) -> np.ndarray:
        """r_i(line) = sum_e |a_e| exp(-line tau_e) over the coupling entries of row i.

        On Re p >= line, |C(p)_ij| <= |a| exp(-line tau), so every root p there satisfies
        |p - d_i| <= r_i(line) for some i (Gershgorin on M(p) = diag(p - d) - C(p)).
        """
        return np.bincount(self.rows, weights=np.abs(self.values) * np.exp(-line * self.delays),
                           minlength=self.size)

    def root_bound(self, line: float = 0.0) -> float:
        """A proven bound: every root with Re p >= line has |p - line| <= this."""
        return float(np.max(np.abs(line - self.diagonal) + self.gershgorin_radii(line)))

    def right_bound(self) -> float:
        """A proven bound b with Re p <= b for every root p.

        A root p with Re p = x satisfies |p - d_i| <= r_i(x) for some row i (Gershgorin, with
        |e^{-tau p}| = e^{-tau x}), hence x <= d_i + r_i(x). Each r_i(x) = sum |a_e| e^{-tau_e x}
        is convex and non-increasing, so x - d_i - r_i(x) is increasing and its zero b_i is
        unique; b = max_i b_i (0 for a consensus network without grounding: b_i = 0 exactly when
        row i's weights sum to c_i).
        """
        return self._right_bound

    @cached_property
    def _right_bound(self) -> float:
        # the system is immutable and the bound is asked for at every stage of a root search
        if not self.num_entries:
            return float(np.max(self.diagonal))
        rowsum = self.gershgorin_radii(0.0)
        lo = self.diagonal.copy()                               # x - d - r(x) < 0 at x = d when r > 0
        hi = self.diagonal + rowsum                             # r(x) <= r(0) for x >= 0 ...
        hi = np.where(hi >= 0.0, hi, 0.0)                       # ... so the zero lies below max(0, d + r(0))
        hi = np.maximum(hi, lo)
        for _ in range(200):                                    # bisection, vectorised over rows
            mid = 0.5 * (lo + hi)
            with np.errstate(over="ignore"):                    # inf far left: x - d - r < 0 there
                r = np.bincount(self.rows, weights=np.abs(self.values) * np.exp(-mid[self.rows] * self.delays),
                                minlength=self.size)
            positive = mid - self.diagonal - r > 0.0
            hi = np.where(positive, mid, hi)
            lo = np.where(positive, lo, mid)
            if np.all(hi - lo <= 4 * np.finfo(float).eps * np.maximum(1.0, np.abs(hi))):
                break
        return float(np.max(hi))

    # ------------------------------------------------------------------ structure
    @cached_property
    def components(self) -> tuple[np.ndarray, ...]:
        """The strongly connected components of the coupling graph, in topological order.

        The coupling graph has an arc col -> row for every coupling entry (row i reads state
        col). Ordered so that a component reads only from itself and from components before it,
        M(p) is block lower triangular and det M(p) is the product of the components' principal
        blocks' determinants. Each entry is a sorted (N_c,) array of 0-based states.
        """
        from scipy.sparse.csgraph import connected_components
        n = self.size
        graph = sp.csr_matrix((np.ones(self.num_entries), (self.cols, self.rows)), shape=(n, n))
        count, label = connected_components(graph, directed=True, connection="strong")
        between = label[self.rows] != label[self.cols]
        # Kahn's algorithm on the condensation (arcs label[col] -> label[row])
        src, dst = label[self.cols][between], label[self.rows][between]
        arcs = np.unique(src * count + dst) if src.size else np.empty(0, dtype=np.int64)
        src, dst = arcs // count, arcs % count
        indegree = np.bincount(dst, minlength=count)
        succ = sp.csr_matrix((np.ones(src.size), (src, dst)), shape=(count, count))
        order, ready = [], list(np.flatnonzero(indegree == 0)[::-1])
        while ready:
            c = ready.pop()
            order.append(c)
            for nxt in succ.indices[succ.indptr[c]:succ.indptr[c + 1]]:
                indegree[nxt] -= 1
                if indegree[nxt] == 0:
                    ready.append(nxt)
        members = np.argsort(label, kind="stable")
        starts = np.concatenate([[0], np.cumsum(np.bincount(label, minlength=count))])
        out = []
        for c in order:
            states = members[starts[c]:starts[c + 1]].copy()
            states.setflags(write=False)
            out.append(states)
        return tuple(out)

    def subsystem(self, states, *, zero_multiplicity: int | None = None) -> "DelaySystem":
        """The principal block of M(p) on ``states`` (0-based), as a system of its own.

        Coupling entries with both ends in ``states`` are kept; entries reading other states are
        dropped (for a component of :attr:`components` they sit below the block diagonal and do
        not change det M). The diagonal keeps d_i (for a network: the full in-degree weight,
        links from outside included).
        """
        states = np.unique(np.asarray(states, dtype=np.int64).reshape(-1))
        where = np.full(self.size, -1, dtype=np.int64)
        where[states] = np.arange(states.size)
        keep = (where[self.rows] >= 0) & (where[self.cols] >= 0)
        labels = tuple(self.labels[i] for i in states.tolist())
        shown = ", ".join(labels[:4]) + (", ..." if len(labels) > 4 else "")
        return DelaySystem(diagonal=self.diagonal[states], rows=where[self.rows[keep]], cols=where[self.cols[keep]],
                           values=self.values[keep], delays=self.delays[keep], name=f"{self.name} [{shown}]",
                           labels=labels, zero_multiplicity=zero_multiplicity)

    @cached_property
    def spectral_components(self):
        """The components of :attr:`components` classified by what their determinant allows
        (:func:`~delaycons.analysis.spectrum.structure.decompose`, computed once)."""
        from .spectrum.structure import decompose
        return decompose(self)

    # ------------------------------------------------------------------ M(p) and M'(p)
    def _coupling(self, p) -> np.ndarray:
        """(K, E) values a_e exp(-tau_e p_k) for a vector of p."""
        p = np.asarray(p, dtype=complex).reshape(-1)
        return self.values[None, :] * np.exp(-np.outer(p, self.delays))

    def matrix(self, p: complex) -> np.ndarray:
        """Dense (N, N) complex M(p)."""
        return self.matrix_stack(np.array([p]))[0]

    def matrix_stack(self, p, row_scale: np.ndarray | None = None) -> np.ndarray:
        """(K, N, N) stack of M(p_k) for a vector p (one call for a whole frequency sweep);
        with ``row_scale`` (K, N), row i of M(p_k) divided by row_scale[k, i] (the same numbers
        as dividing the stack afterwards, without a pass over its zeros)."""
        p = np.asarray(p, dtype=complex).reshape(-1)
        n = self.size
        stack = np.zeros((p.size, n, n), dtype=complex)
        flat = stack.reshape(p.size, n * n)
        diag = p[:, None] - self.diagonal[None, :]
        # scaled entry by entry only where every place holds one term (else (c + d) / s is meant)
        scale_entries = row_scale is not None and self.places_distinct
        if self._pairs_unique:
            # every place is written once on zeros: -a_e e^{-tau_e p} itself, formed in place
            # (the same numbers as subtracting a_e e^{-tau_e p}, in a third of the passes)
            minus = np.exp(np.multiply.outer(p, self._minus_delays))
            minus *= self._minus_values
            if scale_entries:
                minus /= row_scale[:, self.rows]
            flat[:, self._flat_places] = minus
        else:
            # entries that share a place are summed there
            np.subtract.at(stack, (slice(None), self.rows, self.cols), self._coupling(p))
        if scale_entries:
            diag /= row_scale
        flat[:, ::n + 1] += diag
        if row_scale is not None and not scale_entries:
            stack /= row_scale[:, :, None]
        return stack

    @cached_property
    def places_distinct(self) -> bool:
        """Every entry of M(p) is one term: no two coupling entries share a place, and none lies
        on the diagonal."""
        return self._pairs_unique and not bool(np.any(self.rows == self.cols))

    @cached_property
    def _minus_delays(self) -> np.ndarray:
        return -self.delays

    @cached_property
    def _minus_values(self) -> np.ndarray:
        return -self.values

    @cached_property
    def _flat_places(self) -> np.ndarray:
        """row_e N + col_e: the coupling entries' places in a flattened (N, N) matrix."""
        return self.rows * self.size + self.cols

    @cached_property
    def _pairs_unique(self) -> bool:
        """No two coupling entries share a (row, col) (true for every network system)."""
        return bool(np.unique(self._flat_places).size == self.num_entries)

    @cached_property
    def row_sums(self) -> sp.csr_matrix:
        """(N, entries) 0/1 matrix with a 1 at (row_e, e): ``row_sums @ x`` sums x over each row's
        coupling entries."""
        return sp.csr_matrix((np.ones(self.num_entries), (self.rows, np.arange(self.num_entries))),
                             shape=(self.size, self.num_entries))

    def derivative(self, p: complex) -> np.ndarray:
        """Dense (N, N) complex M'(p) = I + sum_e tau_e a_e exp(-tau_e p) E_e."""
        n = self.size
        out = np.eye(n, dtype=complex)
        np.add.at(out, (self.rows, self.cols), self.delays * self._coupling(p)[0])
        return out

    def sparse(self, p: complex) -> sp.csc_matrix:
        """Sparse (N, N) complex M(p) (duplicates summed)."""
        n = self.size
        idx = np.arange(n)
        vals = np.concatenate([p - self.diagonal, -self._coupling(p)[0]])
        return sp.csc_matrix((vals, (np.concatenate([idx, self.rows]), np.concatenate([idx, self.cols]))),
                             shape=(n, n), dtype=complex)

    def sparse_derivative(self, p: complex) -> sp.csc_matrix:
        """Sparse (N, N) complex M'(p)."""
        n = self.size
        idx = np.arange(n)
        vals = np.concatenate([np.ones(n), self.delays * self._coupling(p)[0]])
        return sp.csc_matrix((vals, (np.concatenate([idx, self.rows]), np.concatenate([idx, self.cols]))),
                             shape=(n, n), dtype=complex)

    def normalised_coupling(self, p) -> np.ndarray:
        """(K, E) entries of diag(p - d)^{-1} C(p): M(p) row-scaled to I - this, for det M(p) /
        prod_i (p - d_i), the function whose argument the contour counts follow (it tends to 1
        far out in the right half-plane, so its phase turns only near roots)."""
        p = np.asarray(p, dtype=complex).reshape(-1)
        return self._coupling(p) / (p[:, None] - self.diagonal[None, self.rows])

    @cached_property
    def a0(self) -> sp.csr_matrix:
        """Sparse real A_0."""
        undelayed = self.delays == 0
        n = self.size
        idx = np.arange(n)
        return sp.csr_matrix((np.concatenate([self.diagonal, self.values[undelayed]]),
                              (np.concatenate([idx, self.rows[undelayed]]),
                               np.concatenate([idx, self.cols[undelayed]]))), shape=(n, n))

    def delayed_matrices(self) -> list[tuple[float, sp.csr_matrix]]:
        """[(tau_k, A_k)] for each distinct delay > 0, A_k sparse real."""
        out = []
        for tau in self.distinct_delays.tolist():
            sel = self.delays == tau
            out.append((tau, sp.csr_matrix((self.values[sel], (self.rows[sel], self.cols[sel])),
                                           shape=(self.size, self.size))))
        return out

    # ------------------------------------------------------------------ other views
    def pade(self, order: int):
        """A python-control ``StateSpace`` with each delay replaced by its Padé approximant.

        The undelayed part x' = A_0 x + u is closed in positive feedback with u = sum over
        (col, tau) groups of Pade_tau(x_col) weighted into the rows that read x_col(t - tau).
        Its poles approximate the characteristic roots near the origin.
        """
        import control
        if isinstance(order, bool) or int(order) != order or order < 1:
            raise DelaySystemError(f"order must be a whole number >= 1, got {order!r}")
        n = self.size
        a0 = self.a0.toarray()
        plant = control.ss(a0, np.eye(n), np.eye(n), np.zeros((n, n)))
        delayed = self.delays > 0
        if not np.any(delayed):
            return plant
        rows, cols, vals, taus = (arr[delayed] for arr in (self.rows, self.cols, self.values, self.delays))
        groups, inverse = np.unique(np.stack([cols, taus.view(np.int64)], axis=1), axis=0, return_inverse=True)
        inverse = inverse.reshape(-1)
        blocks = []
        for col, tau_bits in groups:
            num, den = control.pade(float(np.int64(tau_bits).view(float)), int(order))
            blocks.append(control.ss(control.tf(num, den)))
        delays = control.append(*blocks)
        g = groups.shape[0]
        select = np.zeros((g, n))
        select[np.arange(g), groups[:, 0]] = 1.0
        weigh = np.zeros((n, g))
        np.add.at(weigh, (rows, inverse), vals)
        loop = control.series(_static(select), delays, _static(weigh))
        return control.feedback(plant, loop, sign=1)

    def sympy_matrix(self, *, exact: bool = True):
        """M(p) in sympy and the values its symbols stand for.

        Returns ``(M, values, p)``: with ``exact`` every number is the rational its shortest
        decimal form denotes (0.1 -> 1/10); otherwise a network system names its weights and
        delays ``w_{i,j}``, ``T_{i,j}`` (and ``w_{i,0}`` for grounding), any other system
        ``a_{r,c}`` / ``tau_{r,c}``, and ``values`` maps each symbol to its rational.
        """
        from .symbolic import delay_system_sympy
        return delay_system_sympy(self, exact=exact)

    # ------------------------------------------------------------------ facts, computed once
    @cached_property
    def zero_root(self):
        """:class:`~delaycons.analysis.spectrum.ZeroRoot` of a network system (computed once)."""
        from .spectrum import zero_root
        return zero_root(self)

    @cached_property
    def certificate(self):
        """The delay-independent Gershgorin certificate (computed once)."""
        from .spectrum import delay_independent_certificate
        return delay_independent_certificate(self)

    @property
    def spanning_tree(self):
        """The follower graph's spanning tree (network systems; cached on the network)."""
        return self._network().spanning_tree

    @property
    def gamma(self) -> np.ndarray:
        """gamma of the Laplacian of this system's weights (network systems; cached on the network)."""
        return self._network().gamma(self.which)

    @cached_property
    def sigma(self) -> float:
        """1 / (1 + sum_ij gamma_i x_ij T_ij): sigma_S (W, Theorem 1) or sigma_v (B, eq. 5)."""
        from .graph import sigma
        return sigma(self._network(), self.gamma, self.which)

    def _network(self) -> Network:
        if self.network is None:
            raise DelaySystemError(f"{self.name}: graph facts need a network system (DelaySystem.from_network)")
        return self.network

    # ------------------------------------------------------------------ identity
    def _key(self):
        return (self.diagonal.tobytes(), self.rows.tobytes(), self.cols.tobytes(), self.values.tobytes(),
                self.delays.tobytes(), self.zero_multiplicity)

    def __eq__(self, other):
        if not isinstance(other, DelaySystem):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self):
        return hash(self._key())

    def __repr__(self):
        return (f"DelaySystem({self.name!r}: {self.size} states, {self.num_entries} coupling entries, "
                f"{self.distinct_delays.size} distinct delays, tau_max = {self.tau_max:g} s)")

    def describe(self) -> Mapping[str, object]:
        """A plain summary (for JSON and reports)."""
        return MappingProxyType({"name": self.name, "states": self.size, "entries": self.num_entries,
                                 "distinct_delays": int(self.distinct_delays.size), "tau_max": self.tau_max})


def _static(gain: np.ndarray):
    import control
    rows, cols = gain.shape
    return control.ss(np.zeros((0, 0)), np.zeros((0, cols)), np.zeros((rows, 0)), gain)


def as_system(obj, which: str | None = None, leader: bool | None = None) -> DelaySystem:
    """The :class:`DelaySystem` an analysis function was given.

    ``obj`` is a :class:`DelaySystem` (then ``which`` and ``leader`` must not be given: the
    system already says what it is) or a :class:`Network` (then ``which`` defaults to ``"w"`` and
    ``leader`` to False, and the network's cached system is returned).
    """
    if isinstance(obj, DelaySystem):
        if which is not None or leader is not None:
            raise TypeError("which= and leader= select a network's system; a DelaySystem was given")
        return obj
    if isinstance(obj, Network):
        return obj.system("w" if which is None else which, leader=bool(leader))
    raise TypeError(f"expected a DelaySystem or a Network, got {type(obj).__name__}")
