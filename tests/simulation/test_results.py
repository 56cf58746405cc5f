"""SimulationResult (simulation.results): what it records, python-control and pandas views, and
save() writing its files as one set (refusals, umask, a kill -9 mid-write)."""
import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from _scenarios import di_ring_scenario
from delaycons.reports.load import builtin_path, load_scenario
from delaycons.files import MANIFEST, OutputFolderError
from delaycons.simulation import simulate
from delaycons.simulation.results import RUN_FILES, check_run_folder


@pytest.fixture(scope="module")
def run():
    sc = load_scenario(builtin_path("paper-leader"))
    return simulate(sc, duration=1.0, record_every=10)


def test_result_records_what_produced_it(run):
    st = run.settings
    assert (st.mode, st.step, st.substeps, st.history, st.interpolation, st.protocol) == \
           ("sampled", 0.005, 1, "zero", "exact", "paper")
    assert st.duration == pytest.approx(1.0) and st.record_every == 10 and st.divergence_bound > 0
    assert run.statistics.steps == 200 and run.statistics.wall_time > 0
    assert not hasattr(run, "vbar_predicted") and not hasattr(run, "decay_rate_predicted")
    assert run.leader_q.shape == (run.t.size, 2) and run.ahat.shape == (run.t.size, 6, 4)


def test_to_timeresponse_is_python_controls_layout(run):
    """python-control keeps time last: outputs (n_outputs, T), states (n_states, T), inputs (n_inputs, T)."""
    import control
    resp = run.to_timeresponse()
    assert isinstance(resp, control.TimeResponseData)
    T, n, m = run.q.shape
    assert resp.y.shape == (2 * n * m + m, T) and resp.u.shape == (n * m, T)
    assert resp.x.shape == (3 * n * m + n * 4, T)
    assert resp.output_labels[:3] == ["q[1,1]", "q[1,2]", "q[2,1]"] and resp.output_labels[-1] == "qL[2]"
    assert resp.input_labels[0] == "tau[1,1]" and "ahat[6,4]" in resp.state_labels
    np.testing.assert_array_equal(resp.time, run.t)
    np.testing.assert_array_equal(resp.y[resp.output_labels.index("qdot[4,2]")], run.qdot[:, 3, 1])
    np.testing.assert_array_equal(resp.u[resp.input_labels.index("tau[5,1]")], run.tau[:, 4, 0])


def test_to_dataframe_has_the_csv_columns(run):
    pd = pytest.importorskip("pandas")
    df = run.to_dataframe()
    assert isinstance(df, pd.DataFrame) and len(df) == run.t.size
    assert list(df.columns[:3]) == ["t", "q_1_1", "q_1_2"] and "ahat_6_4" in df and "qL_2" in df
    np.testing.assert_array_equal(df["v_3_2"].to_numpy(), run.v[:, 2, 1])


def test_to_dataframe_without_pandas_says_what_to_install(run, monkeypatch):
    monkeypatch.setitem(sys.modules, "pandas", None)
    with pytest.raises(ImportError, match=r"delaycons\[tables\]"):
        run.to_dataframe()


def test_save_writes_the_set(run, tmp_path):
    out = tmp_path / "run"
    written = run.save(out, summary={"velocity_error": 1.5})
    assert {p.name for p in written} == RUN_FILES and {p.name for p in out.iterdir()} == RUN_FILES | {MANIFEST}
    npz = np.load(out / "trajectories.npz")
    for name in ("t", "q", "qdot", "v", "tau", "ahat", "leader_q"):
        np.testing.assert_array_equal(npz[name], getattr(run, name))
    header = (out / "trajectories.csv").read_text().splitlines()[0].split(",")
    n, m, p = run.n, run.dof, run.ahat.shape[2]
    assert header[0] == "t" and header[1] == "q_1_1" and header[-1] == "qL_2"
    assert len(header) == 1 + 4 * n * m + n * p + m
    table = np.loadtxt(out / "trajectories.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(table[:, header.index("ahat_3_2")], run.ahat[:, 2, 1], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(table[:, header.index("qL_1")], run.leader_q[:, 0], rtol=1e-9)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["velocity_error"] == 1.5 and summary["settings"]["mode"] == "sampled"
    assert summary["statistics"]["steps"] == 200
    # the user's umask, not mkstemp's 0600
    umask = os.umask(0)
    os.umask(umask)
    for path in [out, *out.iterdir()]:
        expected = (0o777 if path.is_dir() else 0o666) & ~umask
        assert path.stat().st_mode & 0o777 == expected, path


def test_save_refuses_what_it_must_not_replace(run, tmp_path):
    out = tmp_path / "run"
    run.save(out)
    with pytest.raises(OutputFolderError, match="earlier simulation run; pass --force"):
        run.save(out)
    before = (out / "trajectories.npz").read_bytes()
    other = simulate(di_ring_scenario(mode="sampled", h=0.01, duration=0.5))
    other.save(out, force=True)
    assert (out / "trajectories.npz").read_bytes() != before
    (out / "notes.txt").write_text("mine")
    with pytest.raises(OutputFolderError, match="'notes.txt', which the earlier simulation run did not write"):
        run.save(out, force=True)
    assert (out / "notes.txt").read_text() == "mine"
    (out / "notes.txt").unlink()
    (out / "summary.json").write_text("{}")                  # an edited file is the user's now
    with pytest.raises(OutputFolderError, match="'summary.json' was changed"):
        run.save(out, force=True)
    file = tmp_path / "file"
    file.write_text("x")
    with pytest.raises(OutputFolderError, match="not a folder"):
        check_run_folder(file, force=True)
    empty = tmp_path / "empty"
    empty.mkdir()
    run.save(empty)                                        # an empty folder holds nothing to lose
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty", "file", "run"]   # no temporaries left


def test_kill_during_save_leaves_the_earlier_set_whole(run, tmp_path):
    """A process killed (SIGKILL) while writing the CSV of a new set: the folder still holds the
    earlier run's three files, untouched; the next save clears the dead process's temporaries."""
    out = tmp_path / "run"
    run.save(out)
    before = {name: (out / name).read_bytes() for name in RUN_FILES}
    ready = tmp_path / "ready"
    script = textwrap.dedent(f"""
        import sys, time, numpy as np
        sys.path.insert(0, {str(Path(__file__).resolve().parents[1])!r})
        from _scenarios import di_ring_scenario
        from delaycons.simulation import simulate
        run = simulate(di_ring_scenario(mode="sampled", h=0.01, duration=0.5))
        real = np.savetxt
        def stuck(fname, *args, **kwargs):
            with open(fname, "w") as fh:
                fh.write("t,q_1_1\\n0.0,")            # half a CSV
            open({str(ready)!r}, "w").close()
            time.sleep(60)
        np.savetxt = stuck
        run.save({str(out)!r}, force=True)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script])
    try:
        for _ in range(600):
            if ready.exists() or proc.poll() is not None:
                break
            import time
            time.sleep(0.05)
        assert ready.exists(), "the child never reached the CSV write"
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert {name: (out / name).read_bytes() for name in RUN_FILES} == before
    assert {p.name for p in out.iterdir()} == RUN_FILES | {MANIFEST}
    stale = [p for p in tmp_path.iterdir() if p.name.startswith(".run.building-")]
    assert stale                                            # the dead child's half-written set
    run.save(out, force=True)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".run.")]
