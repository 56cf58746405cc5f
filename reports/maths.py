"""Formulas for a reader: quasi-polynomials in readable factored form, as MathML and LaTeX.

A characteristic quasi-polynomial such as det M(p) expands into sums of products of p and
exponentials that sympy's ``simplify`` turns into ``exp(p)`` clutter. :func:`readable` first
replaces every delay factor e^{-tau p} by a symbol z_tau, factors the rational function of p and
the z's, and puts the exponentials back unevaluated, so det M(p) of the paper's network prints
as (p + 1)^2 (p + 2)^2 ((p + 1)^2 - e^{-p}). The HTML report shows MathML (native in browsers,
no script, no network request); the Markdown report and the ``.tex`` file carry the LaTeX.
"""
from __future__ import annotations

import sympy as sp
from sympy.printing.mathml import mathml

__all__ = ["FACTOR_MAX_DELAYS", "FACTOR_MAX_TERMS", "Formula", "formula", "readable"]

#: :func:`readable` factors a quasi-polynomial only up to this many terms ...
FACTOR_MAX_TERMS = 60
#: ... and this many distinct delay factors: multivariate factoring grows steeply with both (a
#: det M(p) of 46 terms in 16 delay factors took 1.1 s, one of 103 terms in 34 took 15 s; a
#: 10-agent one of 631 terms in 145 ran for over ten minutes). Above them the form is as given.
FACTOR_MAX_DELAYS = 20


def _delay_symbols(expr, p):
    """{exp(a p): (z_tau, power)} for each exponential of p in expr, tau = |a| (z_tau = e^{-tau p})."""
    delays = {}
    for atom in expr.atoms(sp.exp):
        arg = sp.expand(atom.args[0])
        coeff = arg.coeff(p)
        if coeff == 0 or sp.simplify(arg - coeff * p) != 0:
            continue
        delays[atom] = sp.nsimplify(-coeff)
    # the z's are numbered by delay, not in the order of the set of atoms (which follows the
    # string hash): factor orders its generators by name, so the printed form, signs included,
    # would otherwise change from one run to the next
    symbols = {tau: sp.Symbol(f"_z{i}", positive=True)
               for i, tau in enumerate(sorted({abs(tau) for tau in delays.values()}))}
    mapping = {atom: symbols[abs(tau)] ** (1 if tau > 0 else -1) for atom, tau in delays.items()}
    return mapping, symbols


def _too_large(expr, symbols) -> bool:
    return len(symbols) > FACTOR_MAX_DELAYS or len(sp.Add.make_args(sp.expand(sp.numer(expr)))) > FACTOR_MAX_TERMS


def readable(expr, p):
    """``expr`` factored over p and its delay factors e^{-tau p}, exponentials left unevaluated;
    beyond :data:`FACTOR_MAX_TERMS` terms or :data:`FACTOR_MAX_DELAYS` delay factors it is
    returned as it is (a common denominator would turn e^{-tau p} into 1 / e^{tau p})."""
    expr = sp.sympify(expr)
    mapping, symbols = _delay_symbols(expr, p)
    if not mapping:
        return sp.factor(sp.together(expr))
    z_expr = sp.together(expr.xreplace(mapping))
    if _too_large(z_expr, symbols):
        return expr
    z_expr = sp.factor(z_expr)
    back = {z: sp.exp(-tau * p, evaluate=False) for tau, z in symbols.items()}
    return z_expr.xreplace(back)


class Formula:
    """One displayed formula: its LaTeX (for Markdown and .tex) and presentation MathML (for HTML)."""

    def __init__(self, lhs: str, rhs, *, lhs_latex: str | None = None):
        self.lhs = lhs
        self.rhs = rhs
        self.lhs_latex = lhs_latex if lhs_latex is not None else lhs

    @property
    def latex(self) -> str:
        return f"{self.lhs_latex} = {sp.latex(self.rhs)}"

    @property
    def mathml(self) -> str:
        lhs = self.lhs
        body = mathml(self.rhs, printer="presentation")
        return (f'<math xmlns="http://www.w3.org/1998/Math/MathML" display="block">'
                f"<mrow><mtext>{lhs}</mtext><mo>=</mo>{body}</mrow></math>")


def formula(lhs: str, expr, p=None, *, lhs_latex: str | None = None, simplify: bool = True) -> Formula:
    """A :class:`Formula` of ``expr``, made :func:`readable` in ``p`` when given."""
    rhs = readable(expr, p) if (simplify and p is not None) else sp.sympify(expr)
    return Formula(lhs, rhs, lhs_latex=lhs_latex)
