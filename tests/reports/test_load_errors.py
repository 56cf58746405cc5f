"""One test per named input error: each is a ScenarioError naming the entry, and the CLI turns it
into one line on stderr with exit status 2 and no traceback."""
import json

import pytest
import yaml

from delaycons.reports.cli import main
from delaycons.reports.load import MIN_POSITIVE, ScenarioError, builtin_path, load_scenario, parse_scenario

BASE = {
    "agents": 3, "dof": 2,
    "edges": [{"to": 1, "from": 2, "w": 1.0, "b": 1.5, "delay": 0.5},
              {"to": 2, "from": 3, "w": 1.0, "b": 1.5, "delay": 0.5},
              {"to": 3, "from": 1, "w": 1.0, "b": 1.5, "delay": 0.5}],
    "model": {"kind": "double_integrator"},
}


def _edited(**changes):
    data = json.loads(json.dumps(BASE))
    for path, value in changes.items():
        target = data
        keys = path.split("__")
        for key in keys[:-1]:
            target = target[int(key)] if key.isdigit() else target[key]
        last = keys[-1]
        if value is _DELETE:
            del target[last]
        else:
            target[int(last) if last.isdigit() else last] = value
    return data


_DELETE = object()

CASES = {
    "unknown top key": ({"colour": "red"}, "unknown key 'colour'"),
    "unknown edge key": ({"edges__0__weight": 2.0}, "edges[0]: unknown key 'weight'"),
    "negative weight": ({"edges__1__w": -1.0}, "edges[1].w must be > 0, got -1.0"),
    "zero weight": ({"edges__1__b": 0.0}, "edges[1].b must be > 0, got 0.0"),
    "nan weight": ({"edges__0__w": float("nan")}, "edges[0].w must be finite"),
    "infinite delay": ({"edges__2__delay": float("inf")}, "edges[2].delay must be finite"),
    "zero delay": ({"edges__2__delay": 0.0}, "edges[2].delay must be > 0, got 0.0"),
    "negative delay": ({"edges__2__delay": -0.1}, "edges[2].delay must be > 0, got -0.1"),
    "missing agent": ({"edges__0__from": 7}, "edges[0].from = 7 is not an agent (labels are 1..3)"),
    "self-loop": ({"edges__0__from": 1}, "edges[0] is a self-loop on agent 1"),
    "bool as weight": ({"edges__0__w": True}, "edges[0].w must be a number"),
    # an int beyond the float range (YAML and JSON read 400 digits as an int) is bad input, not
    # an OverflowError reported as a numerical failure with exit status 1
    "integer weight beyond floats": ({"edges__0__w": 10**400}, "edges[0].w must be finite, got inf"),
    "negative integer beyond floats": ({"edges__0__delay": -10**400}, "edges[0].delay must be finite, got -inf"),
    # a subnormal delay overflowed 1/T (LAPACK's complaint on stdout broke --json); a subnormal
    # weight gave gamma = nan and "conditions hold: NO"
    "subnormal delay": ({"edges__1__delay": 5e-324}, "edges[1].delay = 4.94066e-324 is too small (at least 1e-100)"),
    "subnormal weight": ({"edges__2__w": 5e-324}, "edges[2].w = 4.94066e-324 is too small (at least 1e-100)"),
    "missing delay": ({"edges__0__delay": _DELETE}, "edges[0]: missing key 'delay'"),
    "wrong q shape": ({"initial": {"q": [[0, 0], [0, 0]]}}, "initial.q must have shape (3, 2), got (2, 2)"),
    "wrong qdot shape": ({"initial": {"qdot": [[0, 0, 0], [0, 0, 0], [0, 0, 0]]}},
                         "initial.qdot must have shape (3, 2), got (3, 3)"),
    "ragged qdot": ({"initial": {"qdot": [[0, 0], [0], [0, 0]]}}, "initial.qdot must have shape (3, 2)"),
    "leader without velocity": ({"leader": {"position": [0, 0], "edges": [{"to": 1, "w": 1, "delay": 1}]}},
                                "leader: missing key 'velocity'"),
    "leader link to missing agent": ({"leader": {"velocity": [1, 1], "edges": [{"to": 4, "w": 1, "delay": 1}]}},
                                     "leader.edges[0].to = 4 is not an agent"),
    "leader velocity shape": ({"leader": {"velocity": [1, 1, 1], "edges": [{"to": 1, "w": 1, "delay": 1}]}},
                              "leader.velocity must have shape (2,), got (3,)"),
    "bad mode": ({"simulation": {"mode": "fast"}}, "simulation.mode must be one of sampled, continuous"),
    "bad model kind": ({"model": {"kind": "quadrotor"}}, "model.kind must be one of planar2, double_integrator, "
                                                         "got 'quadrotor'"),
    "arm without parameters": ({"model": {"kind": "planar2"}}, "needs 'links' (physical data) or 'a'"),
    "agents not a count": ({"agents": 0}, "agents must be a positive whole number, got 0"),
    "negative gain": ({"controller": {"K": -4}}, "controller.K must be > 0, got -4.0"),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_named_error(name, tmp_path, capsys):
    changes, message = CASES[name]
    data = _edited(**changes)
    with pytest.raises(ScenarioError) as info:
        parse_scenario(data)
    assert message in str(info.value)
    # the command line: one line on stderr, exit 2, no traceback
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data, allow_nan=True))
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and err.count("\n") == 1


