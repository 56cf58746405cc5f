"""Running studies: identical tables on 1 and 2 local workers and on a real Dask cluster, resuming
after a kill, the folder's guards, and the command's outputs (``reference`` and ``run_local``: conftest)."""
import json
import os
import signal
import subprocess
import sys
import time

import pytest
from _processes import kill_and_wait, running, started

from delaycons.reports.cli import main
from delaycons.reports.study import StudyError, open_executor, read_study
from delaycons.reports.study.table import ResultsLog



def test_reference_table(reference):
    path, csv, run = reference
    assert len(run.rows) == 18 and run.failed == 0
    header = csv.decode().splitlines()[0].split(",")
    assert header[:7] == ["task", "point", "repeat", "seed", "delay_scale", "gain", "error"]
    for name in ("sigma_v", "vbar_1", "vbar_2", "spectral_abscissa_w", "spectral_abscissa_b", "velocity_error",
                 "position_spread", "decay_rate_simulated", "observer_error"):
        assert name in header
    assert [r["task"] for r in run.rows] == list(range(18))
    # random delays per task: the two seeds of a point differ, the same seed reproduces
    assert run.rows[0]["sigma_v"] != run.rows[1]["sigma_v"]
    # the paper's scheme converges whatever the delays (Theorem 1): every rightmost root in the LHP
    assert all(r["spectral_abscissa_w"] < 0 and r["spectral_abscissa_b"] < 0 for r in run.rows)


def test_two_workers_give_the_same_table(reference, tmp_path, run_local):
    path, csv, _ = reference
    run_local(read_study(path), tmp_path / "two", workers=2)
    assert (tmp_path / "two" / "results.csv").read_bytes() == csv
    import pyarrow.parquet as pq
    assert pq.read_table(tmp_path / "two" / "results.parquet").equals(
        pq.read_table(path.parent / "one" / "results.parquet"))


def test_resume_after_a_cut_log_gives_the_same_table(reference, tmp_path, run_local):
    path, csv, _ = reference
    spec = read_study(path)
    out = tmp_path / "cut"
    run_local(spec, out)
    log = out / "results.jsonl"
    lines = log.read_bytes().split(b"\n")
    # keep 7 rows and half of the 8th, as a kill inside a write leaves them
    log.write_bytes(b"\n".join(lines[:7]) + b"\n" + lines[7][: len(lines[7]) // 2])
    (out / "results.csv").unlink()
    run = run_local(spec, out)
    assert run.computed == 11 and (out / "results.csv").read_bytes() == csv
    assert len(ResultsLog(log).read()) == 18 and log.read_bytes().endswith(b"\n")


def test_killed_study_resumes_to_the_same_table(reference, tmp_path):
    path, csv, _ = reference
    out = tmp_path / "killed"
    # the same study in another folder, run on one worker so that the log grows while it is killed
    slow = tmp_path / "grid.yaml"
    slow.write_text(path.read_text())
    (tmp_path / "network.yaml").write_text((path.parent / "network.yaml").read_text())
    cmd = [sys.executable, "-m", "delaycons", "study", str(slow), "--out", str(out), "--workers", "1", "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        log = out / "results.jsonl"
        while time.monotonic() < deadline and proc.poll() is None:
            if log.exists() and log.read_bytes().count(b"\n") >= 4:
                break
            time.sleep(0.02)
        assert proc.poll() is None, "the study ended before it could be killed"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)        # the pool's worker, orphaned by the kill
        except ProcessLookupError:
            pass
    done = len(ResultsLog(out / "results.jsonl").read())
    assert 4 <= done < 18 and not (out / "results.csv").exists()
    code = main(["study", str(slow), "--out", str(out), "--workers", "2", "--quiet"])
    assert code == 0
    assert (out / "results.csv").read_bytes() == csv


def test_local_workers_leave_when_the_study_process_is_killed(tmp_path):
    # a study process holding a local pool whose worker is busy, killed by SIGKILL: nothing in it
    # can shut the pool down, so the worker must notice by itself (delaycons.processes.ORPHAN_POLL)
    script = tmp_path / "hold.py"
    script.write_text(
        "import os, sys, time\n"
        "from delaycons.reports.study import open_executor\n"
        "if __name__ == '__main__':\n"
        "    with open_executor('local', workers=1) as (ex, _):\n"
        "        print(ex.submit(os.getpid).result(), flush=True)\n"
        "        ex.submit(time.sleep, 600)\n"
        "        time.sleep(600)\n")
    with started(script) as proc:
        worker = int(proc.stdout.readline())
        assert running(worker)
        assert not kill_and_wait(proc, [worker]), "the worker outlived its study process"


def test_dask_cluster_gives_the_same_table(reference, tmp_path):
    distributed = pytest.importorskip("distributed")
    path, csv, _ = reference
    out = tmp_path / "dask"
    started = time.perf_counter()
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  host="127.0.0.1") as cluster:
        cmd = [sys.executable, "-m", "delaycons", "study", str(path), "--out", str(out),
               "--scheduler", cluster.scheduler_address, "--json", "--quiet"]
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        workers = len(cluster.workers)
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary["engine"] == {"engine": "dask", "scheduler": cluster.scheduler_address, "workers": workers}
    assert workers == 2 and summary["tasks"] == 18
    assert (out / "results.csv").read_bytes() == csv
    print(f"dask study: {time.perf_counter() - started:.1f} s with cluster start and stop")


def test_unreachable_scheduler_and_usage_errors(reference, tmp_path, capsys):
    pytest.importorskip("distributed")
    from delaycons.reports.study import EngineError
    with pytest.raises(EngineError, match="cannot reach the Dask scheduler at tcp://127.0.0.1:9"):
        with open_executor("dask", scheduler="tcp://127.0.0.1:9", timeout=1.0):
            pass
    with pytest.raises(EngineError, match="unknown engine 'mpi'"):
        open_executor("mpi")
    path, _, _ = reference
    code = main(["study", str(path), "--out", str(tmp_path / "x"), "--scheduler", "tcp://127.0.0.1:9",
                 "--workers", "2"])
    err = capsys.readouterr().err
    assert code == 2 and "--workers sizes the local process pool" in err and len(err.strip().splitlines()) == 1


def test_folder_guards(reference, tmp_path, run_local):
    path, _, _ = reference
    spec = read_study(path)
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    with pytest.raises(StudyError, match="holds files that are not a study's"):
        run_local(spec, foreign)
    other = read_study(path.parent / "grid.yaml")
    out = tmp_path / "s"
    run_local(other, out)
    changed = path.parent / "grid2.yaml"
    changed.write_text(path.read_text().replace("seed: 7", "seed: 8"))
    with pytest.raises(StudyError, match="holds the results of another study"):
        run_local(read_study(changed), out)
    # a second run into a folder in use is refused (the lock)
    import fcntl
    with open(out / ".lock", "a") as fh:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX)
        with pytest.raises(StudyError, match="in use by another study run"):
            run_local(other, out)


