"""Characteristic roots of a delay system, and certificates about them.

The characteristic matrix (eq. 15 for the position subsystem, eq. 4 for the observer) is

    M(p) = p I + D_x + G - X_T(p),     X_T(p) = [x_ij exp(-T_ij p)],

with ``x = w`` (``which="w"``) or ``x = b`` (``which="b"``), D_x = diag(sum_j x_ij) and, for the
leader-grounded system of Corollary 1 / eq. (25), G = diag(x_i0) (zero otherwise). Its roots are
the characteristic roots of the retarded DDE

    x'(t) = -(D_x + G) x(t) + sum over links x_ij e_i e_j^T x(t - T_ij).

Every function takes a :class:`~delaycons.analysis.system.DelaySystem` (or a Network with
``which=`` / ``leader=``, read as ``network.system(which, leader=leader)``). The work is split by
concern into ``structure`` (zero root, certificate), ``contour`` (argument-principle counts),
``collocation`` (the infinitesimal generator), ``refine`` (clusters, Newton, residuals) and
``roots`` (:func:`rightmost_roots`). Four independent views are offered:

* :func:`rightmost_roots` -- Chebyshev collocation of the DDE's infinitesimal generator
  (Breda, Maset & Vermiglio, SIAM J. Sci. Comput. 27 (2005) 482-495) followed by Newton
  refinement on the nonlinear eigenproblem M(lambda) v = 0 and an argument-principle check that
  no root to the right of the last one returned was missed;
* :func:`zero_root` -- the structural zero root (M(0) = L) and det'(0) = c (1 + sum gamma x T);
* :func:`rhp_count` -- the argument principle on the closed right half-plane;
* :func:`delay_independent_certificate` -- Gershgorin dominance of M(p) on Re p >= 0, p != 0.
"""
from __future__ import annotations

from .collocation import DENSE_IGD_LIMIT, IterativeSolveError, ShiftInvertError, nodes_for
from .contour import ArgumentCount, ArgumentCountError, argument_count, normalised_det, rhp_count
from .krylov import CoverError, KrylovCover
from .refine import DENSE_SVD_LIMIT, RootRefinementError
from .roots import ComponentCheck, Completeness, RootsResult, SpectrumIncompleteError, rightmost_roots
from .structure import (Certificate, Component, ZeroMultiplicityError, ZeroRoot, decompose,
                        delay_independent_certificate, vertical_bound, zero_root)

__all__ = [
    "DENSE_IGD_LIMIT",
    "DENSE_SVD_LIMIT",
    "ArgumentCount",
    "ArgumentCountError",
    "Certificate",
    "Component",
    "ComponentCheck",
    "Completeness",
    "CoverError",
    "IterativeSolveError",
    "KrylovCover",
    "RootRefinementError",
    "RootsResult",
    "ShiftInvertError",
    "SpectrumIncompleteError",
    "ZeroMultiplicityError",
    "ZeroRoot",
    "argument_count",
    "decompose",
    "delay_independent_certificate",
    "nodes_for",
    "normalised_det",
    "rhp_count",
    "rightmost_roots",
    "vertical_bound",
    "zero_root",
]
