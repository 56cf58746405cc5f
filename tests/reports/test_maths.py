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
