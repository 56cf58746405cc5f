"""Ctrl-C stops a study promptly, whoever receives the SIGINT (the study process alone, or the
whole foreground process group as a terminal sends it), while its workers are busy: exit 130
within seconds, one line on stderr and no traceback, no worker left running, the finished rows
kept whole, and a rerun resuming to the table of an uninterrupted run.

The slow tasks come from a launcher of ``delaycons study`` (:data:`LAUNCHER`) whose worker calls
for tasks from :data:`FIRST_SLOW` on wait a minute after computing their rows; a plain rerun is
fast again, and the rows are the same, since the wait changes nothing in them. The uninterrupted
run and the local reruns go through ``run_study`` in this process, on a thread (no pool to start,
no figures), so the tables also cross-check rows computed by different engines."""
import os
import signal
import subprocess
import time
from concurrent.futures import ThreadPoolExecutor

import pytest
from _processes import children, running, started, still_running

from delaycons.reports.study import open_executor, read_study, run_study
from delaycons.reports.study.table import ResultsLog

#: six tasks, one per worker call
STUDY = """\
base: network.yaml
axes: {gain: [0.5, 1.0, 2.0]}
seeds: 2
compute: [check]
batch: 1
"""
TASKS = 6
#: the first task whose call is slow: the two before it are the rows an interrupt must keep
FIRST_SLOW = 2
#: how long a slow call waits (s), unless a file RELEASE appears beside the launcher first
SLOW_WAIT = 60.0
#: the exit must come within this many seconds of the SIGINT (a slow call alone takes SLOW_WAIT)
EXIT_WITHIN = 5.0

LAUNCHER = f"""\
import os
import sys
import time

from delaycons.reports.study import runner, worker

#: a file beside this one whose appearance ends the waits (read in every worker, even a remote one)
RELEASE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "RELEASE")


def slow_chunk(study, tasks):
    rows = worker.run_chunk(study, tasks)
    if max(t["task"] for t in tasks) >= {FIRST_SLOW}:
        end = time.monotonic() + {SLOW_WAIT}
        while time.monotonic() < end and not os.path.exists(RELEASE):
            time.sleep(0.05)
    return rows


if __name__ == "__main__":
    runner.run_chunk = slow_chunk          # pickled by reference: spawned workers import this file
    from delaycons.reports.cli import main
    sys.exit(main())
"""


@pytest.fixture
def slow_study(study_dir):
    """(study file, launcher) in a folder with network.yaml."""
    study = study_dir("study.yaml", STUDY)
    launcher = study_dir("slow_study.py", LAUNCHER)
    return study, launcher


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory, network_text):
    """results.csv of the study run whole."""
    folder = tmp_path_factory.mktemp("whole")
    (folder / "network.yaml").write_text(network_text)
    (folder / "study.yaml").write_text(STUDY)
    run = _run_here(folder / "study.yaml", folder / "out")
    assert run.computed == TASKS and run.failed == 0
    return (folder / "out" / "results.csv").read_bytes()


def _run_here(study, out, executor=None):
    """Run (or resume) the study file ``study`` into ``out`` from this process, on ``executor``
    (default: one thread)."""
    if executor is not None:
        return run_study(read_study(study), out, executor=executor, figures=False)
    with ThreadPoolExecutor(1) as thread:
        return run_study(read_study(study), out, executor=thread, figures=False)


