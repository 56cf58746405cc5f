"""Networks to test, benchmark and study with, and closed-form references for some of them.

Deterministic families (rings, circulant ring lattices, complete graphs, paths, stars) take
their weights and delays as numbers; random families take an ``rng`` (a
``numpy.random.Generator``; a seeded default when None) and draw weights and delays uniformly
from ``(low, high)`` pairs (a single number means a constant). Every random family guarantees a
spanning tree unless told otherwise.

Closed forms (Lambert W): a circulant network with one delay T, in which agent i receives from
agent i - k with weight w_k (offsets k = 1..n-1), has the characteristic matrix
M(p) = (p + d) I - e^{-Tp} C, d = sum_k w_k, whose eigenvalues are p + d - mu_j e^{-Tp} with
mu_j = sum_k w_k zeta_j^k, zeta_j = e^{2 pi i j / n}. So every root solves
T (p + d) e^{T (p + d)} = T mu_j e^{T d}, that is p = W_l(T mu_j e^{T d}) / T - d over the
Lambert-W branches l (:func:`circulant_roots`). The directed ring is the case w_1 = w.
"""
from __future__ import annotations

import numpy as np
from scipy.special import lambertw

from .network import Leader, Network

__all__ = ["circulant_roots", "complete", "erdos_renyi", "on_grid", "path", "random_digraph", "ring", "ring_lattice",
           "ring_roots", "rooted_digraph", "scale_free", "star"]

#: Relative slack when an end of a range is itself a whole multiple of a grid step (0.1 / 0.005
#: is 20.000000000000004 in floating point).
_GRID_SLACK = 1e-9


def _rng(rng) -> np.random.Generator:
    return np.random.default_rng(0) if rng is None else rng


def on_grid(values: np.ndarray, step: float | None, spec=None) -> np.ndarray:
    """``values`` rounded to the nearest whole multiple of ``step`` (at least one step; None:
    unchanged), delays on a simulation grid. When ``spec`` is the ``(low, high)`` range they were
    drawn from, the result stays in it: the multiples of ``step`` within [low, high] (a range
    holding none is a ValueError)."""
    if step is None:
        return values
    count = np.maximum(1, np.round(values / step))
    if np.ndim(spec) == 1:
        low, high = (float(x) / step for x in spec)
        first = max(1.0, np.ceil(low * (1.0 - _GRID_SLACK)))
        last = np.floor(high * (1.0 + _GRID_SLACK))
        if first > last:
            raise ValueError(f"the range ({spec[0]:g}, {spec[1]:g}) holds no whole multiple of the delay step {step:g}")
        count = np.clip(count, first, last)
    return count * step


def _draw(spec, size: int, rng: np.random.Generator, *, step: float | None = None) -> np.ndarray:
    """``size`` values: a constant for a number, uniform on [low, high] for a pair; rounded to
    whole multiples of ``step`` when given (delays on a simulation grid, :func:`on_grid`)."""
    if np.ndim(spec) == 0:
        out = np.full(size, float(spec))
    else:
        low, high = (float(x) for x in spec)
        if not low <= high:
            raise ValueError(f"a (low, high) range needs low <= high, got ({low}, {high})")
        out = rng.uniform(low, high, size)
    return on_grid(out, step, spec)


def _sorted_unique(keys: np.ndarray) -> np.ndarray:
    """np.unique by sorting (numpy's hash-based unique is several times slower on 10^6+ keys)."""
    keys = np.sort(keys)
    return keys[np.concatenate([[True], keys[1:] != keys[:-1]])] if keys.size else keys


def _build(n, to, frm, w, b, delay, rng, *, dof, leader, name, delay_step=None) -> Network:
    """A Network from 1-based endpoints; ``b=None`` copies the drawn w."""
    rng = _rng(rng)
    e = len(to)
    w_arr = _draw(w, e, rng)
    b_arr = w_arr.copy() if b is None else _draw(b, e, rng)
    d_arr = _draw(delay, e, rng, step=delay_step)
    return Network.from_arrays(n, np.asarray(to, dtype=np.int64), np.asarray(frm, dtype=np.int64), w_arr,
                               b_arr, d_arr, dof=dof, leader=leader, name=name)


# ------------------------------------------------------------------------------ deterministic
def ring(n: int, *, w=1.0, b=None, delay=1.0, dof: int = 1, leader: Leader | None = None,
         name: str | None = None, rng=None) -> Network:
    """Directed ring: agent i receives from agent i - 1 (agent 1 from agent n)."""
    to = np.arange(1, n + 1)
    frm = np.where(to > 1, to - 1, n)
    return _build(n, to, frm, w, b, delay, rng, dof=dof, leader=leader, name=name or f"ring-{n}")


