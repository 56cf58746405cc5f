"""Scenario files (YAML or JSON) in; validated ``Scenario`` objects out.

Every malformed entry raises :class:`ScenarioError` whose message names it, e.g.
``edges[3].delay must be a finite number > 0, got -0.1``. The format is in README.md.
"""
from __future__ import annotations

import math
from importlib import resources
from pathlib import Path

import numpy as np

from delaycons.analysis.network import Network, NetworkError, make_leader
from delaycons import limits
from delaycons.limits import MAX_MAGNITUDE, MIN_POSITIVE, LimitError, MemoryLimitExceeded
from delaycons.simulation.channels import DEFAULT_SEED, ChannelSpecError, LinkChannels
from delaycons.simulation.models import MODELS, AgentModel, ModelSpecError, default_kind
from delaycons.simulation.scenario import HISTORIES, MODES, ControllerSettings, Scenario, SimulationSettings

from .documents import DocumentError, read_document
from .load_links import LINK_KEYS, TOP_LINK_KEYS, read_channel, read_receiver, read_seed

__all__ = ["BUILTIN_SCENARIOS", "ScenarioError", "builtin_path", "load_protocol", "load_scenario", "parse_protocol",
           "parse_scenario"]

#: name -> package-data file of the built-in scenarios
BUILTIN_SCENARIOS = {
    "paper-leaderless": "paper_leaderless.yaml",
    "paper-leader": "paper_leader.yaml",
    "real-links": "real_links.yaml",
}

TOP_KEYS = {"name", "description", "agents", "dof", "edges", "W", "B", "T", "leader", "initial",
            "model", "controller", "simulation", "protocol"} | TOP_LINK_KEYS
EDGE_KEYS = {"to", "from", "w", "b"} | LINK_KEYS
LEADER_KEYS = {"position", "velocity", "edges"}
LEADER_EDGE_KEYS = {"to", "w", "b"} | LINK_KEYS
AGENT_KEYS = {"model", "name"}
MODEL_KEYS = {"kind"}.union(*(cls.spec_keys for cls in MODELS.values()))
CONTROLLER_KEYS = {"K", "Gamma", "ahat0", "k"}
SIMULATION_KEYS = {"duration", "sample_period", "mode", "history"}
INITIAL_KEYS = {"q", "qdot"}
PROTOCOL_KEYS = {"kind", "beta"}


class ScenarioError(ValueError):
    """A scenario file that cannot be used; the message names the offending entry."""


def builtin_path(name: str) -> Path:
    """Path of a built-in scenario file (see :data:`BUILTIN_SCENARIOS`)."""
    if name not in BUILTIN_SCENARIOS:
        raise ScenarioError(f"unknown built-in scenario {name!r}; known: {', '.join(BUILTIN_SCENARIOS)}")
    return Path(str(resources.files("delaycons.simulation") / "data" / BUILTIN_SCENARIOS[name]))


def load_scenario(path) -> Scenario:
    """Read and validate a scenario file (``.json`` as JSON, anything else as YAML); files it
    names (delay traces) are relative to its folder."""
    return _load(path)[0]


def load_protocol(path):
    """The scenario of a file and the consensus protocol it selects (``protocol:``, default the
    paper's scheme), as ``(Scenario, analysis.protocols.Protocol)``."""
    return _load(path)


def _load(path):
    if str(path) == "":
        raise ScenarioError("the file name is empty")      # Path("") would name the folder "."
    path = Path(path)
    try:
        data = read_document(path)
    except DocumentError as exc:
        if str(path) in BUILTIN_SCENARIOS and not path.exists():
            raise ScenarioError(f"{path}: no such file; {path} is a built-in scenario: export it with "
                                f"'delaycons scenarios {path} --out {path}.yaml'") from None
        raise ScenarioError(str(exc)) from None
    try:
        scenario = parse_scenario(data, default_name=path.stem, base=path.parent)
        return scenario, parse_protocol(data.get("protocol"), scenario.controller)
    except ScenarioError as exc:
        raise ScenarioError(f"{path}: {exc}") from None


# ---------------------------------------------------------------------- small validators
def require_memory(needed: float, what: str) -> None:
    """Refuse, with the number, a computation whose arrays would not fit the memory budget
    (:func:`delaycons.limits.require_memory`), as bad input."""
    try:
        limits.require_memory(needed, what)
    except (LimitError, MemoryLimitExceeded) as exc:
        raise ScenarioError(str(exc)) from None


