"""G(jw) of eq. (15) with the exact delays, Theorem 1's limit read off the frequency axis, and a
Padé cross-check of the characteristic roots.

M(p) = p I + D_x - X_T(p) (x = w: eq. 15; x = b: eq. 4; leader-grounded: + diag(x_i0), eq. 25) is
evaluated on a stack of frequencies at once, (N, n, n), and inverted in one batched call. Near
p = 0 the product p G(p) is analytic (the zero root is simple), so its value at p = 0 is obtained
by polynomial (Richardson/Neville) extrapolation from a few points p = jw on the imaginary axis,
with the last correction as an error estimate.
"""
from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from .graph import consensus_gamma, sigma as graph_sigma, spanning_tree, vbar as graph_vbar
from .network import Network

__all__ = [
    "ExtrapolationFailed",
    "LimitSweep",
    "PadeCrossCheck",
    "VbarFromFrequency",
    "frequency_response",
    "limit_sweep",
    "pade_crosscheck",
    "vbar_from_frequency",
]

#: Default sweep: 1e-4 .. 1e2 rad/s, 20 points a decade.
DEFAULT_OMEGA = np.logspace(-4.0, 2.0, 121)


class ExtrapolationFailed(ArithmeticError):
    """The Neville extrapolation to p = 0 did not reach its tolerance (error estimate given)."""

    def __init__(self, estimate: float, tolerance: float, omega0: float):
        super().__init__(f"extrapolation of p G(p) to p = 0 stalled at error estimate {estimate:.3g} "
                         f"> tolerance {tolerance:.3g} (smallest node w = {omega0:.3g} rad/s)")
        self.estimate, self.tolerance, self.omega0 = estimate, tolerance, omega0


def _check_which(which: str) -> None:
    if which not in ("w", "b"):
        raise ValueError(f"which must be 'w' or 'b', got {which!r}")


def _grounding(network: Network, which: str, leader: bool) -> np.ndarray:
    if not leader:
        return np.zeros(network.n)
    if network.leader is None:
        raise ValueError("leader=True needs a network with a leader (vertex 0)")
    w0, b0, _ = network.leader.dense(network.n)
    return w0 if which == "w" else b0


def _matrix_stack(network: Network, which: str, leader: bool, s: np.ndarray) -> np.ndarray:
    """(N, n, n) stack of M(s_k) = s_k I + D_x (+ diag x_i0) - [x_ij e^{-T_ij s_k}]."""
    n = network.n
    x = network.weights(which)
    d = network.in_degree_weights(which) + _grounding(network, which, leader)
    stack = np.zeros((s.size, n, n), dtype=complex)
    stack[:, network.to, network.frm] = -x[None, :] * np.exp(-np.outer(s, network.delay))
    idx = np.arange(n)
    stack[:, idx, idx] += s[:, None] + d[None, :]
    return stack


def _inverse_stack(network: Network, which: str, leader: bool, s: np.ndarray) -> np.ndarray:
    try:
        return np.linalg.inv(_matrix_stack(network, which, leader, s))
    except np.linalg.LinAlgError as exc:  # only at a characteristic root, e.g. p = 0 without leader
        raise np.linalg.LinAlgError(f"M(p) is singular on the requested frequencies: {exc}") from exc


def _omega(omega) -> np.ndarray:
    w = DEFAULT_OMEGA if omega is None else np.asarray(omega, dtype=float).reshape(-1)
    if w.size == 0 or not np.all(np.isfinite(w)) or np.any(w <= 0):
        raise ValueError("omega must be a nonempty array of finite frequencies > 0 (rad/s)")
    return np.sort(w)


