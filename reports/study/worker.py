"""What runs inside a worker: a task's scenario rebuilt from plain data, and its quantities.

:func:`run_chunk` is the one function an executor calls. It takes the study as plain data (the
base file's content or the family, the overrides, what to compute) and a list of tasks (each a
point's axis values and a seed), and returns one row per task. Nothing here reads a file, so a
worker on another machine needs only this package.

Within a call, the tasks' checks and root computations run one after another and their
simulations run as vectorised batches (one integration per group of tasks sharing dof, mode,
step and duration). A task that raises becomes a row whose ``error`` says where and why; a
diverging member of a batch is taken out and the rest of the batch run again.

The simulate quantities are those of ``delaycons simulate --json``: the verification layer's
comparison of the run with the graph check's prediction (:func:`delaycons.reports.verify.compare`:
``velocity_error``, ``observer_error``, ``position_spread``, ``leader_tracking_error``,
``decay_rate_simulated``, ``vbar_predicted``), so a study's row and a single run agree.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from contextlib import contextmanager

import numpy as np

from delaycons.analysis.generators import on_grid
from delaycons.analysis.graph import check_network, history_consensus_velocity
from delaycons.analysis.network import Network, make_leader
from delaycons.threads import one_kernel_thread

__all__ = ["SIMULATED", "STUDY_PROTOCOLS", "WorkerStudy", "build_scenario", "installed_protocols", "run_chunk"]

#: Longest error message kept in a row.
MAX_ERROR = 400
#: The comparison's quantities a row keeps (each when the run has it).
SIMULATED = ("velocity_error", "observer_error", "position_spread", "leader_tracking_error", "decay_rate_simulated")


def installed_protocols() -> tuple[str, ...]:
    """Protocols this installation knows: ``paper`` and, when installed, the baselines of
    ``delaycons.analysis.protocols``."""
    try:
        from delaycons.analysis.protocols import PROTOCOLS
    except ImportError:
        return ("paper",)
    return tuple(PROTOCOLS)


#: Protocols a study task runs (analysis and simulation); the baselines need both seams wired.
STUDY_PROTOCOLS = ("paper",)


@contextmanager
def _one_blas_thread():
    """One BLAS thread, and one thread for the package's own kernels, for the duration of a
    worker call: the engine runs one task per core, so threads inside a task would only compete
    (and make timings and roundoff depend on the load)."""
    with one_kernel_thread():
        try:
            from threadpoolctl import threadpool_limits
        except ImportError:       # the process pool's initializer has set the environment instead
            yield
            return
        with threadpool_limits(limits=1):
            yield


# ---------------------------------------------------------------------- the study in a worker
@dataclasses.dataclass(frozen=True)
class WorkerStudy:
    """The plain study (``StudySpec.plain()``) with its base scenario parsed once per process."""

    plain: dict
    base: object | None

    @classmethod
    def from_plain(cls, plain: dict) -> "WorkerStudy":
        base = None
        if plain.get("base_data") is not None:
            from delaycons.reports.load import parse_scenario
            base = parse_scenario(plain["base_data"], default_name=plain["base_data"].get("name", "base"))
        return cls(plain=plain, base=base)


_CACHE: dict[str, WorkerStudy] = {}


def _study(plain: dict) -> WorkerStudy:
    key = hashlib.sha256(json.dumps(plain, sort_keys=True).encode()).hexdigest()
    if key not in _CACHE:
        _CACHE.clear()              # one study at a time per process
        _CACHE[key] = WorkerStudy.from_plain(plain)
    return _CACHE[key]


def _uniform(rng, spec, size):
    if isinstance(spec, (list, tuple)):
        return rng.uniform(spec[0], spec[1], size)
    return np.full(size, float(spec))


def _family_scenario(family: dict, rng: np.random.Generator, name: str):
    from delaycons.reports.load import parse_scenario

    from .spec import FAMILIES
    n, dof = family["agents"], family["dof"]
    params = {k: tuple(v) if isinstance(v, list) else v for k, v in family["generator"].items()}
    net = FAMILIES[family["graph"]](n, rng=rng, dof=dof, name=name, **params)
    lead_spec = family.get("leader")
    if lead_spec is not None:
        roots = np.asarray(net.spanning_tree.roots if net.spanning_tree.holds else range(n))
        first = int(rng.choice(roots))
        others = np.setdiff1d(np.arange(n), [first])
        count = lead_spec["links"]
        to = np.concatenate([[first], rng.choice(others, size=count - 1, replace=False)]) + 1
        w = _uniform(rng, lead_spec["w"], count)
        b = w.copy() if "b" not in lead_spec else _uniform(rng, lead_spec["b"], count)
        delay = on_grid(_uniform(rng, lead_spec["delay"], count), params.get("delay_step"), lead_spec["delay"])
        leader = make_leader(lead_spec["position"], lead_spec["velocity"], to, w, b, delay)
        net = Network(n=n, dof=dof, to=net.to, frm=net.frm, w=net.w, b=net.b, delay=net.delay, leader=leader,
                      name=name)
    model = family["model"]
    data = {"name": name, "dof": dof}
    if model["kind"] == "planar2":
        draws = {k: _uniform(rng, v, n) for k, v in model["links"].items()}
        data["agents"] = [{"model": {"links": {k: float(draws[k][i]) for k in draws}}} for i in range(n)]
        data["model"] = {"kind": "planar2", "gravity": model["gravity"]}
    else:
        data["agents"] = n
        data["model"] = {"kind": "double_integrator"}
    init = family["initial"]
    data["initial"] = {"q": rng.uniform(init["q"][0], init["q"][1], (n, dof)).tolist(),
                       "qdot": rng.uniform(init["qdot"][0], init["qdot"][1], (n, dof)).tolist()}
    sc = parse_scenario(data, default_name=name)
    return dataclasses.replace(sc, network=net)


def _randomized(sc, spec: dict, rng: np.random.Generator):
    net = sc.network
    e = net.num_edges
    w = _uniform(rng, spec["w"], e) if "w" in spec else net.w
    b = _uniform(rng, spec["b"], e) if "b" in spec else net.b
    delay = net.delay
    if "delay" in spec:
        delay = on_grid(_uniform(rng, spec["delay"], e), spec.get("delay_step"), spec["delay"])
    net = Network(n=net.n, dof=net.dof, to=net.to, frm=net.frm, w=w, b=b, delay=delay, leader=net.leader,
                  name=net.name)
    shape = (net.n, net.dof)
    changes = {"network": net}
    if "q" in spec:
        changes.update(q0=rng.uniform(spec["q"][0], spec["q"][1], shape), has_initial_q=True)
    if "qdot" in spec:
        changes.update(qdot0=rng.uniform(spec["qdot"][0], spec["qdot"][1], shape), has_initial_qdot=True)
    return dataclasses.replace(sc, **changes)


def build_scenario(study: WorkerStudy, task: dict):
    """The scenario of ``task`` (``Task.plain()``): the base (or a family draw, from the task's
    stream ``default_rng(seed)``), then delays and weights scaled, then gains and settings set."""
    plain, values = study.plain, task["values"]
    name = f"task-{task['task']}"
    rng = np.random.default_rng(task["seed"])
    if plain["family"] is not None:
        sc = _family_scenario(plain["family"], rng, name)
    else:
        sc = study.base
        if plain["randomize"]:
            sc = _randomized(sc, plain["randomize"], rng)
    net = sc.network
    if "delay_scale" in values or "gain" in values:
        net = net.scaled(gain=values.get("gain", 1.0), delay_scale=values.get("delay_scale", 1.0))
    gains = {**plain["controller"], **{k: values[k] for k in ("K", "Gamma", "k") if k in values}}
    settings = dict(plain["simulation"])
    if "sample_period" in values:
        settings["sample_period"] = values["sample_period"]
    simulation = dataclasses.replace(sc.simulation, **settings)
    if simulation.duration is not None and simulation.sample_period > simulation.duration:
        raise ValueError(f"sample_period = {simulation.sample_period:g} exceeds the duration {simulation.duration:g} s")
    return dataclasses.replace(sc, network=net, controller=dataclasses.replace(sc.controller, **gains),
                               simulation=simulation, name=name)


# ---------------------------------------------------------------------- quantities
def _number(x):
    """A JSON-plain float (None when not finite)."""
    if x is None:
        return None
    x = float(x)
    return x if np.isfinite(x) else None


def _vector(row: dict, name: str, values) -> None:
    """Components of a vector as ``name_1``, ``name_2``, ... (none when ``values`` is None)."""
    if values is None:
        return
    for k, x in enumerate(np.asarray(values, dtype=float).ravel(), start=1):
        row[f"{name}_{k}"] = _number(x)


def _check_columns(check, sc) -> dict:
    row = {"agents": check.network.n, "links": check.network.num_edges, "spanning_tree": bool(check.tree.holds),
           "root_agents_count": len(check.root_agents), "conditions_hold": bool(check.conditions_hold),
           "sigma_S": _number(check.sigma_S), "sigma_v": _number(check.sigma_v)}
    _vector(row, "vbar", check.vbar)
    # what the agents agree on under the scenario's history (as `check` says it)
    _vector(row, "consensus_velocity",
            history_consensus_velocity(check, sc.qdot0 if sc.has_initial_qdot else None, sc.simulation.history))
    if check.leader is not None:
        row["leader_spanning_tree"] = bool(check.leader.spanning_tree)
    return row


def _roots(sc, k: int) -> dict:
    """The k rightmost roots of the position (W) and observer (B) systems (eq. 15, eq. 4;
    grounded with a leader, Corollary 1), keyed "w" and "b"."""
    from delaycons.analysis.spectrum import rightmost_roots
    leader = sc.network.leader is not None
    return {which: rightmost_roots(sc.network.system(which, leader=leader), k=k) for which in ("w", "b")}


def _analyze_columns(sc, roots: dict) -> dict:
    """The spectral abscissae of ``roots``, the slowest decay rate and the Gershgorin
    certificate, under ``analyze --json``'s names and with its signs: a rate is r = -(spectral
    abscissa) of the slower subsystem, positive when stable (AnalysisSummary.decay_rate_predicted)."""
    net = sc.network
    leader = net.leader is not None
    row, rates, certs = {}, [], []
    for which in ("w", "b"):
        certs.append(net.system(which, leader=leader).certificate)
        abscissa = roots[which].spectral_abscissa
        row[f"spectral_abscissa_{which}"] = _number(abscissa)
        if np.isfinite(abscissa):
            rates.append(abscissa)
    row["decay_rate_predicted"] = _number(-max(rates)) if rates else None
    row["certificate_holds"] = bool(all(c.holds for c in certs))
    row["certificate_margin"] = _number(min(c.margin for c in certs))
    return row


# ---------------------------------------------------------------------- one worker call
def _message(stage: str, exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    text = f"{stage}: {type(exc).__name__}: {text}"
    return text if len(text) <= MAX_ERROR else text[:MAX_ERROR - 3] + "..."


class _Entry:
    """One task on its way through a call."""

    def __init__(self, task: dict):
        self.task = task
        self.row = {"task": task["task"], "point": task["point"], "repeat": task["repeat"], "seed": task["seed"],
                    **task["values"], "error": ""}
        self.timing: dict[str, float] = {}
        self.scenario = None
        self.check = None
        self.roots = None

    def fail(self, stage: str, exc: BaseException) -> None:
        if not self.row["error"]:
            self.row["error"] = _message(stage, exc)

    @property
    def ok(self) -> bool:
        return not self.row["error"]


def _timed(entry: _Entry, stage: str, fn):
    start = time.perf_counter()
    try:
        return fn()
    except Exception as exc:       # noqa: BLE001 - any failure of one task is that task's row
        entry.fail(stage, exc)
        return None
    finally:
        entry.timing[stage] = entry.timing.get(stage, 0.0) + time.perf_counter() - start


class _Rates:
    """What ``reports.verify.resolve_duration`` reads of an analysis: the rightmost roots."""

    def __init__(self, roots: dict):
        self.roots = roots


#: Roots per subsystem computed for an automatic duration when the task does not analyze
#: (as many as ``delaycons simulate`` computes for it).
AUTO_DURATION_ROOTS = 4
#: The duration of a run whose rates cannot be predicted (no spanning tree, a failed root search).
FALLBACK_DURATION = 40.0


def _resolve_duration(entry: _Entry) -> None:
    """Give an ``auto`` duration a value as ``delaycons simulate`` does: long enough for the
    predicted rates to decide (:func:`reports.verify.resolve_duration`), 40 s without them."""
    from delaycons.reports.verify import resolve_duration
    from delaycons.simulation.integrate import check_buffers
    sc = entry.scenario
    # a run whose delay buffers cannot fit (with the duration still open, every delay counts in
    # full) is refused now, before a root search on delays of days that alone takes minutes
    check_buffers(sc, duration="auto")
    roots = None
    # as `delaycons simulate`: rates only for a network that meets the conditions, whether or not
    # this task also analyzed it (without a spanning tree the roots predict no consensus rate)
    if entry.check is not None and entry.check.conditions_hold:
        roots = entry.roots
        if roots is None:
            try:
                roots = _roots(sc, AUTO_DURATION_ROOTS)
            except ArithmeticError:          # an optional prediction must not sink the run
                roots = None
    duration = FALLBACK_DURATION if roots is None else resolve_duration(sc, _Rates(roots), override="auto")[0]
    entry.scenario = dataclasses.replace(sc, simulation=dataclasses.replace(sc.simulation, duration=duration))


def _simulate_batches(entries: list[_Entry]) -> None:
    from delaycons.simulation.integrate import simulate
    groups: dict[tuple, list[_Entry]] = {}
    for e in entries:
        s = e.scenario.simulation
        groups.setdefault((e.scenario.network.dof, s.mode, s.sample_period, s.duration), []).append(e)
    for group in groups.values():
        pending = list(group)
        while pending:
            start = time.perf_counter()
            try:
                results = simulate([e.scenario for e in pending])
            except ArithmeticError as exc:
                name = getattr(exc, "scenario", "")
                culprit = [e for e in pending if e.scenario.name == name]
                spent = time.perf_counter() - start
                for e in pending:
                    e.timing["simulate"] = e.timing.get("simulate", 0.0) + spent / len(pending)
                if len(culprit) == 1:
                    culprit[0].fail("simulate", exc)
                    pending = [e for e in pending if e is not culprit[0]]
                    continue
                pending = _one_by_one(pending, simulate)
                break
            except Exception:           # noqa: BLE001 - find which task it was, one at a time
                pending = _one_by_one(pending, simulate)
                break
            spent = (time.perf_counter() - start) / len(pending)
            for e, res in zip(pending, results):
                e.timing["simulate"] = e.timing.get("simulate", 0.0) + spent
                _timed(e, "simulate", lambda e=e, res=res: e.row.update(_simulate_columns(e, res)))
            pending = []


def _one_by_one(entries: list[_Entry], simulate) -> list:
    for e in entries:
        res = _timed(e, "simulate", lambda e=e: simulate(e.scenario))
        if res is not None:
            _timed(e, "simulate", lambda e=e, res=res: e.row.update(_simulate_columns(e, res)))
    return []


def _simulate_columns(entry: _Entry, result) -> dict:
    """The run's quantities under ``simulate --json``'s names."""
    from delaycons.reports.verify import compare
    sc, check = entry.scenario, entry.check
    if not sc.has_initial_qdot:
        # the table's check, like `delaycons check`, has no v̄ without the file's velocities; the
        # run starts from q̇(0) = 0 all the same, and `delaycons simulate` predicts from that state
        check = check_network(sc.network, sc.qdot0)
    comparison = compare(result, sc, check)
    row = {"duration": _number(result.t[-1])}
    _vector(row, "vbar_predicted", comparison.vbar_predicted)
    for key in SIMULATED:
        value = getattr(comparison, key)
        if value is not None:
            row[key] = _number(value)
    return row


def run_chunk(study: dict, tasks: list[dict]) -> list[dict]:
    """Run ``tasks`` (``Task.plain()`` dicts) of ``study`` (``StudySpec.plain()``); one row each.

    A row holds ``task``, ``point``, ``repeat``, ``seed``, the axis values, ``error`` (empty when
    the task succeeded) and the quantities of the stages in ``study["compute"]``, plus
    ``timing`` (seconds per stage, for the log only: the tables leave it out).
    """
    with _one_blas_thread():
        ws = _study(study)
        compute = set(study["compute"])
        entries = [_Entry(t) for t in tasks]
        for e in entries:
            e.scenario = _timed(e, "build", lambda e=e: build_scenario(ws, e.task))
            if not e.ok:
                continue
            sc = e.scenario
            if "check" in compute or "simulate" in compute:
                qdot0 = sc.qdot0 if sc.has_initial_qdot else None
                e.check = _timed(e, "check", lambda sc=sc, qdot0=qdot0: check_network(sc.network, qdot0))
                if e.check is not None and "check" in compute:
                    e.row.update(_check_columns(e.check, sc))
            if e.ok and "analyze" in compute:
                e.roots = _timed(e, "analyze", lambda sc=sc: _roots(sc, study["roots"]))
                if e.roots is not None:
                    e.row.update(_timed(e, "analyze", lambda e=e: _analyze_columns(e.scenario, e.roots)) or {})
            if e.ok and "simulate" in compute and sc.simulation.duration is None:
                _timed(e, "simulate", lambda e=e: _resolve_duration(e))
        if "simulate" in compute:
            _simulate_batches([e for e in entries if e.ok])
        rows = []
        for e in entries:
            e.row["timing"] = {k: round(v, 6) for k, v in e.timing.items()}
            rows.append(e.row)
        return rows