def ring_lattice(n: int, k: int, *, w=1.0, b=None, delay=1.0, dof: int = 1, leader: Leader | None = None,
                 name: str | None = None, rng=None) -> Network:
    """k-regular directed ring lattice: agent i receives from agents i - 1, ..., i - k (mod n)."""
    if not 1 <= k < n:
        raise ValueError(f"a ring lattice needs 1 <= k < n, got k = {k}, n = {n}")
    to = np.repeat(np.arange(n), k)
    frm = (to - np.tile(np.arange(1, k + 1), n)) % n
    return _build(n, to + 1, frm + 1, w, b, delay, rng, dof=dof, leader=leader,
                  name=name or f"ring-lattice-{n}-{k}")


def complete(n: int, *, w=1.0, b=None, delay=1.0, dof: int = 1, leader: Leader | None = None,
             name: str | None = None, rng=None) -> Network:
    """Every agent receives from every other agent."""
    i, j = np.nonzero(~np.eye(n, dtype=bool))
    return _build(n, i + 1, j + 1, w, b, delay, rng, dof=dof, leader=leader, name=name or f"complete-{n}")


def path(n: int, *, undirected: bool = False, w=1.0, b=None, delay=1.0, dof: int = 1,
         leader: Leader | None = None, name: str | None = None, rng=None) -> Network:
    """Chain 1 -> 2 -> ... -> n (agent i + 1 receives from agent i); both ways when ``undirected``
    (then each pair's two links share one weight and one delay)."""
    frm = np.arange(1, n)
    to = frm + 1
    if not undirected:
        return _build(n, to, frm, w, b, delay, rng, dof=dof, leader=leader, name=name or f"path-{n}")
    return _symmetric(n, to, frm, w, b, delay, rng, dof=dof, leader=leader, name=name or f"path-{n}")


def star(n: int, *, w=1.0, b=None, delay=1.0, dof: int = 1, leader: Leader | None = None,
         name: str | None = None, rng=None) -> Network:
    """Undirected star: agent 1 and each agent 2..n exchange information both ways."""
    leaves = np.arange(2, n + 1)
    return _symmetric(n, leaves, np.ones(n - 1, dtype=np.int64), w, b, delay, rng, dof=dof, leader=leader,
                      name=name or f"star-{n}")


def _symmetric(n, to, frm, w, b, delay, rng, *, dof, leader, name) -> Network:
    """Both directions of each pair (to, frm), with one drawn weight and delay per pair."""
    rng = _rng(rng)
    e = len(to)
    w_arr = _draw(w, e, rng)
    b_arr = w_arr.copy() if b is None else _draw(b, e, rng)
    d_arr = _draw(delay, e, rng)
    return Network.from_arrays(n, np.concatenate([to, frm]), np.concatenate([frm, to]), np.tile(w_arr, 2),
                               np.tile(b_arr, 2), np.tile(d_arr, 2), dof=dof, leader=leader, name=name)


# ------------------------------------------------------------------------------------ random
def random_digraph(n: int, *, degree: int = 3, w=(0.5, 2.0), b=(0.5, 2.0), delay=(0.1, 2.0),
                   delay_step: float | None = None, backbone: bool = True, dof: int = 1,
                   leader: Leader | None = None, name: str | None = None, rng=None) -> Network:
    """Each agent receives from ``degree`` random other agents (repeats dropped, so a few get
    fewer); with ``backbone`` also from its ring predecessor, so the graph is strongly connected
    (a spanning tree, every agent a root). ``delay_step`` puts the delays on a grid (whole
    multiples of it). Vectorised: a million agents take about a second."""
    rng = _rng(rng)
    if not 0 <= degree < n:
        raise ValueError(f"degree must be in 0..n-1, got {degree} for n = {n}")
    to = np.repeat(np.arange(n, dtype=np.int64), degree)
    frm = (to + rng.integers(1, n, size=to.size)) % n if n > 1 else to      # never the receiver
    if backbone:
        ring_to = np.arange(n, dtype=np.int64)
        to, frm = np.concatenate([ring_to, to]), np.concatenate([(ring_to - 1) % n, frm])
    keys = _sorted_unique(to * n + frm)
    return _build(n, keys // n + 1, keys % n + 1, w, b, delay, rng, dof=dof, leader=leader,
                  name=name or f"random-{n}", delay_step=delay_step)


def erdos_renyi(n: int, p: float, *, w=(0.5, 2.0), b=(0.5, 2.0), delay=(0.1, 2.0),
                delay_step: float | None = None, spanning_tree: bool = True, dof: int = 1,
                leader: Leader | None = None, name: str | None = None, rng=None) -> Network:
    """Directed Erdős–Rényi graph G(n, p) (each ordered pair a link with probability p); with
    ``spanning_tree`` a random arborescence is added (in a random order, each agent receives from
    one agent before it), so the first agent of that order reaches everyone."""
    rng = _rng(rng)
    if not 0.0 <= p <= 1.0:
        raise ValueError(f"p must be in [0, 1], got {p}")
    links = rng.random((n, n)) < p
    np.fill_diagonal(links, False)
    if spanning_tree and n > 1:
        order = rng.permutation(n)
        parents = order[(rng.random(n - 1) * np.arange(1, n)).astype(int)]
        links[order[1:], parents] = True
    to, frm = np.nonzero(links)
    return _build(n, to + 1, frm + 1, w, b, delay, rng, dof=dof, leader=leader,
                  name=name or f"erdos-renyi-{n}", delay_step=delay_step)