def test_duplicate_link():
    data = _edited()
    data["edges"].append({"to": 1, "from": 2, "w": 2.0, "b": 1.0, "delay": 0.1})
    with pytest.raises(ScenarioError, match=r"edges\[3\] duplicates edges\[0\]: link 2 -> 1"):
        parse_scenario(data)


def test_duplicate_leader_link():
    data = {**BASE, "leader": {"velocity": [1, 1], "edges": [{"to": 1, "w": 1, "delay": 1}, {"to": 1, "w": 2, "delay": 1}]}}
    with pytest.raises(ScenarioError, match=r"leader.edges\[1\] duplicates the leader link to agent 1"):
        parse_scenario(data)


def _matrices(**over):
    mats = {"W": [[0, 1, 0], [0, 0, 1], [1, 0, 0]], "B": [[0, 1.5, 0], [0, 0, 1.5], [1.5, 0, 0]],
            "T": [[0, 0.5, 0], [0, 0, 0.5], [0.5, 0, 0]]}
    mats.update(over)
    return {"agents": 3, "dof": 1, "model": {"kind": "double_integrator"}, **mats}


def test_matrix_form_is_valid():
    sc = parse_scenario(_matrices())
    assert sc.network.num_edges == 3 and sc.network.B[0, 1] == 1.5


def test_w_and_b_with_different_edge_sets():
    with pytest.raises(ScenarioError, match=r"W and B have different edge sets: W\[1\]\[2\] = 1.0 but B\[1\]\[2\] = 0.0"):
        parse_scenario(_matrices(B=[[0, 0, 0], [0, 0, 1.5], [1.5, 0, 0]]))


def test_matrix_wrong_shape():
    with pytest.raises(ScenarioError, match=r"T must have shape \(3, 3\), got \(2, 2\)"):
        parse_scenario(_matrices(T=[[0, 1], [1, 0]]))


def test_matrix_self_loop_and_missing_delay():
    with pytest.raises(ScenarioError, match=r"W\[2\]\[2\] is a self-loop on agent 2"):
        parse_scenario(_matrices(W=[[0, 1, 0], [0, 1, 1], [1, 0, 0]], B=[[0, 1, 0], [0, 1, 1], [1, 0, 0]]))
    with pytest.raises(ScenarioError, match=r"T\[1\]\[2\] must be > 0 on the link 2 -> 1"):
        parse_scenario(_matrices(T=[[0, 0, 0], [0, 0, 0.5], [0.5, 0, 0]]))


def test_matrix_entries_are_named_by_agent_labels():
    """Every message about an entry of W, B or T names it by agent labels (row = receiver, column
    = sender, 1..n): a NaN names the same W[1][3] a negative weight there does."""
    w = [[0, 1, -1.0], [0, 0, 1], [1, 0, 0]]
    with pytest.raises(ScenarioError, match=r"W\[1\]\[3\] must be finite and >= 0, got -1.0"):
        parse_scenario(_matrices(W=w, B=w))
    w = [[0, 1, float("nan")], [0, 0, 1], [1, 0, 0]]
    with pytest.raises(ScenarioError, match=r"W\[1\]\[3\] must be finite, got nan"):
        parse_scenario(_matrices(W=w, B=w))
    with pytest.raises(ScenarioError, match=r"T\[3\]\[1\] must be a number, got '0.5'"):
        parse_scenario(_matrices(T=[[0, 0.5, 0], [0, 0, 0.5], ["0.5", 0, 0]]))


