"""The package's own threads (delaycons.threads, simulation.sparse): how many a process may use,
that one is forced inside a study task, and that the threaded kernels of a continuous run (the
row-split product of the links' plan, a split piece's two reads at once) give results
bit-identical to the same run on one thread."""
import threading

import numpy as np
import pytest
import scipy.sparse as sp

from delaycons.analysis.generators import random_digraph
from delaycons.simulation import DoubleIntegrator, Scenario, SimulationSettings, simulate, sparse, steppers
from delaycons.threads import THREADS_VARIABLE, beside, kernel_threads, one_kernel_thread


def test_kernel_threads_follow_the_variables_and_one_kernel_thread(monkeypatch):
    monkeypatch.setenv(THREADS_VARIABLE, "3")
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    assert kernel_threads() == 3                       # ours wins over OpenMP's
    monkeypatch.delenv(THREADS_VARIABLE)
    assert kernel_threads() == 1                       # a study's local worker sets OMP_NUM_THREADS=1
    monkeypatch.setenv(THREADS_VARIABLE, "many")
    assert kernel_threads() == 1
    monkeypatch.setenv(THREADS_VARIABLE, "4")
    with one_kernel_thread():
        assert kernel_threads() == 1
        # a helper thread runs in the caller's context: one thread there too
        assert beside(kernel_threads).result() == 1
    assert kernel_threads() == 4
    # a thread started without that context is not limited by it
    seen = []
    with one_kernel_thread():
        worker = threading.Thread(target=lambda: seen.append(kernel_threads()))
        worker.start()
        worker.join()
    assert seen == [4]


def test_beside_runs_on_a_helper_or_in_the_caller_when_no_helper_took_it(monkeypatch):
    import delaycons.threads as threads_module

    monkeypatch.setenv(THREADS_VARIABLE, "2")
    monkeypatch.setattr(threads_module, "_POOL_PID", None)     # a fresh pool: one helper thread
    main = threading.get_ident()
    started, release = threading.Event(), threading.Event()

    def held():
        started.set()
        release.wait(30)
        return threading.get_ident()
    busy = beside(held)
    assert started.wait(30)                        # a helper took it ...
    # ... so a second call finds no free helper, and its result() runs it here at once
    assert beside(threading.get_ident).result() == main
    release.set()
    assert busy.result() != main
    with pytest.raises(ZeroDivisionError):
        beside(lambda: 1 / 0).result()


@pytest.mark.parametrize("blocks", [2, 3, 8])
def test_row_split_product_is_bit_identical_to_the_whole_product(blocks):
    rng = np.random.default_rng(blocks)
    rows, cols, nnz = 3000, 5000, 40000
    # rows of very different lengths, some empty, so that the blocks' cuts are uneven
    r = np.sort(np.minimum(rows - 1, (rng.pareto(1.5, nnz) * 200).astype(int)))
    matrix = sp.csr_matrix((rng.normal(size=nnz), (r, rng.integers(0, cols, nnz))), shape=(rows, cols))
    x = rng.normal(size=cols)
    split = sparse.RowSplitProduct(matrix, blocks)
    assert len(split.blocks) == blocks and split.cut[0] == 0 and split.cut[-1] == rows
    assert np.all(np.diff(split.cut) >= 0)
    out = split(x)
    assert out.shape == (rows,) and np.array_equal(out, matrix @ x)


def test_product_splits_only_large_matrices_when_threads_are_allowed(monkeypatch):
    big = sp.random(2000, 2000, density=0.06, format="csr", random_state=0)       # 240,000 nonzeros
    small = sp.random(2000, 2000, density=0.01, format="csr", random_state=0)
    monkeypatch.setenv(THREADS_VARIABLE, "2")
    assert isinstance(sparse.product(big), sparse.RowSplitProduct)
    assert not isinstance(sparse.product(small), sparse.RowSplitProduct)
    monkeypatch.setenv(THREADS_VARIABLE, "1")
    assert not isinstance(sparse.product(big), sparse.RowSplitProduct)
    with one_kernel_thread():
        monkeypatch.setenv(THREADS_VARIABLE, "2")
        assert not isinstance(sparse.product(big), sparse.RowSplitProduct)


def _network_run(threads, monkeypatch):
    monkeypatch.setenv(THREADS_VARIABLE, str(threads))
    rng = np.random.default_rng(7)
    n = 60
    net = random_digraph(n, degree=3, delay=(0.2, 0.6), dof=1, rng=rng)
    sc = Scenario(network=net, models=(DoubleIntegrator(),) * n, q0=rng.uniform(-1, 1, (n, 1)),
                  qdot0=rng.uniform(-1, 1, (n, 1)),
                  simulation=SimulationSettings(duration=3.0, sample_period=0.05, mode="continuous"))
    return simulate(sc, record_every=1)


def test_threaded_continuous_run_equals_the_single_thread_run(monkeypatch):
    """With the thresholds lowered so that a small network takes both threaded paths, every
    recorded state equals the one-thread run's exactly (the threads change who computes, not
    what); the threaded run did split its products and read its split pieces concurrently,
    the one-thread run neither."""
    monkeypatch.setattr(sparse, "SPLIT_NONZEROS", 10)
    monkeypatch.setattr(steppers, "CONCURRENT_READS", 1)
    products, reads = [], []
    real_product, real_beside = sparse.RowSplitProduct.__call__, steppers.beside
    monkeypatch.setattr(sparse.RowSplitProduct, "__call__", lambda self, x: products.append(1) or real_product(self, x))
    monkeypatch.setattr(steppers, "beside", lambda *a, **kw: reads.append(1) or real_beside(*a, **kw))
    threaded = _network_run(2, monkeypatch)
    assert products and reads and threaded.statistics.split_steps > 0
    counts = len(products), len(reads)
    single = _network_run(1, monkeypatch)
    assert (len(products), len(reads)) == counts
    for name in ("q", "qdot", "v"):
        assert np.array_equal(getattr(threaded, name), getattr(single, name)), name
