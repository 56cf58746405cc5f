"""The validated network of the paper: who receives from whom, with which weights and delays.

Conventions kept from the paper (Section II-A): agents are labelled ``1..n`` in files and
messages and indexed ``0..n-1`` in arrays; ``w_ij > 0`` means agent *i* receives from agent
*j*; ``T_ij`` is the delay of that link. ``W`` (position coupling, eq. 6) and ``B`` (observer,
eq. 4) share one edge set. The optional virtual leader is vertex ``0`` (Section IV).

The edge list is the primary representation, so that 10^5-agent sparse graphs stay cheap;
dense ``W``, ``B``, ``T`` are derived on demand for small networks.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.sparse as sp

__all__ = ["Leader", "Network", "NetworkError"]


class NetworkError(ValueError):
    """A network that violates the model's assumptions; the message names the entry."""


def _as_float_vector(name: str, value, size: int | None = None) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 1 or (size is not None and arr.shape[0] != size):
        want = f"({size},)" if size is not None else "a vector"
        raise NetworkError(f"{name} must have shape {want}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise NetworkError(f"{name} must be finite, got {arr.tolist()}")
    return arr


@dataclass(frozen=True)
class Leader:
    """A constant-velocity virtual leader (vertex 0, Section IV).

    Parameters
    ----------
    position : (m,) array
        q_L(0).
    velocity : (m,) array
        The constant velocity q̇_L.
    to : (E0,) int array
        0-based indices of the agents that receive from the leader.
    w, b, delay : (E0,) arrays
        w_i0, b_i0 and T_i0 (s) of those links.
    """

    position: np.ndarray
    velocity: np.ndarray
    to: np.ndarray
    w: np.ndarray
    b: np.ndarray
    delay: np.ndarray

    def dense(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(w_i0, b_i0, T_i0) as length-n vectors, zero where agent i has no leader link."""
        out = [np.zeros(n), np.zeros(n), np.zeros(n)]
        for vec, values in zip(out, (self.w, self.b, self.delay)):
            vec[self.to] = values
        return out[0], out[1], out[2]


@dataclass(frozen=True)
class Network:
    """A directed network with one constant delay per link.

    Parameters
    ----------
    n : int
        Number of agents.
    dof : int
        m, the dimension of each agent's configuration.
    to, frm : (E,) int arrays
        0-based receiver i and sender j of each link (information flows j -> i).
    w, b : (E,) arrays
        w_ij (eq. 1, 6) and b_ij (eq. 4) of each link, > 0.
    delay : (E,) array
        T_ij in seconds, > 0.
    leader : Leader or None

    Use :meth:`from_edges` or :meth:`from_matrices`; both validate.
    """

    n: int
    dof: int
    to: np.ndarray
    frm: np.ndarray
    w: np.ndarray
    b: np.ndarray
    delay: np.ndarray
    leader: Leader | None = None
    name: str = field(default="network", compare=False)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_edges(cls, n: int, edges, *, dof: int = 1, leader: Leader | None = None,
                   name: str = "network") -> "Network":
        """Build from an iterable of ``(to, from, w, b, delay)`` with 1-based labels."""
        rows = list(edges)
        if rows:
            arr = np.asarray(rows, dtype=float)
            if arr.ndim != 2 or arr.shape[1] != 5:
                raise NetworkError("edges must be (to, from, w, b, delay) tuples")
            to, frm = arr[:, 0], arr[:, 1]
            if np.any(to != np.round(to)) or np.any(frm != np.round(frm)):
                raise NetworkError("edge endpoints must be whole agent labels")
            return cls.from_arrays(n, to.astype(int) - 1, frm.astype(int) - 1, arr[:, 2], arr[:, 3],
                                   arr[:, 4], dof=dof, leader=leader, name=name)
        return cls.from_arrays(n, [], [], [], [], [], dof=dof, leader=leader, name=name)

    @classmethod
    def from_arrays(cls, n: int, to, frm, w, b, delay, *, dof: int = 1,
                    leader: Leader | None = None, name: str = "network") -> "Network":
        """Build from 0-based edge arrays; validates and sorts links by (to, from)."""
        if isinstance(n, bool) or int(n) != n or n < 1:
            raise NetworkError(f"agents must be a positive whole number, got {n!r}")
        if isinstance(dof, bool) or int(dof) != dof or dof < 1:
            raise NetworkError(f"dof must be a positive whole number, got {dof!r}")
        n, dof = int(n), int(dof)
        to = np.asarray(to, dtype=np.int64).reshape(-1)
        frm = np.asarray(frm, dtype=np.int64).reshape(-1)
        e = to.shape[0]
        w = np.asarray(w, dtype=float).reshape(-1)
        b = np.asarray(b, dtype=float).reshape(-1)
        delay = np.asarray(delay, dtype=float).reshape(-1)
        if not (frm.shape[0] == w.shape[0] == b.shape[0] == delay.shape[0] == e):
            raise NetworkError("edge arrays must have equal lengths")
        for label, idx in (("to", to), ("from", frm)):
            bad = np.flatnonzero((idx < 0) | (idx >= n))
            if bad.size:
                k = bad[0]
                raise NetworkError(f"edges[{k}].{label} = {idx[k] + 1} is not an agent (labels are 1..{n})")
        loops = np.flatnonzero(to == frm)
        if loops.size:
            k = loops[0]
            raise NetworkError(f"edges[{k}] is a self-loop on agent {to[k] + 1}")
        for label, vals in (("w", w), ("b", b), ("delay", delay)):
            bad = np.flatnonzero(~np.isfinite(vals) | (vals <= 0))
            if bad.size:
                k = bad[0]
                raise NetworkError(f"edges[{k}].{label} must be a finite number > 0, got {vals[k]}")
        order = np.lexsort((frm, to))
        to, frm, w, b, delay = to[order], frm[order], w[order], b[order], delay[order]
        dup = np.flatnonzero((np.diff(to) == 0) & (np.diff(frm) == 0))
        if dup.size:
            k = dup[0]
            first, second = sorted((order[k], order[k + 1]))
            raise NetworkError(f"edges[{second}] duplicates edges[{first}]: link {frm[k] + 1} -> {to[k] + 1}")
        if leader is not None:
            _validate_leader(leader, n, dof)
        for arr in (to, frm, w, b, delay):
            arr.setflags(write=False)
        return cls(n=n, dof=dof, to=to, frm=frm, w=w, b=b, delay=delay, leader=leader, name=name)

    @classmethod
    def from_matrices(cls, W, B, T, *, dof: int = 1, leader: Leader | None = None,
                      name: str = "network") -> "Network":
        """Build from dense n x n ``W``, ``B``, ``T`` (entry [i, j]: agent i receives from j)."""
        mats = {}
        for label, value in (("W", W), ("B", B), ("T", T)):
            arr = np.asarray(value, dtype=float)
            if arr.ndim != 2 or arr.shape[0] != arr.shape[1]:
                raise NetworkError(f"{label} must be a square matrix, got shape {arr.shape}")
            bad = np.argwhere(~np.isfinite(arr) | (arr < 0))
            if bad.size:
                i, j = bad[0]
                raise NetworkError(f"{label}[{i + 1}][{j + 1}] must be finite and >= 0, got {arr[i, j]}")
            mats[label] = arr
        n = mats["W"].shape[0]
        for label in ("B", "T"):
            if mats[label].shape != (n, n):
                raise NetworkError(f"{label} must have shape ({n}, {n}) like W, got {mats[label].shape}")
        for label in ("W", "B", "T"):
            diag = np.flatnonzero(np.diag(mats[label]) != 0)
            if diag.size:
                i = diag[0]
                raise NetworkError(f"{label}[{i + 1}][{i + 1}] is a self-loop on agent {i + 1}")
        support_w, support_b = mats["W"] > 0, mats["B"] > 0
        diff = np.argwhere(support_w != support_b)
        if diff.size:
            i, j = diff[0]
            raise NetworkError(f"W and B have different edge sets: W[{i + 1}][{j + 1}] = {mats['W'][i, j]}"
                               f" but B[{i + 1}][{j + 1}] = {mats['B'][i, j]}")
        missing = np.argwhere(support_w & (mats["T"] <= 0))
        if missing.size:
            i, j = missing[0]
            raise NetworkError(f"T[{i + 1}][{j + 1}] must be > 0 on the link {j + 1} -> {i + 1}, got {mats['T'][i, j]}")
        stray = np.argwhere(~support_w & (mats["T"] != 0))
        if stray.size:
            i, j = stray[0]
            raise NetworkError(f"T[{i + 1}][{j + 1}] = {mats['T'][i, j]} but there is no link {j + 1} -> {i + 1}")
        to, frm = np.nonzero(support_w)
        return cls.from_arrays(n, to, frm, mats["W"][to, frm], mats["B"][to, frm], mats["T"][to, frm],
                               dof=dof, leader=leader, name=name)

    # ------------------------------------------------------------------ derived views
    @property
    def num_edges(self) -> int:
        return int(self.to.shape[0])

    def _dense(self, values: np.ndarray) -> np.ndarray:
        out = np.zeros((self.n, self.n))
        out[self.to, self.frm] = values
        return out

    @cached_property
    def W(self) -> np.ndarray:
        """(n, n) weighted adjacency W = [w_ij] (eq. 1)."""
        return self._dense(self.w)

    @cached_property
    def B(self) -> np.ndarray:
        """(n, n) observer adjacency B = [b_ij] (eq. 4)."""
        return self._dense(self.b)

    @cached_property
    def T(self) -> np.ndarray:
        """(n, n) delays T_ij in seconds, 0 where there is no link."""
        return self._dense(self.delay)

    def weights(self, which: str) -> np.ndarray:
        """Edge weights of ``"w"`` (W) or ``"b"`` (B)."""
        if which == "w":
            return self.w
        if which == "b":
            return self.b
        raise ValueError(f"which must be 'w' or 'b', got {which!r}")

    def adjacency(self, which: str = "w") -> sp.csr_matrix:
        """Sparse (n, n) adjacency of W or B."""
        return sp.csr_matrix((self.weights(which), (self.to, self.frm)), shape=(self.n, self.n))

    def laplacian(self, which: str = "w", *, sparse: bool = False):
        """Laplacian L = D - A of eq. (1), for W (``"w"``) or B (``"b"``)."""
        a = self.adjacency(which)
        lap = sp.diags(np.asarray(a.sum(axis=1)).ravel()) - a
        return lap.tocsr() if sparse else lap.toarray()

    def in_degree_weights(self, which: str = "w") -> np.ndarray:
        """(n,) diagonal of D_w (or D_b): sum_j w_ij."""
        return np.bincount(self.to, weights=self.weights(which), minlength=self.n)

    def delay_compensation(self) -> np.ndarray:
        """(n,) diagonal of D_T = diag(1 + sum_j w_ij T_ij) of eq. (15)/(6)."""
        return 1.0 + np.bincount(self.to, weights=self.w * self.delay, minlength=self.n)

    def without_leader(self) -> "Network":
        return Network(n=self.n, dof=self.dof, to=self.to, frm=self.frm, w=self.w, b=self.b,
                       delay=self.delay, leader=None, name=self.name)

    def labels(self) -> list[int]:
        return list(range(1, self.n + 1))


def _validate_leader(leader: Leader, n: int, dof: int) -> None:
    for label, vec in (("position", leader.position), ("velocity", leader.velocity)):
        arr = np.asarray(vec)
        if arr.shape != (dof,):
            raise NetworkError(f"leader.{label} must have {dof} entries (dof), got shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise NetworkError(f"leader.{label} must be finite, got {arr.tolist()}")
    to = np.asarray(leader.to)
    if not (to.shape == np.shape(leader.w) == np.shape(leader.b) == np.shape(leader.delay)):
        raise NetworkError("leader edge arrays must have equal lengths")
    if to.size == 0:
        raise NetworkError("leader.edges must list at least one agent that receives from the leader")
    bad = np.flatnonzero((to < 0) | (to >= n))
    if bad.size:
        k = bad[0]
        raise NetworkError(f"leader.edges[{k}].to = {to[k] + 1} is not an agent (labels are 1..{n})")
    uniq, counts = np.unique(to, return_counts=True)
    if np.any(counts > 1):
        agent = uniq[counts > 1][0]
        k = int(np.flatnonzero(to == agent)[1])
        raise NetworkError(f"leader.edges[{k}] duplicates the leader link to agent {agent + 1}")
    for label, vals in (("w", leader.w), ("b", leader.b), ("delay", leader.delay)):
        vals = np.asarray(vals, dtype=float)
        bad = np.flatnonzero(~np.isfinite(vals) | (vals <= 0))
        if bad.size:
            k = bad[0]
            raise NetworkError(f"leader.edges[{k}].{label} must be a finite number > 0, got {vals[k]}")


def make_leader(position, velocity, to, w, b, delay) -> Leader:
    """Convenience constructor with 0-based ``to``; arrays are copied and frozen."""
    arrays = [np.array(position, dtype=float), np.array(velocity, dtype=float),
              np.array(to, dtype=np.int64).reshape(-1), np.array(w, dtype=float).reshape(-1),
              np.array(b, dtype=float).reshape(-1), np.array(delay, dtype=float).reshape(-1)]
    for arr in arrays:
        arr.setflags(write=False)
    return Leader(*arrays)
