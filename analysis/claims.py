"""Checked claims as structured records: what is claimed, by which path and method, the measured
number, the number it is compared with, and the verdict.

Nothing downstream parses the prose of a claim: the paper's statement it belongs to, the
independent path that produced it and the numbers are fields.
"""
from __future__ import annotations

import math
import operator
from dataclasses import asdict, dataclass
from enum import Enum

__all__ = ["PATHS", "RELATIONS", "STATEMENTS", "Claim", "Verdict", "judge"]

#: The paper's statements a claim can belong to ("Baselines": the classical delayed laws the paper
#: improves on, checked on the same graph for contrast).
STATEMENTS = ("Lemma 1", "Lemma 2", "Theorem 1", "Remark 1", "Remark 3", "Corollary 1", "Corollary 2", "Paper",
              "Baselines")
#: The independent paths that produce claims.
PATHS = ("graph", "spectrum", "frequency", "symbolic", "simulation")
#: measured RELATION tolerance
RELATIONS = {"<=": operator.le, "<": operator.lt, ">=": operator.ge, ">": operator.gt,
             "==": operator.eq, "!=": operator.ne}


class Verdict(str, Enum):
    """PASS: the claim holds; FAIL: it is contradicted; INCONCLUSIVE: this run cannot decide."""

    PASS = "PASS"
    FAIL = "FAIL"
    INCONCLUSIVE = "INCONCLUSIVE"

    def __str__(self) -> str:
        return self.value


def judge(measured: float | None, relation: str, tolerance: float | None) -> Verdict:
    """PASS when ``measured RELATION tolerance`` holds, FAIL otherwise (NaN and None fail)."""
    if relation not in RELATIONS:
        raise ValueError(f"relation must be one of {', '.join(RELATIONS)}, got {relation!r}")
    if measured is None or tolerance is None:
        return Verdict.FAIL
    m, t = float(measured), float(tolerance)
    if math.isnan(m) or math.isnan(t):
        return Verdict.FAIL
    return Verdict.PASS if RELATIONS[relation](m, t) else Verdict.FAIL


@dataclass(frozen=True)
class Claim:
    """One checked statement.

    Attributes
    ----------
    statement : str
        The paper's statement it checks (one of :data:`STATEMENTS`).
    claim : str
        What is claimed, in words ("zero root simple (observer)").
    path : str
        The independent path that measured it (one of :data:`PATHS`).
    method : str
        How, in words.
    measured : float or None
        The measured number (a count, an error, a margin; 1.0 / 0.0 for a structural yes / no).
    relation : str
        How ``measured`` is compared with ``tolerance`` (a key of :data:`RELATIONS`).
    tolerance : float or None
        The number it is compared with.
    verdict : Verdict
    detail : str
        The measurement as a reader wants to see it ("det'(0) = 12", "roots [1, 2]").
    decide : str
        For INCONCLUSIVE: what would decide it ("run about 140 s"); empty otherwise.
    """

    statement: str
    claim: str
    path: str
    method: str
    measured: float | None
    relation: str
    tolerance: float | None
    verdict: Verdict
    detail: str = ""
    decide: str = ""

    def __post_init__(self):
        if self.statement not in STATEMENTS:
            raise ValueError(f"statement must be one of {STATEMENTS}, got {self.statement!r}")
        if self.path not in PATHS:
            raise ValueError(f"path must be one of {PATHS}, got {self.path!r}")
        if self.relation not in RELATIONS:
            raise ValueError(f"relation must be one of {', '.join(RELATIONS)}, got {self.relation!r}")
        object.__setattr__(self, "verdict", Verdict(self.verdict))
        for name in ("measured", "tolerance"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, float(value))

    @classmethod
    def judged(cls, statement: str, claim: str, path: str, method: str, measured, relation: str,
               tolerance, detail: str = "") -> "Claim":
        """A claim whose verdict is ``measured RELATION tolerance`` (see :func:`judge`)."""
        return cls(statement, claim, path, method, None if measured is None else float(measured), relation,
                   None if tolerance is None else float(tolerance), judge(measured, relation, tolerance),
                   detail)

    @property
    def passed(self) -> bool:
        return self.verdict is Verdict.PASS

    @property
    def requirement(self) -> str:
        """The comparison in words, e.g. "<= 1e-08"."""
        return "" if self.tolerance is None else f"{self.relation} {self.tolerance:.3g}"

    def as_dict(self) -> dict:
        """Plain values, with the verdict as its name and ``passed`` for convenience."""
        out = asdict(self)
        out["verdict"] = self.verdict.value
        out["passed"] = self.passed
        for key in ("measured", "tolerance"):
            if out[key] is not None and not math.isfinite(out[key]):
                out[key] = None
        return out