def test_cli_json_summary_figures_and_exit_1_on_a_failed_task(study_dir, capsys):
    path = study_dir("d.yaml", """\
    base: network.yaml
    axes: {gain: [1.0, 400.0]}
    seeds: 2
    compute: [check, simulate]
    """)
    out = study_dir.folder / "out"
    code = main(["study", str(path), "--out", str(out), "--json", "--workers", "1"])
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert code == 1 and summary["tasks"] == 4 and summary["failed"] == 2
    assert summary["errors"]["kinds"] == {"simulate: SimulationDiverged": 2}
    assert "velocity_error" in summary["quantities"] and summary["by_axis"]["gain"]["values"] == [1.0, 400.0]
    assert captured.err == ""                      # README: progress is off under --json
    assert json.loads((out / "study.json").read_text())["tasks"] == 4
    from PIL import Image
    for name in ("by_gain", "histograms"):
        assert (out / "figures" / f"{name}.svg").read_text().lstrip().startswith("<?xml")
        with Image.open(out / "figures" / f"{name}.png") as img:
            assert min(img.info["dpi"]) >= 149.9
    rows = (out / "results.csv").read_text().splitlines()
    assert len(rows) == 5 and "SimulationDiverged" in rows[3]
    # rerun: nothing left to compute, the same tables
    before = (out / "results.csv").read_bytes()
    assert main(["study", str(path), "--out", str(out)]) == 1
    captured = capsys.readouterr()
    assert "0 computed now, 4 from an earlier run" in captured.out
    assert "study: " in captured.err and "failed 2" in captured.err         # the bar: done, failed
    assert (out / "results.csv").read_bytes() == before


def test_local_workers_run_one_blas_thread():
    threadpoolctl = pytest.importorskip("threadpoolctl")
    with open_executor("local", workers=2) as (executor, engine):
        infos = [f.result() for f in [executor.submit(threadpoolctl.threadpool_info) for _ in range(2)]]
        env = executor.submit(os.getenv, "OPENBLAS_NUM_THREADS").result()
    assert engine == {"engine": "local", "workers": 2} and env == "1"
    blas = [lib for info in infos for lib in info if lib["user_api"] == "blas"]
    assert blas and all(lib["num_threads"] == 1 for lib in blas)
