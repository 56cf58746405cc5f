"""Readable formulas (reports.maths): the same text in every run."""
import os
import subprocess
import sys

from delaycons.reports.load import builtin_path

# G_51 of the paper's leader network, position loop: two delays (1 s and 3/2 s) in one entry
CODE = """
import sys
import sympy as sp
from delaycons.analysis.symbolic import symbolic_model
from delaycons.reports.load import load_scenario
from delaycons.reports.maths import readable
model = symbolic_model(load_scenario(sys.argv[1]).network, which="w", leader=True)
print(sp.latex(readable(model.G[4, 0], model.p)))
"""


def test_readable_form_does_not_depend_on_the_string_hash():
    # the delay factors become symbols before factoring; numbered in the order of a set of
    # sympy atoms, they followed Python's string hash, and the printed signs with them
    path = str(builtin_path("paper-leader"))
    texts = set()
    for seed in ("0", "2"):           # these two printed different signs before
        env = dict(os.environ, PYTHONHASHSEED=seed)
        out = subprocess.run([sys.executable, "-c", CODE, path], capture_output=True, text=True, env=env, check=True)
        texts.add(out.stdout.strip())
    assert len(texts) == 1, texts
    assert texts.pop().startswith(r"\frac{p e^{- p} + e^{- p} + e^{- \frac{3 p}{2}}}")


def test_a_large_quasi_polynomial_is_kept_expanded_and_equal():
    # det M(p) of a complete 5-agent digraph with 20 distinct delays: 120 Leibniz terms, which
    # multivariate factoring took minutes over; readable returns it as it is
    import time

    import numpy as np
    import sympy as sp

    from delaycons.analysis.network import Network
    from delaycons.analysis.symbolic import delay_system_sympy
    from delaycons.reports.maths import FACTOR_MAX_TERMS, readable
    rng = np.random.default_rng(4)
    edges = [(i, j, float(rng.uniform(0.5, 2)), 1.0, float(rng.uniform(0.1, 2)))
             for i in range(1, 6) for j in range(1, 6) if i != j]
    M, _, p = delay_system_sympy(Network.from_edges(5, edges).system("w"))
    det = sp.expand(M.det(method="berkowitz"))
    assert len(sp.Add.make_args(det)) > FACTOR_MAX_TERMS
    t0 = time.perf_counter()
    out = readable(det, p)
    assert time.perf_counter() - t0 < 30          # minutes before; well under a second now
    assert out == det


def test_a_small_quasi_polynomial_is_still_factored():
    # the paper's leaderless network: (p + 1)^2 (p + 2)^2 ((p + 1)^2 - e^{-p}) style factors
    import sympy as sp

    from delaycons.analysis.symbolic import symbolic_model
    from delaycons.reports.load import load_scenario
    from delaycons.reports.maths import readable
    model = symbolic_model(load_scenario(builtin_path("paper-leaderless")).network, which="w")
    out = readable(model.det, model.p)
    assert isinstance(out, sp.Mul) and len(out.args) >= 2