def frequency_response(network: Network, *, which: str = "w", leader: bool = False,
                       omega=None) -> control.FRD:
    """G(jw) = M(jw)^{-1} of eq. (15) with the exact delays, as a python-control FRD.

    Parameters
    ----------
    network : Network
    which : {"w", "b"}
        W (eq. 15) or B (observer, eq. 4).
    leader : bool
        Leader-grounded matrix (eq. 25).
    omega : (N,) array, optional
        Frequencies in rad/s, > 0; default :data:`DEFAULT_OMEGA`.

    Returns
    -------
    control.FRD
        n outputs x n inputs; ``frdata[i, j, k]`` = G_ij(j omega_k).
    """
    _check_which(which)
    w = _omega(omega)
    G = _inverse_stack(network, which, leader, 1j * w)
    return control.FRD(np.transpose(G, (1, 2, 0)), w, name=f"G_{which}" + ("_grounded" if leader else ""))


def _neville_at_zero(nodes: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, float]:
    """Value at 0 of the polynomial through (nodes_k, values_k), and |last correction|."""
    table = [v.copy() for v in values]
    k = len(nodes)
    prev = table[0]
    for level in range(1, k):
        for i in range(k - level):
            j = i + level
            table[i] = (nodes[i] * table[i + 1] - nodes[j] * table[i]) / (nodes[i] - nodes[j])
        if level == k - 2:
            prev = table[0].copy()
    return table[0], float(np.max(np.abs(table[0] - prev)))


def _radius_scale(network: Network, which: str, leader: bool) -> float:
    """A frequency below which p G(p) is close to its Taylor polynomial: the smallest nonzero
    |eigenvalue| of M(0), shrunk by the delay compensation 1 + max_i sum_j x_ij T_ij."""
    M0 = _matrix_stack(network, which, leader, np.zeros(1))[0].real
    ev = np.abs(np.linalg.eigvals(M0))
    scale = max(float(np.max(ev)), 1e-300)
    nonzero = ev[ev > 1e-9 * scale]
    lam = float(np.min(nonzero)) if nonzero.size else scale
    comp = 1.0 + float(np.max(np.bincount(network.to, weights=network.weights(which) * network.delay,
                                          minlength=network.n))) if network.num_edges else 1.0
    return lam / comp


def _extrapolate(fun, network: Network, which: str, leader: bool, *, nodes: int, rtol: float):
    """lim_{p->0} fun(p) by Neville on p_k = j w0 2^{-k}, halving w0 until the estimate is small."""
    w0 = 0.25 * _radius_scale(network, which, leader)
    for _ in range(12):
        w = w0 * 2.0 ** -np.arange(nodes)
        p = 1j * w
        vals = fun(p)
        value, est = _neville_at_zero(p, vals)
        tol = rtol * max(1.0, float(np.max(np.abs(value))))
        if est <= tol:
            return value, est, w
        w0 *= 0.5
    raise ExtrapolationFailed(est, tol, float(w[-1]))


@dataclass(frozen=True)
class LimitSweep:
    """||jw G(jw) - sigma 1 gamma^T|| along the frequency axis, and its extrapolation to w = 0.

    Attributes
    ----------
    network : Network
    which : {"w", "b"}
    leader : bool
        Grounded: the reference limit is 0 (no zero root, Corollary 1).
    omega : (N,) array
        rad/s.
    error : (N,) array
        Frobenius norm ||jw G(jw) - sigma 1 gamma^T||.
    slope : float
        Least-squares slope of log error against log w over ``slope_omega`` (1 expected: p G(p)
        is analytic at 0, so the error is O(w)).
    slope_omega : (2,) array
        The frequency range of that fit: the lowest decade of the grid.
    error_smallest : float
        The error at the smallest w.
    limit_extrapolated : (n, n) complex array
        Neville extrapolation of p G(p) to p = 0 from ``extrapolation_omega``.
    extrapolation_estimate : float
        |last Neville correction|.
    extrapolation_omega : (K,) array
        The nodes w (p = j w) used.
    error_extrapolated : float
        max |limit_extrapolated - sigma 1 gamma^T|.
    sigma : float or None
        analysis.graph.sigma for this Laplacian (None with leader).
    gamma : (n,) array or None
        analysis.graph.consensus_gamma (None with leader).
    reference : (n, n) array
        sigma 1 gamma^T, or 0 with leader.
    """

    network: Network
    which: str
    leader: bool
    omega: np.ndarray
    error: np.ndarray
    slope: float
    slope_omega: np.ndarray
    error_smallest: float
    limit_extrapolated: np.ndarray
    extrapolation_estimate: float
    extrapolation_omega: np.ndarray
    error_extrapolated: float
    sigma: float | None
    gamma: np.ndarray | None
    reference: np.ndarray


