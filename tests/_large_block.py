"""The path of blocks too large for Newton, played on a small block (a module, not a test file:
pytest does not collect it)."""
import numpy as np

from delaycons.analysis import generators


def large_block_path(monkeypatch, *, compact: bool = False):
    """The 100-agent benchmark network with its 94-state block sent down the path of blocks too
    large for Newton (shift-invert cover, iterative solves, threads); ``compact``: its complex
    shifts on the compact Krylov-Schur solver as well."""
    import delaycons.analysis.spectrum.collocation as collocation
    import delaycons.analysis.spectrum.krylov as krylov
    import delaycons.analysis.spectrum.roots as roots_module
    monkeypatch.setattr(roots_module, "ARG_DENSE_LIMIT", 50)
    monkeypatch.setattr(roots_module, "NEWTON_LIMIT", 50)
    monkeypatch.setattr(collocation, "DENSE_LU_LIMIT", 10)
    monkeypatch.setattr(collocation, "ITERATIVE_LIMIT", 50)
    monkeypatch.setattr(krylov, "ITERATIVE_LIMIT", 50)
    if compact:
        monkeypatch.setattr(collocation, "COMPACT_LIMIT", 50)
    return generators.random_digraph(100, degree=3, backbone=False, rng=np.random.default_rng(2024))