@pytest.mark.parametrize("key, value, message", [
    ("W", [[0, 1, 0], [5e-324, 0, 1], [1, 0, 0]], r"W\[2\]\[1\] = 4.94066e-324 is too small \(at least 1e-100\)"),
    ("B", [[0, 1.5, 0], [0, 0, 1.5], [1e-101, 0, 0]], r"B\[3\]\[1\] = 1e-101 is too small \(at least 1e-100\)"),
    ("T", [[0, 0.5, 0], [0, 0, 5e-324], [0.5, 0, 0]], r"T\[2\]\[3\] = 4.94066e-324 is too small \(at least 1e-100\)"),
])
def test_matrix_form_refuses_what_the_edges_form_refuses(key, value, message, tmp_path, capsys):
    """A positive entry of W, B or T below MIN_POSITIVE is refused as edges[k].w, .b or .delay
    is, named by agent labels (a subnormal B made gamma's solve exactly singular, with scipy's
    warning on stderr); W and B given the same support so that only the size is wrong."""
    data = _matrices(**{key: value})
    if key == "W":
        data["B"] = [[0, 1.5, 0], [1.5, 0, 1.5], [1.5, 0, 0]]
        data["T"] = [[0, 0.5, 0], [0.5, 0, 0.5], [0.5, 0, 0]]
    with pytest.raises(ScenarioError, match=f"^{message}$"):
        parse_scenario(data)
    path = tmp_path / "matrices.json"
    path.write_text(json.dumps(data))
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Warning" not in err
    # MIN_POSITIVE itself is a valid entry, as in the edges form
    data = _matrices()
    data[key][0][1] = MIN_POSITIVE
    assert parse_scenario(data).network.num_edges == 3


def test_edges_key_with_nothing_under_it_means_no_links():
    """`edges:` with no entries (YAML null) reads as an empty list, as `edges: []` does; a
    non-list is still refused."""
    one = {"agents": 1, "dof": 1, "model": {"kind": "double_integrator"}}
    assert parse_scenario({**one, "edges": None}).network.num_edges == 0
    assert parse_scenario({**one, "edges": []}).network.num_edges == 0
    with pytest.raises(ScenarioError, match="edges must be a list of links, got str"):
        parse_scenario({**one, "edges": "none"})


def test_edges_and_matrices_together():
    with pytest.raises(ScenarioError, match="either 'edges' or the matrices"):
        parse_scenario({**_matrices(), "edges": BASE["edges"]})


def test_indefinite_inertia_names_agent_and_inequality():
    data = {**BASE, "agents": [{"model": {"kind": "planar2", "a": [1.0, 0.5, 0.2, 0.1]}},
                               {"model": {"kind": "planar2", "a": [0.5, 0.4, 0.3, 0.2]}},
                               {"model": {"kind": "planar2", "a": [1.0, 0.5, 0.2, 0.1]}}]}
    data.pop("model")
    with pytest.raises(ScenarioError, match=r"agent 2: inertia parameters make M\(q\) indefinite "
                                            r"\(a1\*a2 - a2\^2 = 0.04 <= a3\^2 \+ a4\^2 = 0.13\)"):
        parse_scenario(data)


def test_not_yaml_or_json(tmp_path, capsys):
    bad_yaml = tmp_path / "net.yaml"
    bad_yaml.write_text("agents: [1, 2\nedges: {")
    bad_json = tmp_path / "net.json"
    bad_json.write_text("{agents: 3")
    for path, kind in ((bad_yaml, "YAML"), (bad_json, "JSON")):
        with pytest.raises(ScenarioError, match=f"not a valid {kind} file"):
            load_scenario(path)
        assert main(["check", str(path)]) == 2
        assert "Traceback" not in capsys.readouterr().err
    scalar = tmp_path / "scalar.yaml"
    scalar.write_text("just text\n")
    with pytest.raises(ScenarioError, match="must hold a mapping"):
        load_scenario(scalar)


def test_duplicate_yaml_key(tmp_path):
    path = tmp_path / "dup.yaml"
    path.write_text(yaml.safe_dump(BASE) + "agents: 4\n")
    with pytest.raises(ScenarioError, match="duplicate key 'agents'"):
        load_scenario(path)


def test_builtin_scenarios_load_and_match_the_paper_text():
    for name in ("paper-leaderless", "paper-leader"):
        sc = load_scenario(builtin_path(name))
        net = sc.network
        assert net.n == 6 and net.dof == 2
        # Section V: w_ij = 1.0, b_ij = 1.5, T_ij = 0.5 s on every link; K = 40, Gamma = 2, 5 ms
        assert set(net.w) == {1.0} and set(net.b) == {1.5} and set(net.delay) == {0.5}
        assert sc.controller.K == 40.0 and sc.controller.Gamma == 2.0 and sc.controller.ahat0 == 0.0
        assert sc.simulation.sample_period == 0.005
        assert all(m.kind == "planar2" and not m.gravity for m in sc.models)
        assert len({tuple(m.a) for m in sc.models}) == 6  # non-identical robots
    lead = load_scenario(builtin_path("paper-leader")).network.leader
    assert sorted(lead.to.tolist()) == [0, 4]  # edges (1, 0) and (5, 0)
    assert lead.velocity.tolist() == [1.5, 2.0] and lead.position.tolist() == [0.5, 0.5]


