"""Everything `delaycons analyze` claims about one network, computed once by independent paths.

The result records which path produced each number so the report can put them side by side:
the graph formulas (Lemma 1, eq. 5), the spectral roots with Newton refinement, the
argument-principle count, the Gershgorin certificate, the exact sympy derivation and the
frequency sweep with the exact delays.
"""
from __future__ import annotations

import sys
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from delaycons.threads import forked, forked_warm

from .claims import Claim, Verdict
from .frequency import (ExtrapolationFailed, LimitSweep, PadeCrossCheck, VbarFromFrequency, limit_sweep,
                        pade_crosscheck, vbar_from_frequency)
from .graph import GraphCheck, check_network
from .network import Network
from .spectrum import ArgumentCount, Certificate, RootsResult, ZeroRoot, rhp_count, rightmost_roots
from .verdicts import LimitVerdict, Links, limit_verdicts

if TYPE_CHECKING:
    from .symbolic import LimitDerivation

__all__ = ["AnalysisSummary", "Claim", "LimitVerdict", "analyze_network", "SYMBOLIC_LIMIT", "PADE_LIMIT"]

#: Networks up to this many agents also get the exact sympy derivation of the limit.
SYMBOLIC_LIMIT = 30
#: ... and up to this many links the Padé cross-check (its state count grows with links x order).
PADE_LIMIT = 40
#: Agreement asked of the frequency-domain limit and of v̄ recovered in frequency.
FREQUENCY_TOLERANCE = 1e-8
#: Beside the exact derivation's child, the observer's roots get a child of their own only where
#: they are dear: max_i d_i tau_max (coupling times delay, about how many roots crowd the axis)
#: at least this. On the benchmark's networks of <= 10 agents it stays below 4e3 and each
#: system's roots take < 0.5 s, where a third process on two cores cost 0.05-0.2 s of wall time;
#: strong links on long delays have 4e4-3e5 and 1-35 s.
ROOTS_CHILD_AT = 1e4


