"""delaycons.threads.forked: a call in a forked child comes back as the call in the caller would,
its failures never cost the answer, and `analyze` derives its exact verdicts there without
importing sympy itself."""
import json
import os
import pickle
import signal
import subprocess
import sys
import time

import pytest

import numpy as np

from delaycons.analysis.generators import random_digraph
from delaycons.analysis.network import Network
from delaycons.analysis.summary import LimitVerdict, analyze_network
from delaycons.threads import THREADS_VARIABLE, forked


def _pid_and(x):
    return os.getpid(), {"twice": 2 * x, "list": [x] * 3}


def test_a_forked_call_returns_the_childs_value(monkeypatch):
    monkeypatch.setenv(THREADS_VARIABLE, "2")
    job = forked(_pid_and, 21)
    assert job.in_child
    pid, value = job.result()
    assert pid != os.getpid()                           # it ran in another process
    assert value == {"twice": 42, "list": [21, 21, 21]}


def test_one_thread_runs_the_call_in_the_caller(monkeypatch):
    monkeypatch.setenv(THREADS_VARIABLE, "1")
    job = forked(_pid_and, 1)
    assert not job.in_child
    assert job.result()[0] == os.getpid()


def _fails():
    raise ValueError("entry 3 is bad")


def test_the_childs_exception_is_raised_in_the_caller(monkeypatch):
    monkeypatch.setenv(THREADS_VARIABLE, "2")
    with pytest.raises(ValueError, match="entry 3 is bad"):
        forked(_fails).result()


def _dies_in_child(parent):
    if os.getpid() != parent:
        os.kill(os.getpid(), signal.SIGKILL)             # killed before it answers
    return "done here"


def _refuse():
    raise RuntimeError("this answer cannot be rebuilt")


class _Unreadable:
    # pickles, but cannot be unpickled (a plain object: tblib, which distributed installs,
    # makes exceptions of any signature picklable, so an exception would not do here)
    def __reduce__(self):
        return (_refuse, ())


def _answers_unreadably(parent):
    if os.getpid() != parent:
        return _Unreadable()
    return "done here"


@pytest.mark.parametrize("fn", [_dies_in_child, _answers_unreadably])
def test_a_child_without_a_readable_answer_costs_only_time(monkeypatch, fn):
    monkeypatch.setenv(THREADS_VARIABLE, "2")
    job = forked(fn, os.getpid())
    assert job.in_child
    assert job.result() == "done here"


def test_leaving_the_block_ends_a_child_not_collected(monkeypatch):
    monkeypatch.setenv(THREADS_VARIABLE, "2")
    t0 = time.perf_counter()
    with forked(time.sleep, 60) as job:
        pid = job._pid
        assert pid is not None
    assert time.perf_counter() - t0 < 10
    with pytest.raises(ChildProcessError):               # killed and reaped: no zombie left
        os.waitpid(pid, 0)


def test_ready_says_whether_the_answer_waits(monkeypatch):
    monkeypatch.setenv(THREADS_VARIABLE, "2")
    job = forked(time.sleep, 0.5)
    assert not job.ready()                               # still sleeping
    assert job.ready(30.0)                               # answered within the wait
    assert job.result() is None
    monkeypatch.setenv(THREADS_VARIABLE, "1")
    assert forked(time.sleep, 60).ready()                # no child: nothing to wait for


def test_the_observers_roots_come_from_a_child_equal_to_the_callers(monkeypatch):
    # where the second core is free (the report's in-process derivation) or the roots are dear,
    # analyze finds the observer's roots in a forked child beside the positions' roots: they are
    # the roots the caller finds itself, to the bit; with one thread there is no child, and
    # beside the derivation's child a cheap network gets none (a third process costs there)
    from delaycons.analysis import summary as summary_module
    from delaycons.analysis.spectrum import rightmost_roots
    net = random_digraph(6, rng=np.random.default_rng(8))
    jobs = []
    real = summary_module.forked

    def recording(fn, *args, **kwargs):
        jobs.append((fn, real(fn, *args, **kwargs)))
        return jobs[-1][1]
    monkeypatch.setattr(summary_module, "forked", recording)
    own = rightmost_roots(net.system("b"), k=6)
    for threads, light, child in (("2", False, True), ("1", False, False), ("2", True, None)):
        monkeypatch.setenv(THREADS_VARIABLE, threads)
        jobs.clear()
        got = analyze_network(net, k=6, verdicts_only=light).roots["b"]
        observer = [job for fn, job in jobs if fn is rightmost_roots]
        if child is None:
            assert not observer and summary_module._coupling_delay(net.system("b")) < summary_module.ROOTS_CHILD_AT
        else:
            assert len(observer) == 1 and observer[0].in_child == child
        np.testing.assert_array_equal(got.roots, own.roots)
        np.testing.assert_array_equal(got.multiplicities, own.multiplicities)
        assert got.validation.count == own.validation.count
    # strong links on long delays: a child beside the derivation's too
    strong = Network.from_edges(3, [(1, 2, 80.0, 120.0, 150.0), (2, 3, 60.0, 90.0, 40.0), (3, 1, 200.0, 50.0, 90.0)])
    assert summary_module._coupling_delay(strong.system("b")) >= summary_module.ROOTS_CHILD_AT
    monkeypatch.setenv(THREADS_VARIABLE, "2")
    jobs.clear()
    got = analyze_network(strong, k=4, verdicts_only=True).roots["b"]
    assert [job.in_child for fn, job in jobs if fn is rightmost_roots] == [True]
    np.testing.assert_array_equal(got.roots, rightmost_roots(strong.system("b"), k=4).roots)