def _reference_limit(network: Network, which: str, leader: bool):
    if leader:
        return None, None, np.zeros((network.n, network.n))
    tree = spanning_tree(network)
    if not tree.holds:
        raise ValueError("lim p G(p) is not sigma 1 gamma^T without a spanning tree: " + tree.explanation())
    gamma = consensus_gamma(network, which, tree)
    sig = graph_sigma(network, gamma, which)
    return sig, gamma, sig * np.outer(np.ones(network.n), gamma)


def limit_sweep(network: Network, *, which: str = "w", leader: bool = False, omega=None,
                nodes: int = 6, rtol: float = 1e-12) -> LimitSweep:
    """Theorem 1's lim p G(p) = sigma 1 gamma^T seen on the frequency axis.

    Parameters
    ----------
    network : Network
    which : {"w", "b"}
    leader : bool
        Grounded matrix; the limit is then 0.
    omega : (N,) array, optional
        Sweep frequencies (rad/s), default :data:`DEFAULT_OMEGA`.
    nodes : int
        Number of Neville nodes for the extrapolation.
    rtol : float
        Target of the extrapolation's error estimate, relative to max |limit| (at least 1).
    """
    _check_which(which)
    w = _omega(omega)
    sig, gamma, ref = _reference_limit(network, which, leader)
    s = 1j * w
    pG = s[:, None, None] * _inverse_stack(network, which, leader, s)
    err = np.linalg.norm(pG - ref[None], axis=(1, 2))
    low = w <= w[0] * 10.0
    if np.count_nonzero(low) < 3:
        low = np.zeros(w.size, dtype=bool)
        low[: min(3, w.size)] = True
    fit = low & (err > 0)
    slope = float(np.polyfit(np.log(w[fit]), np.log(err[fit]), 1)[0]) if np.count_nonzero(fit) >= 2 else float("nan")
    value, est, wx = _extrapolate(lambda p: p[:, None, None] * _inverse_stack(network, which, leader, p),
                                  network, which, leader, nodes=nodes, rtol=rtol)
    return LimitSweep(network=network, which=which, leader=leader, omega=w, error=err, slope=slope,
                      slope_omega=np.array([w[low][0], w[low][-1]]), error_smallest=float(err[0]),
                      limit_extrapolated=value, extrapolation_estimate=est, extrapolation_omega=wx,
                      error_extrapolated=float(np.max(np.abs(value - ref))), sigma=sig, gamma=gamma,
                      reference=ref)


@dataclass(frozen=True)
class VbarFromFrequency:
    """v̄ recovered from the observer's frequency response by the final value theorem.

    lim_{t->oo} v(t) = lim_{w->0} jw V(jw), V(p) = G_b(p) v(0) (eq. 4, zero history); with the
    leader (eq. 21) V(p) = G_g(p) [v(0) + diag(b_i0) 1 q̇_L^T e^{-T_i0 p} / p].

    Attributes
    ----------
    network : Network
    leader : bool
    qdot0 : (n, m) array
    final_velocity : (n, m) array
        The extrapolated lim jw V(jw) (imaginary part dropped; it is below the estimate).
    vbar : (m,) array
        Mean over agents of ``final_velocity``.
    spread : float
        max over agents of |final_velocity_i - vbar| (consensus: ~ the estimate).
    reference : (m,) array
        Eq. (5) from analysis.graph.vbar (gamma of L_b), or q̇_L with leader.
    difference : float
        max |final_velocity - reference|.
    extrapolation_estimate : float
    extrapolation_omega : (K,) array
    tolerance : float
        The agreement required, 1e-8 (1 + max |reference|).
    agrees : bool
    """

    network: Network
    leader: bool
    qdot0: np.ndarray
    final_velocity: np.ndarray
    vbar: np.ndarray
    spread: float
    reference: np.ndarray
    difference: float
    extrapolation_estimate: float
    extrapolation_omega: np.ndarray
    tolerance: float
    agrees: bool