@dataclass(frozen=True)
class AnalysisSummary:
    """The analysis of one network; ``leader`` selects the grounded system of Corollary 1.

    ``roots[which]``, ``rhp[which]``, ``certificates[which]``, ``zero_roots[which]``, ``sweeps[which]``
    and ``derivations[which]`` are keyed by ``"w"`` (positions, G(p) of eq. 15) and ``"b"``
    (the observer, eq. 4). Symbolic and Padé parts are None above their size limits; the
    derivations are only their verdicts (:class:`LimitVerdict`) when the analysis was asked for
    ``verdicts_only``.
    """

    network: Network
    leader: bool
    k: int
    check: GraphCheck
    roots: dict[str, RootsResult]
    rhp: dict[str, ArgumentCount]
    certificates: dict[str, Certificate]
    zero_roots: dict[str, ZeroRoot]
    sweeps: dict[str, LimitSweep | None]
    derivations: dict[str, LimitDerivation | LimitVerdict | None]
    vbar_frequency: VbarFromFrequency | None
    pade: PadeCrossCheck | None
    claims: tuple[Claim, ...]
    notes: tuple[str, ...]

    @property
    def all_pass(self) -> bool:
        return all(c.passed for c in self.claims)

    @property
    def vbar_formula(self) -> np.ndarray | None:
        """The consensus velocity the graph formulas predict (eq. 5, or q̇_L with a leader)."""
        return self.check.consensus_velocity

    @property
    def decay_rate_predicted(self) -> float | None:
        """The slowest rate of the two linear subsystems, r = -max(spectral abscissae) (1/s): their
        errors decay like e^{-r t}; positive when stable."""
        values = [r.spectral_abscissa for r in self.roots.values() if np.isfinite(r.spectral_abscissa)]
        return 0.0 - max(values) if values else None          # 0.0 -: no -0.0 for a root at 0

    # the per-subsystem numbers under the names the JSON uses
    @property
    def roots_w(self) -> list[list[float]]:
        """[re, im, residual] of the rightmost roots of the position system."""
        return _root_rows(self.roots["w"])

    @property
    def roots_b(self) -> list[list[float]]:
        """[re, im, residual] of the rightmost roots of the observer."""
        return _root_rows(self.roots["b"])

    @property
    def multiplicities_w(self) -> list[int]:
        """Algebraic multiplicity of each root of :attr:`roots_w` (a multiple root is listed once)."""
        return [int(m) for m in self.roots["w"].multiplicities]

    @property
    def multiplicities_b(self) -> list[int]:
        """Algebraic multiplicity of each root of :attr:`roots_b`."""
        return [int(m) for m in self.roots["b"].multiplicities]

    @property
    def spectral_abscissa_w(self) -> float:
        return self.roots["w"].spectral_abscissa

    @property
    def spectral_abscissa_b(self) -> float:
        return self.roots["b"].spectral_abscissa

    @property
    def rhp_count_w(self) -> int:
        return self.rhp["w"].count

    @property
    def rhp_count_b(self) -> int:
        return self.rhp["b"].count

    @property
    def sigma_S(self) -> float | None:
        return self.check.sigma_S

    @property
    def sigma_v(self) -> float | None:
        return self.check.sigma_v

    @property
    def certificate(self) -> dict:
        certs = self.certificates
        return {"holds": bool(certs["w"].holds and certs["b"].holds),
                "margin": min(certs["w"].margin, certs["b"].margin),
                "margin_w": certs["w"].margin, "margin_b": certs["b"].margin,
                "definition": "min_i (sqrt(|d_i|^2 + 1) - r_i): Gershgorin gap at |p| = 1"}

    @property
    def zero_root(self) -> dict:
        zr = self.zero_roots
        return {"present": zr["w"].present, "simple": bool(zr["w"].simple),
                "det_derivative": zr["w"].det_derivative, "log10_det_derivative": zr["w"].log10_det_derivative,
                "observer_simple": bool(zr["b"].simple), "observer_det_derivative": zr["b"].det_derivative}

    @property
    def limit_error(self) -> dict | None:
        sw = self.sweeps["w"]
        if sw is None:
            return None
        return {"omega_smallest": float(sw.omega[0]), "at_smallest_omega": sw.error_smallest,
                "extrapolated": sw.error_extrapolated, "slope": sw.slope, "method": sw.extrapolation_method}

    @property
    def vbar_difference(self) -> float | None:
        return None if self.vbar_frequency is None else self.vbar_frequency.difference

    @property
    def symbolic_limit_matches(self) -> bool | None:
        d = self.derivations.get("w")
        return None if d is None else bool(d.limit_matches_formula)

    def to_dict(self) -> dict:
        """Plain values for JSON (`delaycons analyze --json`); keys are attribute names."""
        vf = self.vbar_frequency
        return {
            "scenario": self.network.name,
            "leader": self.leader,
            "certificate": self.certificate,
            "zero_root": self.zero_root,
            "roots_w": self.roots_w,
            "roots_b": self.roots_b,
            "roots_format": "[re, im, residual]; residual " + self.roots["w"].residual_kind,
            "multiplicities_w": self.multiplicities_w,
            "multiplicities_b": self.multiplicities_b,
            "spectral_abscissa_w": self.spectral_abscissa_w,
            "spectral_abscissa_b": self.spectral_abscissa_b,
            "rhp_count_w": self.rhp_count_w,
            "rhp_count_b": self.rhp_count_b,
            "sigma_S": self.sigma_S,
            "sigma_v": self.sigma_v,
            "limit_error": self.limit_error,
            "vbar_formula": None if self.vbar_formula is None else np.asarray(self.vbar_formula).tolist(),
            "vbar_frequency": None if vf is None else np.asarray(vf.vbar).tolist(),
            "vbar_difference": self.vbar_difference,
            "decay_rate_predicted": self.decay_rate_predicted,
            "symbolic_limit_matches": self.symbolic_limit_matches,
            "pade": None if self.pade is None else {
                "orders": self.pade.orders.tolist(), "errors": self.pade.errors.tolist(),
                "best_order": self.pade.best_order},
            "claims": [c.as_dict() for c in self.claims],
            "notes": list(self.notes),
            "all_pass": self.all_pass,
        }


def _root_rows(r: RootsResult) -> list[list[float]]:
    return [[float(z.real), float(z.imag), float(res)] for z, res in zip(r.roots, r.residuals)]


