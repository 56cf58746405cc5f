"""The command line's contract on hostile input, by structural mutation of valid scenario files.

Every draw must end with exit status 0, 1 or 2, no traceback, at most three lines on stderr
(naming the entry when the input is refused), exactly one JSON object on stdout under --json, and
within a bounded time; memory is bounded by DELAYCONS_MEMORY_LIMIT, so a file asking for huge
arrays is refused with the number instead of allocating.
"""
from __future__ import annotations

import contextlib
import copy
import io
import json
import time

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from delaycons.reports.cli import main
from delaycons.reports.load import builtin_path

SMALL = {
    "name": "fuzz-small", "agents": 3, "dof": 2,
    "edges": [{"to": 1, "from": 3, "w": 1.0, "b": 1.5, "delay": 0.3},
              {"to": 2, "from": 1, "w": 0.8, "delay": 0.5},
              {"to": 3, "from": 2, "w": 1.2, "b": 0.7, "delay": 0.4}],
    "initial": {"q": [[0, 0], [1, 0.5], [-1, 0.2]], "qdot": [[0.1, 0], [0.2, -0.1], [0, 0.3]]},
    "model": {"kind": "double_integrator"},
    "controller": {"k": 1.0},
    "simulation": {"duration": 0.5, "sample_period": 0.01, "mode": "continuous"},
}
BASES = [SMALL, yaml.safe_load(builtin_path("paper-leader").read_text()),
         yaml.safe_load(builtin_path("paper-leaderless").read_text())]

JUNK = st.one_of(
    st.none(), st.booleans(), st.integers(-10**6, 10**6), st.sampled_from([10**30, -1, 0, 2**63, 10**400]),
    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([1e308, -1e308, 1e-300, 5e-3]),
    st.text(max_size=12), st.sampled_from(["1:30", "yes", "0x1F", "5e-3", "nan", "inf", "~"]),
    st.lists(st.integers(-3, 3), max_size=4), st.dictionaries(st.text(max_size=5), st.integers(), max_size=3),
    st.sampled_from([[[1, 2], [3]], {"kind": "planar2"}, {"kind": "quadrotor"}, [[]], [None]]),
)


def _paths(data, prefix=()):
    """Every (container, key) pair of a nested document."""
    out = []
    if isinstance(data, dict):
        for key, value in data.items():
            out.append((data, key))
            out.extend(_paths(value))
    elif isinstance(data, list):
        for i, value in enumerate(data):
            out.append((data, i))
            out.extend(_paths(value))
    return out


@st.composite
def mutated_documents(draw):
    doc = copy.deepcopy(draw(st.sampled_from(BASES)))
    for _ in range(draw(st.integers(1, 4))):
        places = _paths(doc)
        if not places:
            break
        container, key = draw(st.sampled_from(places))
        op = draw(st.sampled_from(["replace", "delete", "duplicate", "unknown", "scale"]))
        # junk values are drawn by reference (sampled_from hands out the same list or dict each
        # time): copies, so that a later mutation cannot change the strategy's own elements
        if op == "replace":
            container[key] = copy.deepcopy(draw(JUNK))
        elif op == "delete":
            del container[key]
        elif op == "duplicate" and isinstance(container, list):
            container.insert(key, copy.deepcopy(container[key]))
        elif op == "unknown" and isinstance(container, dict):
            container[draw(st.text(min_size=1, max_size=6))] = copy.deepcopy(draw(JUNK))
        elif op == "scale" and isinstance(container[key], (int, float)) and not isinstance(container[key], bool):
            factor = draw(st.sampled_from([0, -1, 1e12, 1e-12, 10**9]))
            try:
                container[key] = container[key] * factor
            except OverflowError:
                # an int scaled by 10**9 again and again outgrows a float: 1e12 times it has no value
                pass
    return doc


def _render(doc, as_json: bool) -> str:
    if as_json:
        return json.dumps(doc, allow_nan=True)
    try:
        return yaml.safe_dump(doc, sort_keys=False)
    except yaml.YAMLError:
        return json.dumps(doc, allow_nan=True)


def _run(argv):
    out, err = io.StringIO(), io.StringIO()
    start = time.perf_counter()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue(), time.perf_counter() - start


@pytest.fixture(autouse=True)
def _small_memory(monkeypatch):
    monkeypatch.setenv("DELAYCONS_MEMORY_LIMIT", "1G")


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                   HealthCheck.too_slow])
@given(doc=mutated_documents(), as_json=st.booleans(), suffix=st.sampled_from([".yaml", ".json"]))
def test_check_keeps_the_contract_on_mutated_files(tmp_path_factory, doc, as_json, suffix):
    path = tmp_path_factory.mktemp("fuzz") / f"scenario{suffix}"
    path.write_text(_render(doc, suffix == ".json"), encoding="utf-8")
    argv = ["check", str(path)] + (["--json"] if as_json else [])
    code, out, err, seconds = _run(argv)
    assert code in (0, 1, 2)
    assert "Traceback" not in err and "Traceback" not in out
    assert err.count("\n") <= 3, err
    assert seconds < 60.0               # bounded (a busy 2-core machine runs a draw in under a second)
    if code == 2:
        assert err.startswith("delaycons: ") and len(err.strip()) > len("delaycons: error:")
    if as_json:
        obj = json.loads(out)              # exactly one JSON document
        assert isinstance(obj, dict)
        assert ("error" in obj) == (code == 2)