def test_verdicts_only_judges_as_the_full_derivation(monkeypatch):
    monkeypatch.setenv(THREADS_VARIABLE, "2")
    # a random strongly connected digraph, and two rings that do not hear each other (no
    # spanning tree: the zero root is double and the derivation says there is no limit)
    two_rings = Network.from_edges(4, [(1, 2, 1.0, 0.5, 0.3), (2, 1, 2.0, 1.0, 0.7),
                                       (3, 4, 0.5, 1.5, 1.1), (4, 3, 1.0, 1.0, 0.2)])
    for net, tree in ((random_digraph(5, rng=np.random.default_rng(3)), True), (two_rings, False)):
        full = analyze_network(net, k=4)
        light = analyze_network(net, k=4, verdicts_only=True)
        assert [(c.claim, c.verdict) for c in light.claims] == [(c.claim, c.verdict) for c in full.claims]
        assert any(c.path == "symbolic" for c in light.claims) == tree
        for which in ("w", "b"):
            d, v = full.derivations[which], light.derivations[which]
            assert isinstance(v, LimitVerdict)
            assert (v.zero_root_simple, v.limit_matches_formula, v.graph_agrees, v.note) == \
                   (d.zero_root_simple, d.limit_matches_formula, d.graph_agrees, d.note)


CHILD = """
import json, sys
import numpy as np
import numpy as np

from delaycons.analysis.generators import random_digraph
from delaycons.analysis.network import Network
from delaycons.analysis.summary import analyze_network
s = analyze_network(random_digraph(4, rng=np.random.default_rng(2)), k=4, verdicts_only=True)
print(json.dumps({"sympy": "sympy" in sys.modules, "matches": s.symbolic_limit_matches}))
"""


@pytest.mark.parametrize("threads, sympy_here", [("2", False), ("1", True)])
def test_analyze_imports_sympy_only_where_the_derivation_runs(threads, sympy_here):
    env = {**os.environ, THREADS_VARIABLE: threads}
    out = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, check=True)
    assert json.loads(out.stdout) == {"sympy": sympy_here, "matches": True}


DERIVING_CHILD = """
import pickle, sys
import delaycons.command
for name in delaycons.command.WARM_MODULES:
    __import__(name)
from delaycons.analysis.verdicts import limit_verdicts
links = pickle.loads(sys.stdin.buffer.read())
verdicts = limit_verdicts(links)
loaded = sorted(m for m in ("scipy", "scipy.sparse", "networkx", "delaycons.analysis.graph",
                            "delaycons.analysis.network", "delaycons.analysis.system") if m in sys.modules)
sys.stdout.buffer.write(pickle.dumps((loaded, verdicts)))
"""


def test_the_exact_derivations_child_needs_neither_scipy_nor_the_graph_layer():
    # what analyze's warm child imports and reads (the links, as plain arrays) is enough for its
    # derivation: it loads no scipy and no graph layer, which would take 0.3-0.4 s of CPU from
    # the root computations beside it; its verdicts are the full derivation's
    from delaycons.analysis.symbolic import derived_limit
    from delaycons.analysis.verdicts import Links
    net = random_digraph(6, rng=np.random.default_rng(11))
    links = tuple(Links.of(net.system(w)) for w in "wb")
    out = subprocess.run([sys.executable, "-c", DERIVING_CHILD], input=pickle.dumps(links),
                         capture_output=True, check=True)
    loaded, verdicts = pickle.loads(out.stdout)
    assert loaded == []
    for which in "wb":
        d, v = derived_limit(net.system(which)), verdicts[which]
        assert (v.zero_root_simple, v.limit_matches_formula, v.graph_agrees, v.note) == \
               (d.zero_root_simple, d.limit_matches_formula, d.graph_agrees, d.note)
        assert v.zero_root_simple and v.limit_matches_formula and v.graph_agrees


def _pid_and_loaded(name):
    return os.getpid(), name in sys.modules


