"""G(jw) of eq. (15) with the exact delays, Theorem 1's limit read off the frequency axis, and a
Padé cross-check of the characteristic roots.

M(p) = p I + D_x - X_T(p) (x = w: eq. 15; x = b: eq. 4; leader-grounded: + diag(x_i0), eq. 25) is
evaluated on a stack of frequencies at once, (N, n, n), and inverted in one batched call. Near
p = 0 the product p G(p) is analytic (the zero root is simple), so its value at p = 0 is obtained
by polynomial (Richardson/Neville) extrapolation from a few points p = jw on the imaginary axis,
with the last correction as an error estimate; where slow roots near 0 leave that short of the
claims' tolerance, by the mean of p G(p) on a circle round 0 that a count found free of roots
(Cauchy's integral formula).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from delaycons.errors import ShippableError

from .graph import vbar as graph_vbar
from .network import Network
from .spectrum.threads import single_blas_thread
from .system import DelaySystem, as_system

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


class ExtrapolationFailed(ShippableError, ArithmeticError):
    """The Neville extrapolation to p = 0 cannot meet the required tolerance (best estimate given)."""

    def __init__(self, estimate: float, tolerance: float, omega0: float, *, floor: float | None = None):
        if floor is None:
            message = (f"extrapolation of p G(p) to p = 0 reaches error estimate {estimate:.3g} at best, "
                       f"> tolerance {tolerance:.3g} (smallest node w = {omega0:.3g} rad/s; a root of "
                       "det M this near 0 is below the frequency axis' rounding floor)")
        else:
            message = (f"extrapolation of p G(p) to p = 0 is not trusted: no circle |p| = r down to the rounding "
                       f"floor r = {floor:.3g} rad/s is free of nonzero roots of det M, so one lies nearer 0 "
                       f"than the frequency axis resolves (the estimate {estimate:.3g} from w = {omega0:.3g} rad/s "
                       "says nothing about the limit)")
        super().__init__(message)
        self.estimate, self.tolerance, self.omega0, self.floor = estimate, tolerance, omega0, floor


def _inverse_stack(system: DelaySystem, s: np.ndarray) -> np.ndarray:
    try:
        return np.linalg.inv(system.matrix_stack(s))
    except np.linalg.LinAlgError as exc:  # only at a characteristic root, e.g. p = 0 without leader
        raise np.linalg.LinAlgError(f"M(p) is singular on the requested frequencies: {exc}") from exc


def _omega(omega) -> np.ndarray:
    w = DEFAULT_OMEGA if omega is None else np.asarray(omega, dtype=float).reshape(-1)
    if w.size == 0 or not np.all(np.isfinite(w)) or np.any(w <= 0):
        raise ValueError("omega must be a nonempty array of finite frequencies > 0 (rad/s)")
    return np.sort(w)


def frequency_response(system, *, which: str | None = None, leader: bool | None = None,
                       omega=None) -> control.FRD:
    """G(jw) = M(jw)^{-1} of eq. (15) with the exact delays, as a python-control FRD.

    Parameters
    ----------
    system : DelaySystem or Network
    which : {"w", "b"}, optional
        For a Network: W (eq. 15, default) or B (observer, eq. 4).
    leader : bool, optional
        For a Network: leader-grounded matrix (eq. 25).
    omega : (N,) array, optional
        Frequencies in rad/s, > 0; default :data:`DEFAULT_OMEGA`.

    Returns
    -------
    control.FRD
        n outputs x n inputs; ``frdata[i, j, k]`` = G_ij(j omega_k).
    """
    import control                                  # heavy (scipy.signal, pyplot): only where it is used
    system = as_system(system, which, leader)
    w = _omega(omega)
    G = _inverse_stack(system, 1j * w)
    name = f"G_{system.which}" + ("_grounded" if system.leader else "") if system.is_network else "G"
    return control.FRD(np.transpose(G, (1, 2, 0)), w, name=name)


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


#: Up to this many states the analytic radius of p G(p) is certified by a contour count.
RADIUS_CHECK_LIMIT = 400


def _radius_scale(system: DelaySystem) -> tuple[float, bool | None]:
    """A radius within which p G(p) is analytic, so that its polynomial extrapolation from
    p = j w, w below it, converges to the value at 0, and whether a count certified it.

    p G(p) = p adj M(p) / det M(p) has poles at the nonzero roots of det M, so the radius is the
    distance to the nearest one. The first guess is the smallest nonzero |eigenvalue| of M(0),
    shrunk by the delay compensation 1 + max_i sum_j |x_ij| T_ij; slow roots (weak links on long
    delays) can lie much nearer, and then the extrapolation converges to a wrong value with a
    small error estimate. So the guess is checked by the argument principle on the circle
    |p| = radius (:func:`~.spectrum.contour.disc_moments`): it must hold only the zero root
    (simple without a leader, absent with one), else the radius is quartered, down to the
    rounding floor (:func:`_rounding_floor`). Returns ``(radius, certified)``: ``certified`` is
    None above RADIUS_CHECK_LIMIT states (no count), False when no circle down to the floor held
    the zero root alone (a nonzero root nearer 0 than the floor: the returned radius is then the
    last one tried, and an extrapolation inside it converges to a wrong value).
    """
    M0 = system.matrix(0.0).real
    ev = np.abs(np.linalg.eigvals(M0))
    scale = max(float(np.max(ev)), 1e-300)
    nonzero = ev[ev > 1e-9 * scale]
    lam = float(np.min(nonzero)) if nonzero.size else scale
    comp = 1.0 + (float(np.max(np.bincount(system.rows, weights=np.abs(system.values) * system.delays,
                                            minlength=system.size))) if system.num_entries else 0.0)
    radius = lam / comp
    if system.size > RADIUS_CHECK_LIMIT:
        return radius, None
    from .spectrum.contour import ArgumentCountError, disc_moments
    expected = 0 if system.leader else 1
    floor = _rounding_floor(system, 1.0)
    while True:                         # the first guess is counted even when it starts below the floor
        try:
            if disc_moments(system, 0j, radius).count == expected:
                return radius, True
        except ArgumentCountError:
            pass                        # the circle passes through a root: a smaller one
        if radius <= floor:
            return radius, False
        radius *= 0.25


def _rounding_floor(system: DelaySystem, require: float) -> float:
    """The smallest frequency at which p G(p) is still computed to ``require`` (relative): the
    inverse of M(jw) carries a relative rounding error of ~ eps ||M(0)|| / w near the zero root,
    so w must stay above 10 eps ||M(0)|| / require."""
    scale = float(np.max(np.abs(system.diagonal) + system.gershgorin_radii(0.0)))
    return 10.0 * np.finfo(float).eps * max(scale, np.finfo(float).tiny) / require


def _extrapolate(fun, system: DelaySystem, *, nodes: int, rtol: float, require: float):
    """lim_{p->0} fun(p) by Neville on p_k = j w0 2^{-k}, halving w0 while the estimate improves.

    Halving w0 shrinks the truncation error (the polynomial fits p G(p) better near 0) but
    grows the rounding error (M(jw) is nearly singular there, cond ~ 1/w): the estimate falls to
    a floor, ~1e-12 relative on ordinary graphs, and rises again. So the halving stops at
    ``rtol``, or once the estimate has grown past twice a best that meets ``require`` (the
    tolerance of the claim the limit serves), and the best estimate is returned with its error;
    a slow root near 0 (a small analytic radius) keeps the halving going, but never below the
    rounding floor (:func:`_rounding_floor`), where M(jw) is singular to working precision and
    the corrections look small around a wrong value. ExtrapolationFailed when no estimate meets
    ``require`` (a slow root nearer 0 than the floor: the frequency axis cannot resolve the
    limit to the claim's tolerance), both relative to max(1, max |limit|), and whatever the
    estimate when :func:`_radius_scale` found no circle free of nonzero roots down to the floor
    (its nodes then lie beyond a pole, and a small estimate there is no statement about 0).

    Where the best estimate misses ``require`` inside a certified radius, the limit is instead
    the mean of ``fun`` on the circle of half that radius (:func:`_circle_mean`), if that meets
    it. Returns (limit, estimate, nodes w or the circle's radius, "neville" or "circle").
    """
    radius, certified = _radius_scale(system)
    w0 = 0.25 * radius
    floor = _rounding_floor(system, require)
    if system.leader and radius > floor and certified:
        # grounded, with no root of det M within the floor (the radius is certified by a count
        # up to RADIUS_CHECK_LIMIT states): M(jw) is no worse conditioned below the floor than
        # at it (its rounding is ~ eps ||M(0)|| / radius, not eps ||M(0)|| / w), so the halving
        # is stopped by the estimate alone
        floor = 0.0
    best = None
    for _ in range(60):
        w = w0 * 2.0 ** -np.arange(nodes)
        if best is not None and w[-1] < floor:
            break                       # below it rounding, not the extrapolation, sets the error
        p = 1j * w
        value, est = _neville_at_zero(p, fun(p))
        size = max(1.0, float(np.max(np.abs(value))))
        if best is None or est < best[1]:
            best = (value, est, w, size)
        if est <= rtol * size:
            break
        if est > 2.0 * best[1] and best[1] <= require * best[3]:
            break                       # rounding dominates: smaller w only makes it worse
        w0 *= 0.5
    value, est, w, size = best
    if certified is False:
        # p G(p) has a pole inside every circle tried: the nodes see a function that is smooth
        # there, and Neville's small corrections surround its value, not the limit at 0
        raise ExtrapolationFailed(est, require * size, float(w[-1]), floor=_rounding_floor(system, 1.0))
    if est > require * size and certified:
        circle = _circle_mean(fun, 0.5 * radius)
        if circle[1] <= require * max(1.0, float(np.max(np.abs(circle[0])))):
            return (*circle, "circle")
    if est > require * size:
        raise ExtrapolationFailed(est, require * size, float(w[-1]))
    return value, est, w, "neville"


#: Points of the circle whose mean gives the limit where Neville's extrapolation falls short.
CIRCLE_POINTS = 64


def _circle_mean(fun, rho: float):
    """(fun(0), error estimate, [rho]) by Cauchy's integral formula: the mean of fun on the circle
    |p| = rho, for fun analytic on the disc of twice that radius (p G(p) inside a circle that a
    count found free of nonzero roots, :func:`_radius_scale`).

    The trapezoidal rule on CIRCLE_POINTS points errs by ~2^-CIRCLE_POINTS of fun's size on the
    disc; its rounding is that of M(p) at |p| = rho, ~ eps ||M(0)|| / rho, where the nodes of the
    extrapolation on the axis, which must come much nearer 0 than the roots, had it times the
    growth of Neville's corrections (a 9-agent tree, weights of 0.017-53 on 1-73 ms links: 1.3e-8
    at best there). The estimate is the difference from the rule on every other point (its
    error is ~ the square root of the whole rule's)."""
    p = rho * np.exp(2j * np.pi * (np.arange(CIRCLE_POINTS) + 0.5) / CIRCLE_POINTS)
    values = fun(p)
    whole, half = values.mean(axis=0), values[::2].mean(axis=0)
    return whole, float(np.max(np.abs(whole - half))), np.array([rho])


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
        Neville extrapolation of p G(p) to p = 0 from ``extrapolation_omega`` (or the circle's mean).
    extrapolation_estimate : float
        |last Neville correction| (for the circle: the difference from its rule on half the points).
    extrapolation_omega : (K,) array
        The nodes w (p = j w) used, or the circle's radius.
    error_extrapolated : float
        max |limit_extrapolated - sigma 1 gamma^T|.
    sigma : float or None
        analysis.graph.sigma for this Laplacian (None with leader).
    gamma : (n,) array or None
        analysis.graph.consensus_gamma (None with leader).
    reference : (n, n) array
        sigma 1 gamma^T, or 0 with leader.
    extrapolation_method : {"neville", "circle"}
        How the limit was read off: Neville's extrapolation along the axis, or, where that fell
        short of the tolerance, the mean of p G(p) on a circle round 0 (:func:`_circle_mean`).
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
    extrapolation_method: str = "neville"


def _reference_limit(system: DelaySystem):
    if system.leader:
        return None, None, np.zeros((system.size, system.size))
    tree = system.spanning_tree
    if not tree.holds:
        raise ValueError("lim p G(p) is not sigma 1 gamma^T without a spanning tree: " + tree.explanation())
    gamma, sig = system.gamma, system.sigma
    return sig, gamma, sig * np.outer(np.ones(system.size), gamma)


def limit_sweep(system, *, which: str | None = None, leader: bool | None = None, omega=None,
                nodes: int = 6, rtol: float = 1e-12, require: float = 1e-8) -> LimitSweep:
    """Theorem 1's lim p G(p) = sigma 1 gamma^T seen on the frequency axis.

    Parameters
    ----------
    system : DelaySystem or Network
        A network system (the limit's reference needs its gamma and sigma).
    which, leader : optional
        Select a Network's system; grounded: the limit is then 0.
    omega : (N,) array, optional
        Sweep frequencies (rad/s), default :data:`DEFAULT_OMEGA`.
    nodes : int
        Number of Neville nodes for the extrapolation.
    rtol : float
        Target of the extrapolation's error estimate, relative to max |limit| (at least 1); the
        halving of the nodes stops there or where rounding makes the estimate grow again.
    require : float
        The largest estimate accepted (relative, as ``rtol``): the claims compare the limit at
        1e-8, so a best estimate above that raises ExtrapolationFailed.
    """
    system = as_system(system, which, leader)
    network = system._network()
    w = _omega(omega)
    sig, gamma, ref = _reference_limit(system)
    s = 1j * w
    pG = s[:, None, None] * _inverse_stack(system, s)
    err = np.linalg.norm(pG - ref[None], axis=(1, 2))
    low = w <= w[0] * 10.0
    if np.count_nonzero(low) < 3:
        low = np.zeros(w.size, dtype=bool)
        low[: min(3, w.size)] = True
    fit = low & (err > 0)
    slope = float(np.polyfit(np.log(w[fit]), np.log(err[fit]), 1)[0]) if np.count_nonzero(fit) >= 2 else float("nan")
    value, est, wx, how = _extrapolate(lambda p: p[:, None, None] * _inverse_stack(system, p), system,
                                       nodes=nodes, rtol=rtol, require=require)
    return LimitSweep(network=network, which=system.which, leader=system.leader, omega=w, error=err,
                      slope=slope, slope_omega=np.array([w[low][0], w[low][-1]]), error_smallest=float(err[0]),
                      limit_extrapolated=value, extrapolation_estimate=est, extrapolation_omega=wx,
                      error_extrapolated=float(np.max(np.abs(value - ref))), sigma=sig, gamma=gamma,
                      reference=ref, extrapolation_method=how)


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
    extrapolation_method : {"neville", "circle"}
        As in :class:`LimitSweep`.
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
    extrapolation_method: str = "neville"


def vbar_from_frequency(network: Network, qdot0, *, leader: bool = False, nodes: int = 6,
                        rtol: float = 1e-12, require: float = 1e-8) -> VbarFromFrequency:
    """v̄ = lim jw G_b(jw) v(0), extrapolated to w = 0 and compared with eq. (5).

    Parameters
    ----------
    network : Network
    qdot0 : (n, m) array
        v(0) = q̇(0).
    leader : bool
        Leader-grounded observer of eq. (21); the reference is then q̇_L (Corollary 1).
    nodes, rtol, require : see :func:`limit_sweep`.
    """
    q = np.asarray(qdot0, dtype=float)
    q = q.reshape(-1, 1) if q.ndim == 1 else q
    if q.shape[0] != network.n or not np.all(np.isfinite(q)):
        raise ValueError(f"qdot0 must be a finite ({network.n}, m) array, got shape {q.shape}")
    system = network.system("b", leader=leader)
    if leader:
        _, b0, t0 = network.leader.dense(network.n)
        qL = np.asarray(network.leader.velocity, dtype=float)

        def pV(p):
            G = _inverse_stack(system, p)
            drive = b0[None, :] * np.exp(-np.outer(p, t0))  # p * b_i0 e^{-T_i0 p} / p
            return p[:, None, None] * (G @ q) + (G @ drive[:, :, None]) * qL[None, None, :]

        reference = qL
    else:
        tree = network.spanning_tree
        if not tree.holds:
            raise ValueError("no consensus velocity without a spanning tree: " + tree.explanation())
        reference = np.asarray(graph_vbar(network, network.gamma("b"), q)).reshape(-1)

        def pV(p):
            return p[:, None, None] * (_inverse_stack(system, p) @ q)

    value, est, wx, how = _extrapolate(pV, system, nodes=nodes, rtol=rtol, require=require)
    final = value.real
    vbar = final.mean(axis=0)
    tol = 1e-8 * (1.0 + float(np.max(np.abs(reference))))
    diff = float(np.max(np.abs(value - reference[None, :])))
    return VbarFromFrequency(network=network, leader=leader, qdot0=q, final_velocity=final, vbar=vbar,
                             spread=float(np.max(np.abs(final - vbar[None, :]))), reference=reference,
                             difference=diff, extrapolation_estimate=est, extrapolation_omega=wx,
                             tolerance=tol, agrees=diff <= tol, extrapolation_method=how)


@dataclass(frozen=True)
class PadeCrossCheck:
    """Characteristic roots of a Padé-rational model of eq. (15) against reference roots.

    Each link's e^{-T_ij p} is replaced by ``control.pade(T_ij, order)``; the plant
    x' = -(D_x + diag x_i0) x + u, with u_i = sum_j x_ij Pade_ij(x_j), is closed with
    ``control.feedback`` (positive feedback) and its poles taken with ``control.poles``.

    Attributes
    ----------
    system : DelaySystem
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

    system: DelaySystem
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


def pade_crosscheck(system, *, reference_roots, which: str | None = None, leader: bool | None = None,
                    orders=(1, 2, 3, 4, 5, 6, 8, 10), flat_factor: float = 2.0) -> PadeCrossCheck:
    """Compare the poles of Padé-rational models (:meth:`DelaySystem.pade`) with given roots.

    Parameters
    ----------
    system : DelaySystem or Network
    reference_roots : (R,) complex array
        Nonzero roots of det M(p) to match (e.g. the Lambert-W roots of a ring, or
        analysis.spectrum's), ideally the rightmost ones.
    which, leader : optional
        Select a Network's system (leader: the grounded plant of eq. 25).
    orders : sequence of int
        Padé orders (numerator = denominator degree).
    flat_factor : float
        See :attr:`PadeCrossCheck.best_order`.
    """
    import control
    system = as_system(system, which, leader)
    ref = np.asarray(reference_roots, dtype=complex).reshape(-1)
    if ref.size == 0:
        raise ValueError("reference_roots must list at least one root")
    orders = np.asarray(orders, dtype=int).reshape(-1)
    if orders.size == 0 or np.any(orders < 1):
        raise ValueError("orders must be positive integers")
    scale = max(1.0, float(np.max(np.abs(system.diagonal))))
    zero_tol = 1e-7 * scale
    poles, dist, nstates, rightmost = [], [], [], []
    for order in orders.tolist():
        sys = system.pade(order)
        with single_blas_thread():                  # a few hundred states: one thread is faster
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
    return PadeCrossCheck(system=system, orders=orders, reference_roots=ref,
                          errors=errors, distances=dist, poles=tuple(poles), num_states=np.array(nstates),
                          max_real_nonzero=np.array(rightmost), zero_tol=zero_tol, best_order=best,
                          flat_factor=flat_factor)