#: Bytes per agent and per link that loading and checking a network take (arrays, sparse
#: Laplacians, the spanning-tree search), measured on 10^5..10^6-agent networks with margin.
BYTES_PER_AGENT, BYTES_PER_LINK = 400, 300


def _shown(value) -> str:
    """A value for an error message, cut to one short line."""
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."



def _mapping(value, where: str, allowed: set[str]) -> dict:
    if not isinstance(value, dict):
        raise ScenarioError(f"{where} must be a mapping, got {type(value).__name__}")
    unknown = sorted(str(k) for k in value if k not in allowed)
    if unknown:
        raise ScenarioError(f"{where}: unknown key {unknown[0]!r} (allowed: {', '.join(sorted(allowed))})")
    return value


# MAX_MAGNITUDE bounds any number of a scenario; MIN_POSITIVE a quantity that must be > 0
# (weights, delays, gains, periods). A subnormal delay (5e-324) overflowed 1/T to inf and reached
# LAPACK as an illegal value; a subnormal weight gave gamma = nan and a wrong verdict.


def _number(value, where: str, *, positive=False, nonnegative=False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(f"{where} must be a number, got {_shown(value)}")
    try:
        value = float(value)
    except OverflowError:
        # an int beyond the float range (YAML reads 400 digits as an int); copysign would
        # convert it to float again and raise the same OverflowError
        value = math.inf if value > 0 else -math.inf
    if not math.isfinite(value):
        raise ScenarioError(f"{where} must be finite, got {value}")
    if abs(value) > MAX_MAGNITUDE:
        raise ScenarioError(f"{where} = {value:.6g} is too large (at most {MAX_MAGNITUDE:g} in magnitude)")
    if positive and value <= 0:
        raise ScenarioError(f"{where} must be > 0, got {value}")
    if positive and value < MIN_POSITIVE:
        raise ScenarioError(f"{where} = {value:.6g} is too small (at least {MIN_POSITIVE:g})")
    if nonnegative and value < 0:
        raise ScenarioError(f"{where} must be >= 0, got {value}")
    return value


def _label(value, where: str, n: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ScenarioError(f"{where} must be an agent label (a whole number 1..{n}), got {_shown(value)}")
    if not 1 <= value <= n:
        raise ScenarioError(f"{where} = {value} is not an agent (labels are 1..{n})")
    return value


def _array(value, where: str, shape: tuple[int, ...], *, first: int = 0) -> np.ndarray:
    """A float array of ``shape``; an entry is named by its list position counted from ``first``
    (1 for the n x n matrices W, B, T, whose rows and columns are agent labels)."""
    def check(v, path):
        if isinstance(v, list):
            for i, item in enumerate(v):
                check(item, f"{path}[{i + first}]")
        else:
            _number(v, path)
    if not isinstance(value, list):
        raise ScenarioError(f"{where} must be a list of shape {shape}, got {_shown(value)}")
    check(value, where)
    try:
        arr = np.asarray(value, dtype=float)
    except ValueError:
        raise ScenarioError(f"{where} must have shape {shape} (rows of unequal length)") from None
    if arr.shape != shape:
        raise ScenarioError(f"{where} must have shape {shape}, got {arr.shape}")
    return arr


def _whole(value, where: str, *, limit: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ScenarioError(f"{where} must be a positive whole number, got {_shown(value)}")
    if limit is not None and value > limit:
        raise ScenarioError(f"{where} = {value} is more than the {limit:,} this toolkit handles")
    return value


# ---------------------------------------------------------------------- the parser
def parse_scenario(data, *, default_name: str = "scenario", base: Path | None = None) -> Scenario:
    """Validate a parsed scenario mapping and build the :class:`Scenario`; ``base`` is the folder
    files it names are relative to (None: the working folder)."""
    if not isinstance(data, dict):
        raise ScenarioError(f"the file must hold a mapping with at least 'agents', got {type(data).__name__}")
    _mapping(data, "top level", TOP_KEYS)
    if "agents" not in data:
        raise ScenarioError("missing key 'agents' (a count, or a list of agent objects)")
    agents = data["agents"]
    if isinstance(agents, list):
        if not agents:
            raise ScenarioError("agents must list at least one agent")
        n = len(agents)
        agent_specs = [_mapping(a, f"agents[{i}]", AGENT_KEYS) for i, a in enumerate(agents)]
    else:
        n = _whole(agents, "agents")
        agent_specs = []          # every agent takes the top-level model
    edges_given = data.get("edges", [])
    links = len(edges_given) if isinstance(edges_given, list) else 0
    require_memory(BYTES_PER_AGENT * n + BYTES_PER_LINK * links, f"the network's {n:,} agents and {links:,} links")
    name = data.get("name", default_name)
    description = data.get("description", "")
    for key, val in (("name", name), ("description", description)):
        if not isinstance(val, str):
            raise ScenarioError(f"{key} must be a string, got {_shown(val)}")
    for i, spec in enumerate(agent_specs):
        if "name" in spec and not isinstance(spec["name"], str):
            raise ScenarioError(f"agents[{i}].name must be a string, got {_shown(spec['name'])}")

    base_model = _mapping(data.get("model", {}), "model", MODEL_KEYS)
    if agent_specs:
        models = tuple(_model(base_model, spec.get("model", {}), i) for i, spec in enumerate(agent_specs))
    else:
        models = (_model(base_model, {}, 0),) * n
    # the dof a kind fixes (the arm's 2) is the default; otherwise 1
    kinds = {type(m) for m in models}
    fixed = sorted({cls.fixed_dof for cls in kinds} - {None})
    dof = _whole(data.get("dof", fixed[0] if fixed else 1), "dof")
    require_memory(8 * 8 * n * dof, f"the initial states of {n:,} agents with {dof:,} coordinates each")
    for cls in kinds:
        try:
            cls.check_dof(dof)
        except ModelSpecError as exc:
            raise ScenarioError(str(exc)) from None

    try:
        network, channels = _network(data, n, dof, name, base)
    except ChannelSpecError as exc:
        raise ScenarioError(str(exc)) from None
    initial = _mapping(data.get("initial", {}), "initial", INITIAL_KEYS)
    q0 = _array(initial["q"], "initial.q", (n, dof)) if "q" in initial else np.zeros((n, dof))
    qdot0 = _array(initial["qdot"], "initial.qdot", (n, dof)) if "qdot" in initial else np.zeros((n, dof))

    ctrl = _mapping(data.get("controller", {}), "controller", CONTROLLER_KEYS)
    defaults = ControllerSettings()
    controller = ControllerSettings(
        K=_number(ctrl.get("K", defaults.K), "controller.K", positive=True),
        Gamma=_number(ctrl.get("Gamma", defaults.Gamma), "controller.Gamma", positive=True),
        ahat0=_number(ctrl.get("ahat0", defaults.ahat0), "controller.ahat0"),
        k=_number(ctrl.get("k", defaults.k), "controller.k", positive=True))

    if "protocol" in data:
        parse_protocol(data["protocol"], controller)        # validated here for every command
    sim = _mapping(data.get("simulation", {}), "simulation", SIMULATION_KEYS)
    sdef = SimulationSettings()
    mode = sim.get("mode", sdef.mode)
    if mode not in MODES:
        raise ScenarioError(f"simulation.mode must be one of {', '.join(MODES)}, got {mode!r}")
    history = sim.get("history", sdef.history)
    if history not in HISTORIES:
        raise ScenarioError(f"simulation.history must be one of {', '.join(HISTORIES)}, got {history!r}")
    duration = sim.get("duration", "auto")
    settings = SimulationSettings(
        duration=None if duration == "auto" else _number(duration, "simulation.duration (a number of seconds "
                                                                   "or auto)", positive=True),
        sample_period=_number(sim.get("sample_period", sdef.sample_period), "simulation.sample_period",
                              positive=True),
        mode=mode, history=history)
    if settings.duration is not None and settings.sample_period > settings.duration:
        raise ScenarioError(f"simulation.sample_period = {settings.sample_period} exceeds "
                            f"simulation.duration = {settings.duration}")
    return Scenario(network=network, models=models, q0=q0, qdot0=qdot0, controller=controller,
                    simulation=settings, name=name, description=description,
                    has_initial_q="q" in initial, has_initial_qdot="qdot" in initial, channels=channels)


def _model(base: dict, override, index: int) -> AgentModel:
    """Agent ``index``'s model: the shared ``model:`` entry updated by its own, read by the
    registered class of its kind (``simulation.models.MODELS``), which validates it.

    A message names the entry that wrote what it is about: ``model.kind`` when the shared entry
    gave the kind, ``agents[i].model.kind`` when the agent's own entry did.
    """
    own = f"agents[{index}].model"
    override = _mapping(override, own, MODEL_KEYS)
    if override:
        where, agent, origins = own, index + 1, {key: "model" for key in base if key not in override}
    else:            # the shared entry alone: the same model, and the same messages, for every agent
        where, agent, origins = "model", None, {}
    spec = {**base, **override}
    kind = spec.get("kind", default_kind(spec))
    if not isinstance(kind, str) or kind not in MODELS:
        raise ScenarioError(f"{origins.get('kind', where)}.kind must be one of {', '.join(MODELS)}, "
                            f"got {_shown(kind)}")
    cls = MODELS[kind]
    stray = sorted(set(spec) - {"kind"} - cls.spec_keys)
    if stray:
        kind_from = origins.get("kind", where) if "kind" in spec else None
        entry = origins.get(stray[0], where)
        because = f" ({kind_from}.kind)" if kind_from not in (None, entry) else ""
        raise ScenarioError(f"{entry}.{stray[0]} does not apply to a {kind}{because}")
    try:
        return cls.from_spec({k: v for k, v in spec.items() if k != "kind"}, where=where, agent=agent,
                             number=_number, origins=origins)
    except ModelSpecError as exc:
        raise ScenarioError(str(exc)) from None


def _network(data: dict, n: int, dof: int, name: str, base: Path | None) -> tuple[Network, LinkChannels | None]:
    """The network (nominal constant delays) and, when the file has any link key beyond a
    constant delay, every link's channel in the network's link order."""
    has_edges = "edges" in data
    matrices = [k for k in ("W", "B", "T") if k in data]
    if has_edges and matrices:
        raise ScenarioError(f"give either 'edges' or the matrices W, B, T, not both ({matrices[0]} with edges)")
    receiver = (read_receiver(data["receiver"], "receiver", number=_number, mapping=_mapping)
                if "receiver" in data else None)
    seed = read_seed(data["seed"]) if "seed" in data else DEFAULT_SEED
    leader, lead_channels = _leader(data["leader"], n, dof, receiver, base) if "leader" in data else (None, [])
    try:
        if matrices:
            missing = [k for k in ("W", "B", "T") if k not in data]
            if missing:
                raise ScenarioError(f"matrix form needs W, B and T; missing {missing[0]}")
            mats = [_array(data[k], k, (n, n), first=1) for k in ("W", "B", "T")]
            for key, mat in zip(("W", "B", "T"), mats):
                # zero means no link; a link's weight or delay obeys the edges form's MIN_POSITIVE
                tiny = np.argwhere((mat > 0) & (mat < MIN_POSITIVE))
                if tiny.size:
                    i, j = tiny[0]
                    raise ScenarioError(f"{key}[{i + 1}][{j + 1}] = {mat[i, j]:.6g} is too small "
                                        f"(at least {MIN_POSITIVE:g})")
            network = Network.from_matrices(*mats, dof=dof, leader=leader, name=name)
            edge_channels = [read_channel({"delay": float(d)}, f"T[{i + 1}][{j + 1}]", receiver=receiver, base=base,
                                          number=_number, mapping=_mapping)
                             for i, j, d in zip(network.to, network.frm, network.delay)]
            # as in the edges form, the network carries each link's nominal delay: a buffered
            # link is the constant delay of its buffer (Remark 1), whatever T says it travels with
            nominal = np.array([c.nominal_delay for c in edge_channels], dtype=float)
            if not np.array_equal(nominal, network.delay):
                network = Network(n=network.n, dof=network.dof, to=network.to, frm=network.frm, w=network.w,
                                  b=network.b, delay=nominal, leader=network.leader, name=network.name)
        else:
            edges = data.get("edges", [])
            if edges is None:                    # `edges:` with nothing under it: no links
                edges = []
            if not isinstance(edges, list):
                raise ScenarioError(f"edges must be a list of links, got {type(edges).__name__}")
            rows, read = [], []
            for k, edge in enumerate(edges):
                where = f"edges[{k}]"
                _mapping(edge, where, EDGE_KEYS)
                for key in ("to", "from", "w", "delay"):
                    if key not in edge:
                        raise ScenarioError(f"{where}: missing key {key!r}")
                to = _label(edge["to"], f"{where}.to", n)
                frm = _label(edge["from"], f"{where}.from", n)
                w = _number(edge["w"], f"{where}.w", positive=True)
                b = _number(edge.get("b", edge["w"]), f"{where}.b", positive=True)
                channel = read_channel(edge, where, receiver=receiver, base=base, number=_number, mapping=_mapping)
                rows.append((to, frm, w, b, channel.nominal_delay))
                read.append(channel)
            network = Network.from_edges(n, rows, dof=dof, leader=leader, name=name)
            # the network orders its links by (receiver, sender); the channels follow
            order = np.argsort([(to - 1) * n + (frm - 1) for to, frm, *_ in rows], kind="stable")
            edge_channels = [read[i] for i in order]
    except NetworkError as exc:
        raise ScenarioError(str(exc)) from None
    every = edge_channels + lead_channels
    if all(c.ideal and c.assumed_given is None for c in every):
        return network, None
    return network, LinkChannels(edges=tuple(edge_channels), leader=tuple(lead_channels), seed=seed)


def _leader(spec, n: int, dof: int, receiver, base):
    spec = _mapping(spec, "leader", LEADER_KEYS)
    if "velocity" not in spec:
        raise ScenarioError("leader: missing key 'velocity' (the paper's leader has a constant velocity)")
    if "edges" not in spec:
        raise ScenarioError("leader: missing key 'edges' (which agents receive from the leader)")
    velocity = _array(spec["velocity"], "leader.velocity", (dof,))
    position = _array(spec["position"], "leader.position", (dof,)) if "position" in spec else np.zeros(dof)
    edges = spec["edges"]
    if not isinstance(edges, list) or not edges:
        raise ScenarioError("leader.edges must be a non-empty list of links")
    to, w, b, delay, channels = [], [], [], [], []
    for k, edge in enumerate(edges):
        where = f"leader.edges[{k}]"
        _mapping(edge, where, LEADER_EDGE_KEYS)
        for key in ("to", "w", "delay"):
            if key not in edge:
                raise ScenarioError(f"{where}: missing key {key!r}")
        label = _label(edge["to"], f"{where}.to", n)
        if label in to:
            raise ScenarioError(f"{where} duplicates the leader link to agent {label}")
        to.append(label)
        w.append(_number(edge["w"], f"{where}.w", positive=True))
        b.append(_number(edge.get("b", edge["w"]), f"{where}.b", positive=True))
        channel = read_channel(edge, where, receiver=receiver, base=base, number=_number, mapping=_mapping)
        channels.append(channel)
        delay.append(channel.nominal_delay)
    return make_leader(position, velocity, to, w, b, delay), channels


def parse_protocol(spec, controller: ControllerSettings | None = None):
    """The consensus protocol a scenario selects: ``protocol: {kind: second-order, beta: 1.0}``
    (or just the kind); None is the paper's scheme. The paper's own gain k is the scenario's
    ``controller.k`` (Remark 3), not a protocol entry.

    Returns an :class:`analysis.protocols.Protocol`; raises ScenarioError naming the entry.
    """
    from delaycons.analysis.protocols import PROTOCOLS, ProtocolError, make_protocol
    k = (controller or ControllerSettings()).k
    if spec is None:
        return make_protocol("paper", k=k)
    if isinstance(spec, str):
        spec = {"kind": spec}
    spec = _mapping(spec, "protocol", PROTOCOL_KEYS)
    kind = spec.get("kind", "paper")
    if not isinstance(kind, str) or kind not in PROTOCOLS:
        raise ScenarioError(f"protocol.kind must be one of {', '.join(PROTOCOLS)}, got {_shown(kind)}")
    params = {}
    if "beta" in spec:
        if kind != "second-order":
            raise ScenarioError(f"protocol.beta does not apply to the {kind} protocol (only to second-order)")
        params["beta"] = _number(spec["beta"], "protocol.beta", positive=True)
    if kind == "paper":
        params["k"] = k
    try:
        return make_protocol(kind, **params)
    except ProtocolError as exc:
        raise ScenarioError(f"protocol: {exc}") from None