def scale_free(n: int, m: int = 2, *, w=(0.5, 2.0), b=(0.5, 2.0), delay=(0.1, 2.0),
               delay_step: float | None = None, dof: int = 1, leader: Leader | None = None,
               name: str | None = None, rng=None) -> Network:
    """Preferential attachment (Barabási–Albert, directed): agents 1..m+1 form a directed ring;
    each later agent receives from m distinct earlier agents drawn with probability proportional
    to 1 + their out-degree so far. The core reaches everyone: a spanning tree with the core as roots."""
    rng = _rng(rng)
    if not 1 <= m < n:
        raise ValueError(f"scale_free needs 1 <= m < n, got m = {m}, n = {n}")
    core = m + 1
    to = list(range(core))
    frm = [(i - 1) % core for i in range(core)]
    out_degree = np.zeros(n)
    out_degree[:core] = 1.0
    for i in range(core, n):
        weights = 1.0 + out_degree[:i]
        chosen = rng.choice(i, size=m, replace=False, p=weights / weights.sum())
        to.extend([i] * m)
        frm.extend(chosen.tolist())
        out_degree[chosen] += 1.0
    return _build(n, np.array(to) + 1, np.array(frm) + 1, w, b, delay, rng, dof=dof, leader=leader,
                  name=name or f"scale-free-{n}-{m}", delay_step=delay_step)


def rooted_digraph(seed: int, n: int = 6, roots: int = 3, *, dof: int = 2) -> Network:
    """Small random digraph with exact decimal data, for the exact (sympy) paths.

    The root group {1..roots} is strongly connected (a cycle plus chords); every other agent
    receives from an earlier agent, and none feeds back into the roots. Weights have two
    decimals and the delays are distinct multiples of 0.07, so the rationals stay small.
    """
    rng = np.random.default_rng(seed)
    links = {(i % roots + 1, (i - 1) % roots + 1) for i in range(1, roots + 1)}
    for i in range(1, roots + 1):
        for j in range(1, roots + 1):
            if i != j and rng.random() < 0.4:
                links.add((i, j))
    for i in range(roots + 1, n + 1):
        links.add((i, int(rng.integers(1, i))))
        for j in range(1, n + 1):
            if j != i and rng.random() < 0.25 and not (j > roots and j > i):
                links.add((i, j))
    links = sorted(links)
    delays = rng.permutation(np.arange(1, len(links) + 1)) * 0.07
    edges = [(i, j, round(float(rng.uniform(0.5, 2.0)), 2), round(float(rng.uniform(0.5, 2.0)), 2),
              round(float(t), 2)) for (i, j), t in zip(links, delays)]
    return Network.from_edges(n, edges, dof=dof, name=f"rooted-{seed}")


# ---------------------------------------------------------------------------- closed forms
def circulant_roots(n: int, offset_weights, T: float, *, ground: float = 0.0,
                    branches=range(-4, 4)) -> np.ndarray:
    """Characteristic roots of a circulant network with one delay T (module docstring).

    Parameters
    ----------
    n : int
    offset_weights : sequence of float
        w_k for k = 1, 2, ...: agent i receives from agent i - k with weight w_k.
    T : float
        The common delay (s), > 0.
    ground : float
        x_i0 added to every diagonal entry (each agent grounded by a leader with this weight).
    branches : iterable of int
        Lambert-W branches l.

    Returns
    -------
    (len(branches) * n,) complex array: p = W_l(T mu_j e^{T d}) / T - d, d = sum_k w_k + ground.
    """
    wk = np.asarray(offset_weights, dtype=float)
    d = float(wk.sum()) + ground
    zeta = np.exp(2j * np.pi * np.arange(n) / n)
    mu = (wk[None, :] * zeta[:, None] ** np.arange(1, wk.size + 1)[None, :]).sum(axis=1)
    z = T * mu * np.exp(T * d)
    return np.concatenate([lambertw(z, l) / T - d for l in branches])


def ring_roots(n: int, w: float, T: float, *, ground: float = 0.0, branches=range(-4, 4)) -> np.ndarray:
    """Characteristic roots of the uniform directed :func:`ring` (weight w, delay T), sorted by
    real part descending: (p + w + g) e^{Tp} = w zeta_j (see :func:`circulant_roots`)."""
    roots = circulant_roots(n, [w], T, ground=ground, branches=branches)
    return roots[np.lexsort((-roots.imag, -roots.real))]