def test_gravity_with_offset_angle_is_refused():
    links = {"m1": 1, "m2": 1, "l1": 1, "lc1": 0.5, "lc2": 0.5, "I1": 0.1, "I2": 0.1, "delta": 0.3}
    data = {**BASE, "model": {"kind": "planar2", "links": links, "gravity": 9.81}}
    with pytest.raises(ScenarioError, match=r"^model: gravity with a centre-of-mass offset"):
        parse_scenario(data)


ARM = {"m1": 1.5, "m2": 0.8, "l1": 0.6, "lc1": 0.3, "lc2": 0.3, "I1": 0.3, "I2": 0.25}


@pytest.mark.parametrize("shared, own, message", [
    # the shared `model:` alone: its own names, whichever agent is read first
    ({"kind": "quadrotor"}, None, "model.kind must be one of planar2, double_integrator, got 'quadrotor'"),
    ({"kind": "planar2", "links": {**ARM, "m1": -1.0}}, None, "model.links.m1 must be > 0, got -1.0"),
    ({"kind": "planar2", "links": {**ARM, "mass": 1.0}}, None, "model.links: unknown key 'mass'"),
    ({"kind": "planar2", "links": ARM, "gravity": -1.0}, None, "model.gravity must be >= 0, got -1.0"),
    ({"kind": "planar2", "a": [1.0, "x", 0.2, 0.1]}, None, "model.a[1] must be a number, got 'x'"),
    ({"kind": "planar2", "a": [0.5, 0.4, 0.3, 0.2]}, None, "model: inertia parameters make M(q) indefinite"),
    ({"kind": "planar2"}, None, "model: a planar2 arm needs 'links' (physical data) or 'a'"),
    ({"kind": "double_integrator", "gravity": 9.81}, None, "model.gravity must be 0 for a double_integrator"),
    # agent 2's own entry: its names, also for what it inherits beside them
    ({"kind": "planar2", "links": ARM}, {"kind": "quadrotor"}, "agents[1].model.kind must be one of"),
    ({"kind": "planar2", "links": ARM}, {"links": {**ARM, "m1": -1.0}}, "agents[1].model.links.m1 must be > 0"),
    ({"kind": "planar2", "links": ARM}, {"gravity": -1.0}, "agents[1].model.gravity must be >= 0, got -1.0"),
    ({"kind": "planar2", "links": ARM}, {"a": [0.5, 0.4, 0.3, 0.2]},
     "agents[1].model and model: give either 'links' or 'a', not both"),
    ({"kind": "planar2", "a": [1.0, 0.5, 0.2, 0.1]}, {"a": [0.5, 0.4, 0.3, 0.2]},
     "agent 2: inertia parameters make M(q) indefinite"),
    ({"kind": "planar2", "links": {**ARM, "m1": -1.0}}, {"gravity": 9.81}, "model.links.m1 must be > 0, got -1.0"),
    ({"kind": "quadrotor"}, {"gravity": 0.0}, "model.kind must be one of"),
    ({"kind": "planar2", "links": ARM}, {"kind": "double_integrator"},
     "model.links does not apply to a double_integrator (agents[1].model.kind)"),
])
def test_model_errors_name_the_entry_that_wrote_them(shared, own, message):
    """A message about a model names the entry the offending key was written in: the shared
    top-level ``model:`` (``model.kind``) or an agent's own (``agents[1].model.kind``)."""
    agents = [{}, {} if own is None else {"model": own}, {}]
    data = {**BASE, "dof": 2, "agents": agents, "model": shared}
    with pytest.raises(ScenarioError) as info:
        parse_scenario(data)
    assert str(info.value).startswith(message)
    # a count of agents shares the top-level entry as a list without own entries does
    if own is None:
        with pytest.raises(ScenarioError) as info:
            parse_scenario({**data, "agents": 3})
        assert str(info.value).startswith(message)


def test_a_built_in_name_given_as_a_file_says_how_to_export_it(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ScenarioError, match=r"built-in scenario: export it with 'delaycons scenarios "
                                            r"paper-leader --out paper-leader.yaml'"):
        load_scenario("paper-leader")