def _count_method(count) -> str:
    """How the right-half-plane count was made: the box it sampled (no root lies outside it, by
    proven bounds on the roots) or the structure alone."""
    if not np.isfinite(count.right) or not np.isfinite(count.height):
        return f"structure / certificate ({count.method})"
    return (f"argument principle on 0 <= Re p <= {_fmt(count.right)}, |Im p| <= {_fmt(count.height)} "
            f"(proven root bounds)")


def _completeness(roots: RootsResult) -> str:
    """How the roots right of the validation line were shown to be all of them."""
    v = roots.validation
    if v is None or not v.methods:
        return ""
    return f", complete right of Re p = {v.line:.4g} by {' + '.join(v.methods)}"


def _fmt(x: float | None) -> str:
    return "not computed" if x is None else f"{x:.3g}"


def analyze_network(network: Network, qdot0=None, *, k: int = 10, symbolic: bool | None = None,
                    pade: bool | None = None, progress: bool = False,
                    verdicts_only: bool = False) -> AnalysisSummary:
    """Run every analysis path on ``network`` and list the claims they check.

    Parameters
    ----------
    network : Network
    qdot0 : (n, m) array, optional
        Initial velocities, for v̄ (eq. 5) and its frequency-domain recovery.
    k : int
        Number of rightmost roots per subsystem.
    symbolic, pade : bool, optional
        Force the exact derivation / Padé cross-check on or off; by default they run up to
        :data:`SYMBOLIC_LIMIT` agents / :data:`PADE_LIMIT` links.
    progress : bool
        Show the root computation's progress on stderr when it lasts more than 2 s.
    verdicts_only : bool
        Keep only the verdicts of the exact derivations (:class:`LimitVerdict`), not their sympy
        expressions. They are then derived in a forked child beside the numerical paths where the
        machine has a core to spare (:func:`delaycons.threads.forked`; the child the `delaycons`
        command forked before its imports where it did, :func:`delaycons.threads.forked_warm`),
        and this process never imports sympy: `delaycons analyze`'s wall time on small networks.
    """
    leader = network.leader is not None
    check = check_network(network, qdot0)
    notes: list[str] = []
    claims: list[Claim] = []
    symbolic = network.n <= SYMBOLIC_LIMIT if symbolic is None else symbolic
    pade = network.num_edges <= PADE_LIMIT if pade is None else pade
    if not symbolic:
        notes.append(f"exact sympy derivation skipped: more than {SYMBOLIC_LIMIT} agents")
    exact = None
    if symbolic and verdicts_only:
        exact = forked_warm(limit_verdicts, tuple(Links.of(network.system(w, leader=leader)) for w in "wb"))
    try:
        return _analyze(network, qdot0, leader, check, claims, notes, k, symbolic, pade, progress, exact)
    finally:
        if exact is not None:
            exact.cancel()


def _collected(job, desc: str, progress: bool):
    """The result of a forked call, with a counter on stderr while it is awaited for more than 2 s."""
    if progress and not job.ready():
        from tqdm import tqdm
        with tqdm(desc=desc, delay=2.0, file=sys.stderr, leave=False,
                  bar_format="{desc}: in a second process, {elapsed}") as bar:
            while not job.ready(0.5):
                bar.update(0.5)
    return job.result()


def _analyze(network, qdot0, leader, check, claims, notes, k, symbolic, pade, progress, exact) -> AnalysisSummary:
    """The numerical paths of :func:`analyze_network` and the claims; ``exact`` is the exact
    derivations' verdicts on the way (:class:`~delaycons.threads.Forked`), or None to derive them
    here in full."""

    if leader:
        ok = check.leader.spanning_tree
        claims.append(Claim.judged("Corollary 1", "Corollaries 1-2: G* has a spanning tree rooted at the leader (vertex 0)",
                                   "graph", "breadth-first search from vertex 0", float(ok), "==", 1.0,
                                   detail=check.leader.explanation()))
    else:
        ok = check.lemma1_w.holds and check.lemma1_b.holds
        claims.append(Claim.judged("Lemma 1", "Lemma 1 holds for L_w and L_b (spanning tree)", "graph",
                                   check.lemma1_w.eigenvalue_method, float(ok), "==", 1.0,
                                   detail=(f"roots {[i + 1 for i in check.tree.roots]}" if check.tree.holds
                                           else check.tree.explanation())))

    # the observer's roots are independent of the positions': on a core to spare they are found
    # in a child meanwhile (on strong links over long delays each takes seconds)
    observer = None
    if exact is None or max(_coupling_delay(network.system(w, leader=leader)) for w in "wb") >= ROOTS_CHILD_AT:
        observer = forked(rightmost_roots, network.system("b", leader=leader), k=k)
    try:
        return _paths(network, qdot0, leader, check, claims, notes, k, symbolic, pade, progress, exact, observer)
    finally:
        if observer is not None:
            observer.cancel()