def _wait_for_rows(proc, log, count, timeout=60.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        if log.exists() and log.read_bytes().count(b"\n") >= count:
            return
        time.sleep(0.02)
    assert proc.poll() is None, f"the study ended before it was interrupted: {proc.communicate()}"
    pytest.fail(f"no {count} rows in {timeout} s")


def _interrupt(proc, whom):
    """SIGINT to the study process alone, or to its process group; (status, stderr, seconds to exit)."""
    sent = time.monotonic()
    (os.killpg if whom == "group" else os.kill)(proc.pid, signal.SIGINT)
    try:
        _, err = proc.communicate(timeout=EXIT_WITHIN)
    except subprocess.TimeoutExpired:
        pytest.fail(f"the study was still running {EXIT_WITHIN} s after SIGINT to its {whom}")
    return proc.returncode, err, time.monotonic() - sent


def _interrupted_line(out, kept):
    return (f"delaycons: interrupted: {kept} of {TASKS} rows kept in {out / 'results.jsonl'}; "
            "rerun the same command to resume")


def _assert_rows_kept(out, kept):
    log = out / "results.jsonl"
    assert log.read_bytes().endswith(b"\n")                      # no line cut by the interrupt
    assert sorted(ResultsLog(log).read()) == list(range(kept))
    assert not (out / "results.csv").exists()                    # tables are written at the end only


@pytest.mark.parametrize("whom", ["process", "group"])
def test_ctrl_c_stops_a_local_study_with_busy_workers_and_a_rerun_resumes(slow_study, uninterrupted, whom):
    study, launcher = slow_study
    out = study.parent / "out"
    with started(launcher, "study", study, "--out", out, "--quiet", "--workers", 2, stderr=True) as proc:
        _wait_for_rows(proc, out / "results.jsonl", FIRST_SLOW)
        workers = children(proc.pid)          # the pool's workers (and multiprocessing's resource tracker)
        assert len(workers) >= 2 and all(running(p) for p in workers)
        code, err, seconds = _interrupt(proc, whom)
        print(f"SIGINT to the {whom}: exit {code} after {seconds:.2f} s")
        assert code == 130, err
        assert "Traceback" not in err and err.strip() == _interrupted_line(out, FIRST_SLOW)
        assert not still_running(workers), "a worker outlived the interrupted study"
    _assert_rows_kept(out, FIRST_SLOW)
    assert _run_here(study, out).computed == TASKS - FIRST_SLOW
    assert (out / "results.csv").read_bytes() == uninterrupted


def test_local_workers_ignore_sigint():
    # a Ctrl-C that a terminal sends to the whole process group reaches the workers too: only the
    # study process acts on it (a busy worker would otherwise abandon its call, an idle one die
    # with a traceback); the signal is ignored, no longer blocked, once the worker has started
    with open_executor("local", workers=1) as (executor, _):
        handler = executor.submit(signal.getsignal, signal.SIGINT).result()
        blocked = executor.submit(signal.pthread_sigmask, signal.SIG_BLOCK, ()).result()
    assert handler == signal.SIG_IGN and signal.SIGINT not in blocked


#: a pool whose workers, importing this file as spawn's ``__mp_main__`` before their initializer
#: runs, say so and wait: the window in which a SIGINT used to raise inside their imports
STARTING = """\
import os
import sys
import time

from delaycons.reports.study import open_executor

if __name__ == "__mp_main__":
    os.write(1, b"starting\\n")        # one write: the two workers' lines cannot interleave
    time.sleep(60)

if __name__ == "__main__":
    try:
        with open_executor("local", workers=2) as (executor, _):
            for _ in range(3):
                executor.submit(time.sleep, 60)
            time.sleep(60)
    except KeyboardInterrupt:
        sys.exit(130)
"""


def _proc(pid, name) -> bytes:
    with open(f"/proc/{pid}/{name}", "rb") as fh:
        return fh.read()


def _sigint_held_off(pid) -> bool:
    """Whether the process ``pid`` blocks or ignores SIGINT (the masks of its /proc status)."""
    masks = dict(line.split(b":\t", 1) for line in _proc(pid, "status").splitlines()
                 if line.startswith((b"SigBlk", b"SigIgn")))
    return bool((int(masks[b"SigBlk"], 16) | int(masks[b"SigIgn"], 16)) >> (signal.SIGINT - 1) & 1)


@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="reads signal masks from /proc")
def test_ctrl_c_while_the_workers_start_leaves_no_traceback(tmp_path):
    script = tmp_path / "starting.py"
    script.write_text(STARTING)
    with started(script, stderr=True) as proc:
        assert [proc.stdout.readline() for _ in range(2)] == ["starting\n"] * 2
        workers = children(proc.pid)
        starting = [p for p in workers if b"spawn_main" in _proc(p, "cmdline")]
        # whether a SIGINT now prints a traceback races with the pool ending the workers: look at
        # their masks instead, then send it
        assert len(starting) == 2 and all(_sigint_held_off(p) for p in starting)
        code, err, _ = _interrupt(proc, "group")
        assert code == 130 and "Traceback" not in err and "KeyboardInterrupt" not in err, err
        assert not still_running(workers)


def test_ctrl_c_stops_a_dask_study_cancels_its_calls_and_leaves_the_cluster_up(slow_study, uninterrupted):
    distributed = pytest.importorskip("distributed")
    study, launcher = slow_study
    out = study.parent / "out"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  host="127.0.0.1") as cluster:
        address = cluster.scheduler_address
        # the cluster is the user's: started apart, outside the study's process group
        with started(launcher, "study", study, "--out", out, "--quiet", "--scheduler", address, stderr=True) as proc:
            _wait_for_rows(proc, out / "results.jsonl", FIRST_SLOW)
            code, err, seconds = _interrupt(proc, "group")
            print(f"SIGINT to the group (Dask): exit {code} after {seconds:.2f} s")
            assert code == 130, err
            assert "Traceback" not in err and err.strip() == _interrupted_line(out, FIRST_SLOW)
        _assert_rows_kept(out, FIRST_SLOW)
        # the study's calls are gone from the scheduler; its workers are still there
        deadline = time.monotonic() + 10
        while cluster.scheduler.tasks and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not cluster.scheduler.tasks and len(cluster.scheduler.workers) == 2
        (launcher.parent / "RELEASE").touch()      # the calls that were running end their tasks
        # the same cluster takes the rerun
        with open_executor("dask", scheduler=address) as (executor, _):
            assert _run_here(study, out, executor).computed == TASKS - FIRST_SLOW
    assert (out / "results.csv").read_bytes() == uninterrupted
