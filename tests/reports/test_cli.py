"""The command line's exit codes and JSON keys, run in-process and once as a real console script."""
import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from delaycons.reports.cli import main
from delaycons.reports.load import builtin_path

CHECK_KEYS = {"agents", "spanning_tree", "root_agents", "gamma_w", "gamma_b", "laplacian_eigenvalues_w",
              "lemma1_w", "lemma1_b", "sigma_S", "sigma_v", "vbar", "consensus_velocity"}


def _run_json(capsys, argv):
    code = main(argv)
    out = capsys.readouterr().out
    return code, json.loads(out)


def test_check_paper_json(capsys):
    code, data = _run_json(capsys, ["check", str(builtin_path("paper-leaderless")), "--json"])
    assert code == 0 and CHECK_KEYS <= set(data)
    assert data["agents"] == 6 and data["spanning_tree"] and data["root_agents"] == [1, 2]
    assert "roots" not in data        # "roots" means characteristic roots, in `analyze`
    # the paper's v̄ = [0.4286, -0.2857] (Section V-A) from eq. (5)
    np.testing.assert_allclose(data["vbar"], [0.4286, -0.2857], atol=5e-5)
    assert all(data["lemma1_w"].values()) and len(data["laplacian_eigenvalues_w"]) == 6
    assert data["consensus_velocity"] == data["vbar"]
    assert "leader_spanning_tree" not in data


def test_check_leader_json(capsys):
    code, data = _run_json(capsys, ["check", str(builtin_path("paper-leader")), "--json"])
    assert code == 0 and data["leader_spanning_tree"] is True
    assert data["consensus_velocity"] == [1.5, 2.0]
    # eq. (5) of the follower graph is reported beside the leader's velocity
    assert data["vbar"] is not None and data["vbar"] != data["consensus_velocity"]


def test_check_json_keys_are_attribute_names(capsys):
    from delaycons.analysis.graph import check_network
    from delaycons.reports.load import load_scenario
    for name in ("paper-leaderless", "paper-leader"):
        sc = load_scenario(builtin_path(name))
        result = check_network(sc.network, sc.qdot0)
        data = result.to_dict()
        missing = [k for k in data if k not in ("scenario", "agents", "links", "dof", "explanation",
                                                 "sigma_S_uses", "vbar_uses", "lemma1_method")
                   and not hasattr(result, k)]
        assert not missing


def test_check_exit_1_without_spanning_tree(tmp_path, capsys):
    path = tmp_path / "split.yaml"
    path.write_text("agents: 4\nedges:\n  - {to: 1, from: 2, w: 1, delay: 0.1}\n  - {to: 3, from: 4, w: 1, delay: 0.1}\n")
    code, data = _run_json(capsys, ["check", str(path), "--json"])
    assert code == 1 and data["spanning_tree"] is False and data["gamma_w"] is None
    assert data["root_groups"] == [[2], [4]] and data["vbar"] is None


def test_leader_that_misses_agents_fails(tmp_path, capsys):
    path = tmp_path / "lead.yaml"
    path.write_text("agents: 3\ndof: 1\nedges:\n  - {to: 2, from: 1, w: 1, delay: 0.1}\n"
                    "leader: {velocity: [1.0], edges: [{to: 1, w: 1, delay: 0.2}]}\n")
    code, data = _run_json(capsys, ["check", str(path), "--json"])
    assert code == 1 and data["leader_spanning_tree"] is False and data["leader_unreached"] == [3]