def _gone(pid) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def test_a_warm_child_loads_its_modules_before_the_call_and_answers_it(monkeypatch, tmp_path):
    # fork_warm() forks before the caller's imports; the child imports its modules meanwhile and
    # takes the first forked_warm() call, pickled to it; the second call is an ordinary fork
    from delaycons import threads
    monkeypatch.setenv(THREADS_VARIABLE, "2")
    (tmp_path / "warm_only_here.py").write_text("LOADED = True\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    threads.fork_warm(("warm_only_here", "no_such_module_here"))
    warm_pid = threads._WARM[0]
    job = threads.forked_warm(_pid_and_loaded, "warm_only_here")
    assert threads._WARM is None and job.in_child
    pid, loaded = job.result()
    assert pid == warm_pid != os.getpid() and loaded
    assert "warm_only_here" not in sys.modules and _gone(warm_pid)    # this process never imported it
    later = threads.forked_warm(_pid_and_loaded, "warm_only_here")
    pid, loaded = later.result()
    assert pid not in (warm_pid, os.getpid()) and not loaded
    # a failure in the warm child is raised here, as forked()'s are
    threads.fork_warm(())
    with pytest.raises(ZeroDivisionError):
        threads.forked_warm(divmod, 1, 0).result()


def test_an_unused_or_unfit_warm_child_ends_and_the_call_still_runs(monkeypatch):
    from delaycons import threads
    monkeypatch.setenv(THREADS_VARIABLE, "2")
    threads.fork_warm(())
    pid = threads._WARM[0]
    threads.release_warm()
    assert threads._WARM is None and _gone(pid)
    threads.release_warm()                                            # nothing left: a no-op
    # arguments that do not pickle: the warm child ends, and a plain fork does the call
    threads.fork_warm(())
    pid = threads._WARM[0]
    job = threads.forked_warm(lambda f: f(3), lambda x: (os.getpid(), x + 1))
    assert _gone(pid)
    child, value = job.result()
    assert value == 4 and child not in (pid, os.getpid())
    # on one thread no child is forked, and the call runs in the caller
    monkeypatch.setenv(THREADS_VARIABLE, "1")
    threads.fork_warm(())
    assert threads._WARM is None
    assert threads.forked_warm(_pid_and_loaded, "os").result() == (os.getpid(), True)


def _size(data):
    return len(data)


def test_a_warm_childs_call_does_not_wait_for_a_child_forked_after_it(monkeypatch, tmp_path):
    # a call larger than the pipe holds is still being sent when the parent forks another child
    # (the warm child is importing a module that takes a second), and that child keeps a copy of
    # the pipe's write end; the warm child reads the call by its length, so it answers without
    # waiting for that child to end
    from delaycons import threads
    monkeypatch.setenv(THREADS_VARIABLE, "2")
    (tmp_path / "slow_to_load.py").write_text("import time\ntime.sleep(1.0)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    threads.fork_warm(("slow_to_load",))
    job = threads.forked_warm(_size, b"x" * (4 << 20))
    sleeper = forked(time.sleep, 120)
    try:
        assert job.ready(timeout=30.0)
        assert job.result() == 4 << 20
        assert not sleeper.ready()
    finally:
        sleeper.cancel()


ENTRY = """
import json, sys
from delaycons import threads
taken = []
real = threads.forked_warm
def forked_warm(fn, *args, **kwargs):
    taken.append(threads._WARM is not None and threads._WARM[0])
    return real(fn, *args, **kwargs)
threads.forked_warm = forked_warm
from delaycons.command import main
status = main(["analyze", sys.argv[1], "--json"])
out = {"status": status, "taken": taken, "sympy": "sympy" in sys.modules, "left": threads._WARM}
print(json.dumps(out), file=sys.stderr)
"""


def test_the_analyze_command_hands_its_derivation_to_the_child_forked_before_its_imports(tmp_path):
    path = tmp_path / "ring.yaml"
    path.write_text("agents: 3\nedges:\n  - {to: 1, from: 3, w: 1.0, delay: 0.3}\n  - {to: 2, from: 1, w: 1.0, delay: 0.5}\n"
                    "  - {to: 3, from: 2, w: 2.0, delay: 0.2}\n")
    env = {**os.environ, THREADS_VARIABLE: "2"}
    done = subprocess.run([sys.executable, "-c", ENTRY, str(path)], env=env, capture_output=True, text=True)
    report = json.loads(done.stderr.strip().splitlines()[-1])
    assert report["status"] == 0 and report["sympy"] is False and report["left"] is None
    assert len(report["taken"]) == 1 and report["taken"][0] not in (False, 0)
    claims = json.loads(done.stdout)["claims"]
    exact = [c for c in claims if c["path"] == "symbolic"]
    assert len(exact) == 2 and all(c["passed"] for c in exact)