def vbar_from_frequency(network: Network, qdot0, *, leader: bool = False, nodes: int = 6,
                        rtol: float = 1e-12) -> VbarFromFrequency:
    """v̄ = lim jw G_b(jw) v(0), extrapolated to w = 0 and compared with eq. (5).

    Parameters
    ----------
    network : Network
    qdot0 : (n, m) array
        v(0) = q̇(0).
    leader : bool
        Leader-grounded observer of eq. (21); the reference is then q̇_L (Corollary 1).
    nodes, rtol : see :func:`limit_sweep`.
    """
    q = np.asarray(qdot0, dtype=float)
    q = q.reshape(-1, 1) if q.ndim == 1 else q
    if q.shape[0] != network.n or not np.all(np.isfinite(q)):
        raise ValueError(f"qdot0 must be a finite ({network.n}, m) array, got shape {q.shape}")
    if leader:
        if network.leader is None:
            raise ValueError("leader=True needs a network with a leader (vertex 0)")
        _, b0, t0 = network.leader.dense(network.n)
        qL = np.asarray(network.leader.velocity, dtype=float)

        def pV(p):
            G = _inverse_stack(network, "b", True, p)
            drive = b0[None, :] * np.exp(-np.outer(p, t0))  # p * b_i0 e^{-T_i0 p} / p
            return p[:, None, None] * (G @ q) + (G @ drive[:, :, None]) * qL[None, None, :]

        reference = qL
    else:
        tree = spanning_tree(network)
        if not tree.holds:
            raise ValueError("no consensus velocity without a spanning tree: " + tree.explanation())
        reference = np.asarray(graph_vbar(network, consensus_gamma(network, "b", tree), q)).reshape(-1)

        def pV(p):
            return p[:, None, None] * (_inverse_stack(network, "b", False, p) @ q)

    value, est, wx = _extrapolate(pV, network, "b", leader, nodes=nodes, rtol=rtol)
    final = value.real
    vbar = final.mean(axis=0)
    tol = 1e-8 * (1.0 + float(np.max(np.abs(reference))))
    diff = float(np.max(np.abs(value - reference[None, :])))
    return VbarFromFrequency(network=network, leader=leader, qdot0=q, final_velocity=final, vbar=vbar,
                             spread=float(np.max(np.abs(final - vbar[None, :]))), reference=reference,
                             difference=diff, extrapolation_estimate=est, extrapolation_omega=wx,
                             tolerance=tol, agrees=diff <= tol)


@dataclass(frozen=True)
class PadeCrossCheck:
    """Characteristic roots of a Padé-rational model of eq. (15) against reference roots.

    Each link's e^{-T_ij p} is replaced by ``control.pade(T_ij, order)``; the plant
    x' = -(D_x + diag x_i0) x + u, with u_i = sum_j x_ij Pade_ij(x_j), is closed with
    ``control.feedback`` (positive feedback) and its poles taken with ``control.poles``.

    Attributes
    ----------
    network : Network
    which : {"w", "b"}
    leader : bool
    orders : (K,) int array
    reference_roots : (R,) complex array
    errors : (K,) array
        For each order, max over reference roots of the distance to the nearest nonzero pole.
    distances : (K, R) array
        The per-root distances.
    poles : tuple of K complex arrays
        All poles of each rational model.
    num_states : (K,) int array
    max_real_nonzero : (K,) array
        Rightmost real part among poles with |pole| > ``zero_tol`` (< 0: no spurious unstable pole).
    zero_tol : float
        Poles with |pole| below this count as the zero root (excluded from matching).
    best_order : int
        The first order whose error is within ``flat_factor`` of the smallest error: where it
        stops improving (it flattens, or grows again as Padé becomes ill-conditioned).
    flat_factor : float
    """

    network: Network
    which: str
    leader: bool
    orders: np.ndarray
    reference_roots: np.ndarray
    errors: np.ndarray
    distances: np.ndarray
    poles: tuple
    num_states: np.ndarray
    max_real_nonzero: np.ndarray
    zero_tol: float
    best_order: int
    flat_factor: float