#: How a frequency sweep's claim reads its limit off where Neville's extrapolation does.
NEVILLE = ", Neville extrapolation to w = 0"


def _limit_method(method: str, how: str, nodes: np.ndarray, of: str = "p G(p)", neville: str = "") -> str:
    """A frequency claim's method followed by how the limit was read off: ``neville`` (the words
    for Neville's extrapolation, if any), or the mean of ``of`` on the circle."""
    if how != "circle":
        return method + neville
    return (method + f"; the limit as the mean of {of} on |p| = {float(nodes[0]):.3g}, in a circle counted "
            "free of other roots (Cauchy's formula: Neville's extrapolation to w = 0 fell short)")


def _coupling_delay(system) -> float:
    """max_i |d_i| tau_max of a system (0 without delays)."""
    return float(np.max(np.abs(system.diagonal)) * system.tau_max) if system.size else 0.0


def _paths(network, qdot0, leader, check, claims, notes, k, symbolic, pade, progress, exact, observer):
    roots, rhp, certs, zeros, sweeps, derivs = {}, {}, {}, {}, {}, {}
    exact_claims = []
    for which, name in (("w", "G(p), positions"), ("b", "observer")):
        system = network.system(which, leader=leader)
        # the paper's statement each subsystem's claims belong to
        statement = {("w", False): "Theorem 1", ("b", False): "Lemma 2",
                     ("w", True): "Corollary 2", ("b", True): "Corollary 1"}[which, leader]
        zeros[which] = system.zero_root
        certs[which] = system.certificate
        if which == "b" and observer is not None and observer.in_child:
            roots[which] = _collected(observer, f"roots of {system.name}", progress)
        else:
            roots[which] = rightmost_roots(system, k=k, progress=progress)
        rhp[which] = rhp_count(system)
        r = roots[which]
        if r.shortfall:
            notes.append(f"{len(r.roots)} rightmost roots ({name}), not {k}: {r.shortfall}")
        claims.append(Claim.judged(statement, f"delay-independent certificate ({name})", "spectrum",
                                   "Gershgorin: M(p) strictly diagonally dominant on Re p >= 0, p != 0",
                                   certs[which].margin, ">", 0.0,
                                   detail=f"margin {_fmt(certs[which].margin)} at |p| = 1"))
        if leader:
            claims.append(Claim.judged(statement, f"no zero root with the leader ({name})", "spectrum",
                                       "det M(0) != 0 (grounded)", float(not zeros[which].present), "==", 1.0,
                                       detail=str(not zeros[which].present)))
        else:
            claims.append(Claim.judged(statement, f"zero root simple ({name})", "spectrum",
                                       "gamma^T M'(0) 1 != 0, null(L) of dimension 1",
                                       float(zeros[which].simple), "==", 1.0,
                                       detail=f"det'(0) = {_fmt(zeros[which].det_derivative)}"))
        claims.append(Claim.judged(statement, f"no roots in Re p >= 0 besides 0 ({name})", "spectrum",
                                   _count_method(rhp[which]), rhp[which].count,
                                   "==", 0.0, detail=str(rhp[which].count)))
        claims.append(Claim.judged(statement, f"rightmost roots in the open LHP ({name})", "spectrum",
                                   f"{r.method}{f' ({r.nodes} nodes)' if r.nodes else ''}, "
                                   f"max residual {_fmt(float(np.max(r.residuals)))}{_completeness(r)}",
                                   r.spectral_abscissa, "<", 0.0,
                                   detail=f"spectral abscissa {r.spectral_abscissa:.6g}"))
        has_limit = check.tree.holds or leader
        if has_limit and (leader or zeros[which].simple):
            target = "0 (grounded)" if leader else f"sigma 1 gamma_{which}^T"
            method = "frequency sweep, exact delays"
            try:
                sweeps[which] = limit_sweep(system, require=FREQUENCY_TOLERANCE)
            except ExtrapolationFailed as exc:
                # a root of det M nearer 0 than the frequency axis resolves: undecided here
                sweeps[which] = None
                claims.append(Claim(statement, f"lim jw G(jw) = {target} ({name})", "frequency", method + NEVILLE,
                                    exc.estimate, "<=", FREQUENCY_TOLERANCE, Verdict.INCONCLUSIVE,
                                    detail=str(exc), decide="the exact derivation (symbolic path)"))
                sw = None
            else:
                sw = sweeps[which]
                method = _limit_method(method, sw.extrapolation_method, sw.extrapolation_omega, neville=NEVILLE)
                claims.append(Claim.judged(statement, f"lim jw G(jw) = {target} ({name})", "frequency", method,
                                           sw.error_extrapolated, "<=", FREQUENCY_TOLERANCE,
                                           detail=(f"error {sw.error_extrapolated:.2e} (at w = {sw.omega[0]:.0e}: "
                                                   f"{sw.error_smallest:.2e}, slope {sw.slope:.2f})")))
        else:
            sweeps[which] = None
        derivs[which] = None
        if symbolic:
            if exact is None:
                from .symbolic import derived_limit    # sympy (0.4 s to import) only where it runs
                derivs[which] = derived_limit(system)
            if has_limit:
                # the claim's place; judged below, once the derivation (maybe in a child) is in
                exact_claims.append((len(claims), which, statement, name))
                claims.append(None)

    if exact is not None:
        derivs.update(exact.result())
    for at, which, statement, name in exact_claims:
        d = derivs[which]
        claims[at] = Claim.judged(statement, f"lim p G(p) derived exactly ({name})", "symbolic",
                                  "sympy: det'(0) = tr(adj M(0) M'(0)), adj L = c 1 gamma^T",
                                  float(d.limit_matches_formula), "==", 1.0,
                                  detail="matches" if d.limit_matches_formula else "differs")

    vf = None
    if qdot0 is not None and (check.tree.holds or leader) and check.predicted_velocity is not None:
        what = "v -> q̇_L (Corollary 1)" if leader else "v̄ of eq. (5)"
        method = "final value theorem on the observer's frequency response"
        try:
            vf = vbar_from_frequency(network, qdot0, leader=leader)
        except ExtrapolationFailed as exc:
            claims.append(Claim("Corollary 1" if leader else "Lemma 2", what, "frequency", method, exc.estimate,
                                "<=", exc.tolerance, Verdict.INCONCLUSIVE, detail=str(exc),
                                decide="the exact derivation (symbolic path) or a simulation"))
        else:
            claims.append(Claim.judged("Corollary 1" if leader else "Lemma 2", what, "frequency",
                                       _limit_method(method, vf.extrapolation_method, vf.extrapolation_omega, "p V(p)"),
                                       vf.difference, "<=", vf.tolerance, detail=f"difference {vf.difference:.2e}"))

    pc = None
    if pade:
        w_roots = roots["w"].roots
        reference = w_roots[w_roots != 0][:4]
        if reference.size:
            pc = pade_crosscheck(network.system("w", leader=leader), reference_roots=reference)
        else:
            # M(p) = p I without links: the structural zero is its only root, nothing to match
            notes.append("Padé cross-check skipped: the positions system has no characteristic root besides "
                         "the structural zero to compare a rational model with")
    return AnalysisSummary(network=network, leader=leader, k=k, check=check, roots=roots, rhp=rhp,
                           certificates=certs, zero_roots=zeros, sweeps=sweeps, derivations=derivs,
                           vbar_frequency=vf, pade=pc, claims=tuple(claims), notes=tuple(notes))