def test_usage_errors_exit_2_in_one_line(capsys):
    # a bad command line is one line naming the argument, like every other bad input (argparse's
    # own error printed the usage block first)
    for argv, named in ((["check"], "check: the following arguments are required: FILE"),
                        (["frobnicate"], "invalid choice: 'frobnicate'"),
                        (["analyze", str(builtin_path("paper-leader")), "--roots", "0"], "argument --roots"),
                        (["margin", str(builtin_path("paper-leader")), "--beta", "nan"], "argument --beta")):
        assert main(argv) == 2
        err = capsys.readouterr().err.splitlines()
        assert len(err) == 1 and err[0].startswith("delaycons: error: ") and named in err[0], err
    assert main(["analyze", str(builtin_path("paper-leader")), "--roots", "0", "--json"]) == 2
    captured = capsys.readouterr()
    assert json.loads(captured.out)["error"]["type"] == "UsageError" and len(captured.err.splitlines()) == 1
    assert main(["check", "/no/such/file.yaml"]) == 2
    capsys.readouterr()
    # --roots has a documented ceiling: a million ran into a numerical failure (exit 1)
    assert main(["analyze", str(builtin_path("paper-leader")), "--roots", "1000000"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err == ["delaycons: error: analyze: argument --roots: must be at most 10,000, got 1000000 "
                   "(see delaycons analyze --help)"]
    with pytest.raises(SystemExit):
        main(["analyze", "--help"])
    assert "at most 10,000" in capsys.readouterr().out
    assert main(["check", ""]) == 2 and capsys.readouterr().err.strip() == "delaycons: error: the file name is empty"
    with pytest.raises(SystemExit) as info:          # --help still prints the usage and exits 0
        main(["check", "--help"])
    assert info.value.code == 0 and "usage: delaycons check" in capsys.readouterr().out


def test_scenarios_list_and_export(tmp_path, capsys):
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    assert "paper-leaderless" in out and "paper-leader" in out
    dest = tmp_path / "mine.yaml"
    assert main(["scenarios", "paper-leader", "--out", str(dest)]) == 0
    assert dest.read_text() == builtin_path("paper-leader").read_text()
    dest.write_text("keep me")
    assert main(["scenarios", "paper-leader", "--out", str(dest)]) == 2  # never a lost file
    assert dest.read_text() == "keep me"
    capsys.readouterr()
    assert main(["check", str(tmp_path / "nothing.yaml")]) == 2


def test_an_unknown_scenario_name_lists_the_built_in_ones(capsys):
    # listing needs no NAME, but None is not a name to offer
    assert main(["scenarios", "paper"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "'paper-leaderless', 'paper-leader', 'real-links')" in err
    assert "None" not in err
    assert main(["scenarios"]) == 0


def test_simulate_json_and_files(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["simulate", str(builtin_path("paper-leaderless")), "--json", "--quiet", "--duration", "2",
                 "--out", str(out)])
    data = json.loads(capsys.readouterr().out)
    assert code == 0
    for key in ("final_velocity", "vbar_predicted", "velocity_error", "position_spread", "leader_tracking_error",
                "decay_rate_simulated", "decay_rate_predicted"):
        assert key in data
    assert data["settings"]["mode"] == "sampled" and data["statistics"]["steps"] == 400
    assert np.shape(data["final_velocity"]) == (6, 2) and data["leader_tracking_error"] is None
    npz = np.load(out / "trajectories.npz")
    assert npz["q"].shape[1:] == (6, 2) and npz["t"][-1] == pytest.approx(2.0)
    csv = np.loadtxt(out / "trajectories.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(csv[:, 0], npz["t"])
    np.testing.assert_allclose(csv[-1, 1:3], npz["q"][-1, 0], rtol=1e-9)
    assert json.loads((out / "summary.json").read_text())["velocity_error"] == data["velocity_error"]


def test_simulate_out_never_replaces_without_force(tmp_path, capsys):
    """An earlier run is replaced only with --force; a folder holding anything else never (exit 2,
    before the simulation, nothing touched)."""
    out = tmp_path / "run"
    args = ["simulate", str(builtin_path("paper-leaderless")), "--quiet", "--duration", "0.5", "--out", str(out)]
    assert main(args) == 0
    first = (out / "trajectories.npz").read_bytes()
    capsys.readouterr()
    assert main(args) == 2
    assert "earlier simulation run" in capsys.readouterr().err and (out / "trajectories.npz").read_bytes() == first
    assert main(args[:-2] + ["--duration", "0.25", "--out", str(out), "--force"]) == 0
    assert np.load(out / "trajectories.npz")["t"][-1] == pytest.approx(0.25)
    (out / "mine.txt").write_text("keep")
    capsys.readouterr()
    assert main(args + ["--force"]) == 2
    assert "did not write" in capsys.readouterr().err and (out / "mine.txt").read_text() == "keep"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_simulate_bad_step_exit_2(capsys):
    assert main(["simulate", str(builtin_path("paper-leaderless")), "--quiet", "--mode", "continuous",
                 "--sample-period", "1.0", "--duration", "2"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.startswith("delaycons: error:")


def test_continuous_step_beyond_the_shortest_delay_is_one_line_before_any_warning(tmp_path, capsys):
    # no spanning tree (agent 3 hears nobody): the "simulating anyway" warning used to come first
    path = tmp_path / "short.yaml"
    path.write_text("agents: 3\ndof: 1\nmodel: {kind: double_integrator}\nedges:\n"
                    "  - {to: 1, from: 2, w: 1.0, b: 1.0, delay: 0.001}\n"
                    "  - {to: 2, from: 1, w: 1.0, b: 1.0, delay: 0.5}\n"
                    "simulation: {duration: 2, mode: continuous, sample_period: 0.01}\n")
    assert main(["simulate", str(path)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("delaycons: error:")
    assert "simulation.sample_period = 0.01 s" in err[0] and "(link 2 -> 1)" in err[0]
    assert main(["simulate", str(path), "--sample-period", "0.002"]) == 2
    assert "--sample-period = 0.002 s" in capsys.readouterr().err
    # the stepper's rule counts leader links too, and so does this check
    path.write_text("agents: 3\ndof: 1\nmodel: {kind: double_integrator}\nedges:\n"
                    "  - {to: 2, from: 1, w: 1.0, b: 1.0, delay: 0.5}\n"
                    "leader: {position: [0.0], velocity: [1.0], edges: [{to: 1, w: 1.0, b: 1.0, delay: 0.001}]}\n"
                    "simulation: {duration: 2, mode: continuous, sample_period: 0.01}\n")
    assert main(["simulate", str(path)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "(leader link 0 -> 1)" in err[0], err


@pytest.mark.parametrize("argv, named", [(["--duration", "2", "--sample-period", "5"], "--sample-period = 5 s"),
                                          (["--duration", "0.001"], "--duration = 0.001 s"),
                                          (["--protocol", "first-order", "--duration", "0.001"], "--duration = 0.001 s")])
def test_a_duration_shorter_than_one_step_is_refused_as_in_the_file(tmp_path, capsys, argv, named):
    # the file refuses simulation.sample_period > simulation.duration; the same values given on
    # the command line ran one whole step instead (5 s asked 2 s, 0.005 s asked 0.001 s)
    path = tmp_path / "ring.yaml"
    path.write_text("agents: 3\nedges:\n  - {to: 1, from: 3, w: 1.0, delay: 0.3}\n"
                    "  - {to: 2, from: 1, w: 1.0, delay: 0.5}\n  - {to: 3, from: 2, w: 1.0, delay: 0.2}\n"
                    "initial: {q: [[0.0], [1.0], [2.0]], qdot: [[1.0], [0.0], [-1.0]]}\n"
                    "simulation: {duration: 2.0, sample_period: 0.005}\n")
    assert main(["simulate", str(path), "--quiet", "--json", *argv]) == 2
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("delaycons: error:") and named in err[0], err
    assert json.loads(captured.out)["error"]["kind"] == "error"
    assert main(["simulate", str(path), "--quiet", "--duration", "0.005"]) == 0      # one whole step is fine
    assert "0.005 s simulated" in capsys.readouterr().out


@pytest.mark.parametrize("argv, file_duration, named", [
    (["--duration", "1e6"], "2.0", "--duration = 1e+06 s at simulation.sample_period = 0.005 s"),
    (["--sample-period", "1e-6"], "100.0", "simulation.duration = 100 s at --sample-period = 1e-06 s"),
    ([], "1e6", "simulation.duration = 1e+06 s at simulation.sample_period = 0.005 s")])
def test_a_run_of_too_many_steps_names_its_duration_and_step(tmp_path, capsys, argv, file_duration, named):
    # the limit of 1e7 steps was stated with the numbers alone, naming neither the file's entries
    # nor the options they came from
    path = tmp_path / "ring.yaml"
    path.write_text("agents: 3\nedges:\n  - {to: 1, from: 3, w: 1.0, delay: 0.3}\n"
                    "  - {to: 2, from: 1, w: 1.0, delay: 0.5}\n  - {to: 3, from: 2, w: 1.0, delay: 0.2}\n"
                    "initial: {q: [[0.0], [1.0], [2.0]], qdot: [[1.0], [0.0], [-1.0]]}\n"
                    f"simulation: {{duration: {file_duration}, sample_period: 0.005}}\n")
    assert main(["simulate", str(path), "--quiet", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and named in err[0] and "more than the 1e+07" in err[0], err


def test_simulate_runs_and_writes_but_exits_1_when_the_graph_conditions_fail(tmp_path, capsys):
    # agents {1, 2} and {3, 4} hear only each other: no spanning tree, so no consensus is claimed
    # (the paper's scheme, and the baseline, whose closed loop keeps two zero roots)
    edges = "".join(f"  - {{to: {i}, from: {j}, w: 1.0, b: 1.0, delay: 0.2}}\n" for i, j in ((1, 2), (2, 1), (3, 4), (4, 3)))
    path = tmp_path / "pairs.yaml"
    path.write_text(f"agents: 4\ndof: 1\nmodel: {{kind: double_integrator}}\nedges:\n{edges}"
                    "simulation: {duration: 1, sample_period: 0.01}\n")
    assert main(["simulate", str(path), "--quiet", "--out", str(tmp_path / "run")]) == 1
    assert "the graph conditions do not hold" in capsys.readouterr().err
    assert (tmp_path / "run" / "summary.json").is_file()
    assert main(["simulate", str(path), "--quiet", "--json", "--protocol", "first-order"]) == 1
    assert json.loads(capsys.readouterr().out)["consensus_predicted"] is False
    # one more link from 2 to 3 gives a spanning tree rooted at {1, 2}: both exit 0
    path.write_text(path.read_text().replace("edges:\n", "edges:\n  - {to: 3, from: 2, w: 1.0, b: 1.0, delay: 0.2}\n"))
    assert main(["simulate", str(path), "--quiet"]) == 0
    assert main(["simulate", str(path), "--quiet", "--protocol", "first-order"]) == 0


def test_analyze_a_ring_on_delays_of_days(tmp_path, capsys):
    # delays of 1e6 s: the roots next to the axis are 5e-18 left of it. analyze ran for minutes,
    # then its count along the axis met a root at rounding level; every claim holds (the paper's
    # scheme is delay independent), and the roots print with their digits, not as 0.0000
    path = tmp_path / "days.yaml"
    path.write_text("agents: 2\ndof: 1\nmodel: {kind: double_integrator}\nedges:\n"
                    "  - {to: 1, from: 2, w: 1.0, b: 1.0, delay: 1e6}\n  - {to: 2, from: 1, w: 1.0, b: 1.0, delay: 1e6}\n")
    assert main(["analyze", str(path)]) == 0
    out = capsys.readouterr().out
    assert "every claim checks: yes" in out and "-4.93e-18+3.14e-06j" in out


def test_memory_refusal_names_the_link_with_the_longest_delay(tmp_path, capsys, monkeypatch):
    # 50 s of delay over 5 ms steps on a 60 s run: ~1.4 MB of buffers against a budget of 200 kB
    monkeypatch.setenv("DELAYCONS_MEMORY_LIMIT", "200000")
    path = tmp_path / "far.yaml"
    path.write_text("agents: 2\ndof: 1\nmodel: {kind: double_integrator}\nedges:\n"
                    "  - {to: 1, from: 2, w: 1.0, b: 1.0, delay: 50}\n  - {to: 2, from: 1, w: 1.0, b: 1.0, delay: 0.5}\n")
    assert main(["simulate", str(path), "--quiet", "--duration", "60"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "the longest delay, 50 s on link 2 -> 1," in err[0], err
    # a baseline's prediction on long delays can take long (on 1e6 s: 90 s for a cloud of roots
    # right of the axis) before the same refusal: the buffers are checked first
    import delaycons.analysis.spectrum as spectrum
    monkeypatch.setattr(spectrum, "rightmost_roots", lambda *a, **k: pytest.fail("predicted before the refusal"))
    assert main(["simulate", str(path), "--quiet", "--duration", "60", "--protocol", "second-order"]) == 2
    assert "the delay buffers need" in capsys.readouterr().err
    # a run shorter than the delay keeps only the run (the link delivers its history throughout): 2 s fit
    monkeypatch.undo()
    monkeypatch.setenv("DELAYCONS_MEMORY_LIMIT", "200000")
    assert main(["simulate", str(path), "--quiet", "--duration", "2"]) == 0


def test_a_baseline_diverging_as_its_closed_loop_predicts_says_so(tmp_path, capsys):
    # K3 with w = 10 under the first-order law at twice its delay margin T* = pi / 60 s (Olfati-Saber
    # & Murray): the closed loop has roots in the right half plane, so the run must diverge, and
    # the message blamed the step, the gains or the adaptation of eq. (11) instead
    delay = 2.0 * np.pi / 60.0
    edges = "".join(f"  - {{to: {i}, from: {j}, w: 10.0, b: 10.0, delay: {delay!r}}}\n"
                    for i in (1, 2, 3) for j in (1, 2, 3) if i != j)
    path = tmp_path / "k3.yaml"
    path.write_text(f"agents: 3\ndof: 1\nmodel: {{kind: double_integrator}}\nedges:\n{edges}"
                    "initial: {q: [[0], [1], [2]], qdot: [[1], [0], [0]]}\n"
                    "simulation: {duration: 10, sample_period: 0.005}\n")
    assert main(["simulate", str(path), "--protocol", "first-order", "--quiet"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "numerical failure (SimulationDiverged)" in err[0]
    assert "as predicted" in err[0] and "spectral abscissa" in err[0] and "smaller step" not in err[0]


@pytest.mark.parametrize("fraction, warned", [(0.97, True), (0.5, False)])
def test_sampled_baseline_near_its_margin_warns_of_the_samples_delay(tmp_path, capsys, fraction, warned):
    # K3 with w = 10 under the first-order law: T* = pi / (2 lambda_max) = pi / 60 s (Olfati-Saber &
    # Murray). At 0.97 T* the 5 ms sample's extra half step of delay passes T*, so the sampled run
    # may diverge though the model predicts consensus; at 0.5 T* it does not
    delay = fraction * np.pi / 60.0
    edges = "".join(f"  - {{to: {i}, from: {j}, w: 10.0, b: 10.0, delay: {delay!r}}}\n"
                    for i in (1, 2, 3) for j in (1, 2, 3) if i != j)
    path = tmp_path / "k3.yaml"
    path.write_text(f"agents: 3\ndof: 1\nmodel: {{kind: double_integrator}}\nedges:\n{edges}"
                    "initial: {q: [[0], [1], [2]], qdot: [[1], [0], [0]]}\nprotocol: {kind: first-order}\n"
                    "simulation: {duration: 1, sample_period: 0.005}\n")
    main(["simulate", str(path), "--quiet"])
    err = capsys.readouterr().err
    assert ("delaycons: warning: every delay 0.0025 s longer" in err) is warned, err
    assert main(["simulate", str(path), "--quiet", "--mode", "continuous"]) == 0
    assert "warning" not in capsys.readouterr().err


@pytest.mark.skipif(shutil.which("delaycons") is None, reason="console script not installed")
def test_console_script_json_is_the_only_stdout():
    proc = subprocess.run(["delaycons", "check", str(builtin_path("paper-leader")), "--json"],
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 0
    assert json.loads(proc.stdout)["agents"] == 6


def test_module_entry_point_bad_file():
    proc = subprocess.run([sys.executable, "-m", "delaycons.reports.cli", "check", "/no/such.yaml"], capture_output=True,
                          text=True, check=False)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr and "no such file" in proc.stderr


def test_json_failure_is_one_object_on_stdout(tmp_path, capsys):
    missing = tmp_path / "absent.yaml"
    assert main(["check", str(missing), "--json"]) == 2
    captured = capsys.readouterr()
    data = json.loads(captured.out)
    assert data["error"]["type"] == "ScenarioError" and "no such file" in data["error"]["message"]
    assert captured.err.count("\n") == 1 and "absent.yaml" in captured.err


def test_check_json_into_a_full_device_is_one_line_and_status_2():
    proc = subprocess.run([sys.executable, "-m", "delaycons", "check", str(builtin_path("paper-leader")), "--json"],
                          stdout=open("/dev/full", "w"), stderr=subprocess.PIPE, text=True)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "No space left" in proc.stderr and "Traceback" not in proc.stderr


def test_scenarios_out_never_follows_a_symlink_and_needs_a_parent(tmp_path, capsys):
    target = tmp_path / "elsewhere.yaml"
    link = tmp_path / "link.yaml"
    link.symlink_to(target)
    assert main(["scenarios", "paper-leader", "--out", str(link), "--force"]) == 2
    assert not target.exists() and "symbolic link" in capsys.readouterr().err
    assert main(["scenarios", "paper-leader", "--out", str(tmp_path / "no" / "such" / "x.yaml")]) == 2
    assert "does not exist" in capsys.readouterr().err
    out = tmp_path / "t.yaml"
    assert main(["scenarios", "paper-leader", "--out", str(out)]) == 0
    assert out.read_text() == builtin_path("paper-leader").read_text()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []   # no temporary left


def test_an_interrupted_command_exits_130_not_as_bad_input(tmp_path, capsys, monkeypatch):
    # Ctrl-C exited with 2, the status of bad input, so a script could not tell a stopped run from
    # a wrong file; 130 = 128 + SIGINT is what shells report for it
    from delaycons.reports import cli

    def stopped(args):
        raise KeyboardInterrupt
    monkeypatch.setattr(cli, "cmd_check", stopped)
    path = tmp_path / "ring.yaml"
    path.write_text("agents: 2\nedges:\n  - {to: 1, from: 2, w: 1.0, delay: 0.3}\n  - {to: 2, from: 1, w: 1.0, delay: 0.3}\n")
    assert cli.main(["check", str(path)]) == cli.EXIT_INTERRUPTED == 130
    assert capsys.readouterr().err.strip() == "delaycons: interrupted"


def test_a_ctrl_c_while_the_command_line_loads_exits_130_without_a_traceback(tmp_path):
    """The script's entry point (delaycons.command) imports the command line inside a guard: an
    interrupt in that import (made deterministic here by a finder that raises it when
    delaycons.reports.cli is looked up) ends with the command's one line and status 130."""
    import subprocess
    import sys

    script = (
        "import sys\n"
        "class Stop:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name == 'delaycons.reports.cli':\n"
        "            raise KeyboardInterrupt\n"
        "sys.meta_path.insert(0, Stop())\n"
        "from delaycons.command import main\n"
        "sys.exit(main(['check', 'x.yaml']))\n")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=tmp_path, timeout=60)
    assert done.returncode == 130 and done.stdout == ""
    assert done.stderr.strip() == "delaycons: interrupted"
    from delaycons import command
    from delaycons.reports import cli
    assert command.EXIT_INTERRUPTED == cli.EXIT_INTERRUPTED


def test_the_entry_point_leaves_what_is_alive_to_the_exit_untraced(tmp_path):
    # a command is the process's last act: the objects alive at its end are frozen out of the
    # garbage collector, so that the interpreter's exit does not trace all of numpy's, scipy's
    # and networkx's once more (0.1-0.2 s of a command that takes 1.5 s); the command's output
    # and status are what they were
    import subprocess
    import sys

    script = ("import gc, sys\n"
              "from delaycons.command import main\n"
              "status = main(['scenarios'])\n"
              "print('frozen', gc.get_freeze_count(), file=sys.stderr)\n"
              "sys.exit(status)\n")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert done.returncode == 0 and "paper-leaderless" in done.stdout
    frozen = int(done.stderr.split("frozen")[-1])
    assert frozen > 10_000


def test_the_entry_point_loads_openblas_without_its_thread_pools(tmp_path):
    # every command runs with one BLAS thread, so the script tells OpenBLAS before numpy loads it
    # (the pools of its two libraries would spin on the cores a command's children want); a
    # value the caller set stands
    import json
    import os
    import subprocess
    import sys

    script = ("import json, os, sys\n"
              "from delaycons.command import main\n"
              "status = main(['scenarios'])\n"
              "from threadpoolctl import threadpool_info\n"
              "print(json.dumps([os.environ.get('OPENBLAS_NUM_THREADS'), sorted(lib['num_threads'] for lib in\n"
              "      threadpool_info() if lib['internal_api'] == 'openblas')]), file=sys.stderr)\n"
              "sys.exit(status)\n")

    def run(**env):
        base = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")}
        done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=tmp_path,
                              timeout=120, env={**base, **env})
        assert done.returncode == 0, done.stderr
        return json.loads(done.stderr.strip().splitlines()[-1])

    variable, threads = run()
    assert variable == "1" and threads and set(threads) == {1}
    variable, threads = run(OPENBLAS_NUM_THREADS="2")
    assert variable == "2"
    if (os.cpu_count() or 1) >= 2:
        assert set(threads) == {2}


def test_the_script_and_python_m_run_the_guarded_entry_point():
    import pathlib
    import tomllib

    root = pathlib.Path(__file__).resolve().parents[2]
    scripts = tomllib.loads((root / "pyproject.toml").read_text())["project"]["scripts"]
    assert scripts == {"delaycons": "delaycons.command:main"}
    assert "from delaycons.command import main" in (root / "delaycons" / "__main__.py").read_text()


def test_a_command_runs_under_one_blas_thread(monkeypatch, capsys):
    # the whole command holds OpenBLAS to one thread (delaycons.threads): seen from inside the
    # check, undone after it
    from threadpoolctl import threadpool_info

    import delaycons.reports.cli as cli

    def blas_threads():
        return {lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"}

    seen = []
    original = cli.check_network

    def check_network(*args, **kwargs):
        seen.append(blas_threads())
        return original(*args, **kwargs)

    monkeypatch.setattr(cli, "check_network", check_network)
    before = blas_threads()
    assert main(["check", str(builtin_path("paper-leaderless")), "--json"]) == 0
    assert seen == [{1}] and blas_threads() == before
    capsys.readouterr()


@pytest.mark.parametrize("command", [["study", "STUDY"], ["chart", "FILE", "--x", "delay-scale:0:2:3", "--y", "gain:0.5:2:3"],
                                     ["report", "FILE"], ["simulate", "FILE"]])
def test_an_empty_out_is_refused_not_taken_for_the_working_folder(tmp_path, capsys, monkeypatch, command):
    # Path("") is ".": the study and the report then refused "." as a folder of other files,
    # naming neither --out nor what was given
    monkeypatch.chdir(tmp_path)
    argv = [str(builtin_path("paper-leaderless")) if a in ("FILE", "STUDY") else a for a in command]
    as_json = command[0] != "report"           # report has no --json
    assert main([*argv, "--out", "", *(["--json"] if as_json else [])]) == 2
    captured = capsys.readouterr()
    assert captured.err.strip().splitlines() == [
        f"delaycons: error: {command[0]}: argument --out: must name a folder, got '' (see delaycons {command[0]} --help)"]
    assert json.loads(captured.out)["error"]["kind"] == "error" if as_json else captured.out == ""
    assert list(tmp_path.iterdir()) == []


def _ring3(delay=0.5, **extra):
    return {"agents": 3, "dof": 1, "edges": [{"to": i, "from": i % 3 + 1, "w": 1.0, "b": 1.5, "delay": delay}
                                             for i in (1, 2, 3)], **extra}


def _fast_leader():
    import yaml
    doc = yaml.safe_load(builtin_path("paper-leader").read_text())
    doc["leader"]["velocity"] = [1e100, 1e100]
    return doc


@pytest.mark.parametrize("command, doc, argv, code, named", [
    # overflow while diverging: the divergence test names it; numpy's overflow warnings repeated it
    ("simulate", _ring3(controller={"k": 1e100}, initial={"qdot": [[1.0], [0.0], [0.0]]}), ["--quiet", "--duration", "1"],
     1, "SimulationDiverged"),
    ("simulate", _fast_leader(), ["--quiet", "--duration", "1"], 1, "SimulationDiverged"),
    # a leader weight of 1e-100 puts a root at p = 0 to rounding: scipy warned of the singular LU
    # (the right-half-plane count of the ring's closed form finds it within its error of the axis)
    ("analyze", _ring3(leader={"velocity": [1.0], "edges": [{"to": 1, "w": 1e-100, "b": 1.5, "delay": 0.5}]}),
     [], 1, "ArgumentCountError"),
    # one long delay on every link: the Lambert-W branches were enumerated without end
    ("analyze", _ring3(delay=1e100), [], 1, "LambertBranchError"),
    ("analyze", _ring3(delay=1e9), [], 1, "LambertBranchError"),
    ("simulate", _ring3(delay=1e100), ["--quiet"], 2, "the delay buffers need"),
    # two long delays on a 4-ring: an overflowed eigenvector reached Newton's normalisation
    ("simulate", {"agents": 4, "dof": 1, "initial": {"qdot": [[1], [0], [0], [2]]},
                  "edges": [{"to": i, "from": i % 4 + 1, "w": 1.0, "b": 1.5, "delay": 0.5 if i < 3 else 1e100}
                            for i in (1, 2, 3, 4)]}, ["--quiet"], 2, "the delay buffers need"),
    ("check", _ring3(delay=1e100), [], 0, None),
    ("margin", _ring3(delay=1e100), [], 0, None),
])
def test_numbers_at_the_loader_limits_give_one_line_and_no_warning(tmp_path, command, doc, argv, code, named):
    """Weights, gains and delays at the loader's limits (1e-100, 1e100) end in a verdict or one
    named line within a bounded time, with no numpy or scipy warning text on stderr (run as the
    user runs it: warnings are printed, not collected by pytest)."""
    path = tmp_path / "limits.json"
    path.write_text(json.dumps(doc))
    proc = subprocess.run([sys.executable, "-m", "delaycons", command, str(path), *argv], capture_output=True,
                          text=True, check=False, timeout=120)
    assert proc.returncode == code, proc.stderr
    lines = proc.stderr.splitlines()
    assert "Warning" not in proc.stderr and len(lines) == (0 if named is None else 1), proc.stderr
    if named is not None:
        assert named in lines[0]


def test_check_gives_the_consensus_velocity_of_the_files_history(tmp_path, capsys):
    """With history: constant the runs reach eq. (5)'s conserved quantity started by the history
    (simulate's vbar_predicted), not v̄ of eq. (5): check's consensus_velocity says so; vbar stays
    eq. (5)'s."""
    text = ("agents: 2\nmodel: {kind: double_integrator}\nedges:\n"
            "  - {to: 1, from: 2, w: 1.0, b: 2.0, delay: 0.3}\n  - {to: 2, from: 1, w: 1.0, b: 1.0, delay: 0.7}\n"
            "initial: {q: [[0.0], [1.0]], qdot: [[1.0], [0.0]]}\n"
            "simulation: {duration: 40, mode: continuous, sample_period: 0.01, history: %s}\n")
    out = {}
    for history in ("zero", "constant"):
        path = tmp_path / f"{history}.yaml"
        path.write_text(text % history)
        assert main(["check", str(path), "--json"]) == 0
        out[history] = json.loads(capsys.readouterr().out)
        assert main(["simulate", str(path), "--json"]) == 0
        out[history]["run"] = json.loads(capsys.readouterr().out)
    zero, const = out["zero"], out["constant"]
    assert zero["consensus_velocity"] == zero["vbar"] and "consensus_velocity_uses" not in zero
    assert const["vbar"] == zero["vbar"]
    assert abs(const["consensus_velocity"][0] - const["vbar"][0]) > 0.05
    assert "constant history" in const["consensus_velocity_uses"]
    for data in (zero, const):
        assert data["consensus_velocity"] == pytest.approx(data["run"]["vbar_predicted"], rel=1e-12)
        assert data["run"]["observer_error"] < 1e-8


def test_a_study_row_gives_the_consensus_velocity_check_gives(tmp_path, capsys):
    """The study's consensus_velocity column is check --json's: with history: constant, the
    history's value (vbar stays eq. (5)'s)."""
    from delaycons.analysis.graph import check_network
    from delaycons.reports.load import load_scenario
    from delaycons.reports.study.worker import _check_columns

    path = tmp_path / "constant.yaml"
    path.write_text("agents: 2\nmodel: {kind: double_integrator}\nedges:\n"
                    "  - {to: 1, from: 2, w: 1.0, b: 2.0, delay: 0.3}\n  - {to: 2, from: 1, w: 1.0, b: 1.0, delay: 0.7}\n"
                    "initial: {q: [[0.0], [1.0]], qdot: [[1.0], [0.0]]}\nsimulation: {history: constant}\n")
    assert main(["check", str(path), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    sc = load_scenario(path)
    row = _check_columns(check_network(sc.network, sc.qdot0), sc)
    assert row["consensus_velocity_1"] == data["consensus_velocity"][0] != row["vbar_1"] == data["vbar"][0]