def _static(gain: np.ndarray) -> control.StateSpace:
    rows, cols = gain.shape
    return control.ss(np.zeros((0, 0)), np.zeros((0, cols)), np.zeros((rows, 0)), gain)


def _pade_model(network: Network, which: str, leader: bool, order: int) -> control.StateSpace:
    n, e = network.n, network.num_edges
    d = network.in_degree_weights(which) + _grounding(network, which, leader)
    plant = control.ss(-np.diag(d), np.eye(n), np.eye(n), np.zeros((n, n)))
    if e == 0:
        return plant
    links = []
    for t in network.delay.tolist():
        num, den = control.pade(t, order)
        links.append(control.ss(control.tf(num, den)))
    delays = control.append(*links)
    select = np.zeros((e, n))
    select[np.arange(e), network.frm] = 1.0  # link k reads x_frm
    weigh = np.zeros((n, e))
    weigh[network.to, np.arange(e)] = network.weights(which)  # and feeds x_ij into agent to
    loop = control.series(_static(select), delays, _static(weigh))
    return control.feedback(plant, loop, sign=1)


def pade_crosscheck(network: Network, *, reference_roots, which: str = "w", leader: bool = False,
                    orders=(1, 2, 3, 4, 5, 6, 8, 10), flat_factor: float = 2.0) -> PadeCrossCheck:
    """Compare the poles of Padé-rational models of eq. (15) with given characteristic roots.

    Parameters
    ----------
    network : Network
    reference_roots : (R,) complex array
        Nonzero roots of det M(p) to match (e.g. the Lambert-W roots of a ring, or
        analysis.spectrum's), ideally the rightmost ones.
    which : {"w", "b"}
    leader : bool
        Leader-grounded plant (eq. 25).
    orders : sequence of int
        Padé orders (numerator = denominator degree).
    flat_factor : float
        See :attr:`PadeCrossCheck.best_order`.
    """
    _check_which(which)
    ref = np.asarray(reference_roots, dtype=complex).reshape(-1)
    if ref.size == 0:
        raise ValueError("reference_roots must list at least one root")
    orders = np.asarray(orders, dtype=int).reshape(-1)
    if orders.size == 0 or np.any(orders < 1):
        raise ValueError("orders must be positive integers")
    scale = max(1.0, float(np.max(network.in_degree_weights(which) + _grounding(network, which, leader))))
    zero_tol = 1e-7 * scale
    poles, dist, nstates, rightmost = [], [], [], []
    for order in orders.tolist():
        sys = _pade_model(network, which, leader, order)
        pl = np.asarray(control.poles(sys), dtype=complex)
        nonzero = pl[np.abs(pl) > zero_tol]
        poles.append(pl)
        nstates.append(sys.nstates)
        rightmost.append(float(np.max(nonzero.real)) if nonzero.size else float("-inf"))
        dist.append(np.min(np.abs(ref[:, None] - nonzero[None, :]), axis=1) if nonzero.size
                    else np.full(ref.size, np.inf))
    dist = np.array(dist)
    errors = dist.max(axis=1)
    best = int(orders[np.flatnonzero(errors <= flat_factor * errors.min())[0]])
    return PadeCrossCheck(network=network, which=which, leader=leader, orders=orders, reference_roots=ref,
                          errors=errors, distances=dist, poles=tuple(poles), num_states=np.array(nstates),
                          max_real_nonzero=np.array(rightmost), zero_tol=zero_tol, best_order=best,
                          flat_factor=flat_factor)
