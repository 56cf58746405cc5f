"""The study file: what to vary, over which networks, and what to compute for each task.

A study file (YAML 1.2 or JSON, read by :func:`delaycons.reports.documents.read_document`)::

    name: delay-sweep                 # optional; default the file's stem
    base: network.yaml                # a scenario file, relative to the study file
    # or, instead of base, a random network family drawn anew for every task:
    # family: {graph: erdos_renyi, agents: 20, p: 0.15, w: [0.5, 2.0], delay: [0.1, 1.0]}
    randomize: {delay: [0.1, 1.0]}    # optional, base files only: per-task draws (see below)
    axes:                             # a grid (every combination) and/or random samples
      delay_scale: [0.5, 1.0, 2.0]    # a list is a grid
      gain: {uniform: [0.5, 2.0]}     # a mapping is a distribution, drawn `samples` times
    samples: 20                       # random points (all random axes drawn together)
    seeds: 2                          # repetitions per point
    seed: 1                           # the study seed
    compute: [check, analyze, simulate]   # or `all`
    analyze: {roots: 10}              # rightmost roots per subsystem
    simulation: {duration: 40.0}      # overrides of every task's simulation settings
    controller: {K: 40.0}             # overrides of every task's controller gains
    batch: 16                         # tasks per worker call (default from the task count)

Axes (each task's value replaces or multiplies the base's):

``delay_scale``  every delay T_ij (and T_i0) multiplied, > 0
``gain``         every weight w_ij, b_ij (and w_i0, b_i0) multiplied, > 0
``K``, ``Gamma`` the arms' gains of eqs. (10)-(11), > 0; ``k`` the double integrators' (Remark 3)
``sample_period`` the simulation's h (s), > 0
``beta``         the second-order protocol's velocity gain (needs the baseline protocols)
``protocol``     the consensus protocol by name (``paper``; the baselines when installed)
``receiver``     the receiver policy of the links (needs the real-link models)
``seed``         whole numbers: each task's random stream is ``numpy.random.default_rng(seed)``
                 (so a named realisation is the same in every study); needs ``seeds: 1``

Distributions: ``{uniform: [low, high]}``, ``{loguniform: [low, high]}`` (low > 0),
``{choice: [v1, v2, ...]}`` and, for ``seed``, ``{integers: [low, high]}`` (inclusive).

A family (``family:``) names a graph model of :mod:`delaycons.analysis.generators` and its
parameters: ``graph`` (``erdos_renyi`` with ``p``, ``random_digraph`` with ``degree``,
``ring_lattice`` with ``k``, ``scale_free`` with ``m``, ``ring``, ``complete``, ``path``,
``star``), ``agents``, ``dof`` (default 2), ``w``, ``b``, ``delay`` (a number or a ``[low,
high]`` uniform range per link), ``delay_step`` (delays rounded to the nearest whole multiple of it
inside the range, which must hold one; default
the sample period for the families that support it, ``null`` for none), ``model``
(``{kind: double_integrator}``, the default, or ``{kind: planar2, links: {m1: [low, high], ...},
gravity: 0}`` with every physical link parameter a number or a range drawn per agent: positive
masses, lengths and inertias keep M(q) positive definite), ``initial`` (``{q: [low, high], qdot:
[low, high]}``, uniform per coordinate; default [-1, 1] both) and ``leader`` (``{velocity: [...],
position: [...], links: 1, w: ..., b: ..., delay: ...}``: the first leader link goes to a root
agent, so the leader reaches everyone; the others to random agents).

``randomize`` (base files only) redraws, per task, from the task's random stream: ``w``, ``b``,
``delay`` (per link, uniform on [low, high]; ``delay_step`` rounds delays as for a family) and
``q``, ``qdot`` (per agent and coordinate). Without it a base file is deterministic, and its
seeds repeat the same task.

Every entry is validated here, before any work; an error names the entry
(``axes.delay_scale[2] must be a number > 0, got -1``).
"""
from __future__ import annotations

import hashlib
import inspect
import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from delaycons import __version__
from delaycons.limits import MAX_MAGNITUDE, MIN_POSITIVE
from delaycons.analysis import generators

from ..documents import DocumentError, read_document
from ..load import ScenarioError, parse_protocol, parse_scenario

__all__ = ["AXES", "Axis", "COMPUTE", "DISTRIBUTIONS", "FAMILIES", "MAX_TASKS", "StudyError", "StudySpec",
           "Task", "parse_study", "read_study"]


class StudyError(ValueError):
    """A study file or folder that cannot be used; the message names the entry."""


#: What a task can compute, in the order it is computed.
COMPUTE = ("check", "analyze", "simulate")

#: Axis name -> what its values must be ("positive", "name" or "seed").
AXES = {"delay_scale": "positive", "gain": "positive", "K": "positive", "Gamma": "positive", "k": "positive",
        "beta": "positive", "sample_period": "positive", "protocol": "name", "receiver": "name", "seed": "seed"}

#: Distribution name -> number of parameters it takes (None: a list of one or more values).
DISTRIBUTIONS = {"uniform": 2, "loguniform": 2, "choice": None, "integers": 2}

#: Family graph models: the generator and its positional parameter (after the number of agents).
FAMILIES = {"erdos_renyi": generators.erdos_renyi, "random_digraph": generators.random_digraph,
            "ring_lattice": generators.ring_lattice, "scale_free": generators.scale_free,
            "ring": generators.ring, "complete": generators.complete, "path": generators.path,
            "star": generators.star}

#: Largest number of tasks a study may have: the design is built before the first task runs, and a
#: million points take ~13 s and ~0.7 GB to build (ten million would take minutes and ~7 GB).
MAX_TASKS = 1_000_000
#: Largest agent count of a family.
MAX_FAMILY_AGENTS = 100_000

TOP_KEYS = {"name", "description", "base", "family", "randomize", "axes", "samples", "seeds", "seed", "compute",
            "analyze", "simulation", "controller", "batch"}
FAMILY_KEYS = {"graph", "agents", "dof", "model", "initial", "leader"}
FAMILY_LEADER_KEYS = {"velocity", "position", "links", "w", "b", "delay"}
RANDOMIZE_KEYS = {"w", "b", "delay", "delay_step", "q", "qdot"}
ANALYZE_KEYS = {"roots"}
#: smallest link count per agent of the generators (each takes at most agents - 1): a random
#: digraph may add none beyond its spanning tree, a ring lattice and a scale-free graph need one
_COUNT_LOW = {"degree": 0, "k": 1, "m": 1}
#: keyword parameters of a generator that the family sets itself
_GENERATOR_OWN = {"rng", "name", "leader", "dof"}
#: random stream of the design's random samples, apart from the tasks' streams (SeedSequence.spawn)
_DESIGN_STREAM = 0x44455349


def _shown(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _positive(value, where: str) -> float:
    if not _is_number(value) or not math.isfinite(value) or value <= 0:
        raise StudyError(f"{where} must be a finite number > 0, got {_shown(value)}")
    if not MIN_POSITIVE <= value <= MAX_MAGNITUDE:
        raise StudyError(f"{where} = {value:g} is out of the range a scenario's numbers may take "
                         f"({MIN_POSITIVE:g} to {MAX_MAGNITUDE:g})")
    return float(value)


def _whole(value, where: str, *, low: int = 1, high: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low or (high is not None and value > high):
        span = f">= {low}" if high is None else f"in {low}..{high:,}"
        raise StudyError(f"{where} must be a whole number {span}, got {_shown(value)}")
    return value


def _mapping(value, where: str, allowed: set[str]) -> dict:
    if not isinstance(value, dict):
        raise StudyError(f"{where} must be a mapping, got {_shown(value)}")
    unknown = sorted(str(k) for k in value if k not in allowed)
    if unknown:
        raise StudyError(f"{where}: unknown key {unknown[0]!r} (allowed: {', '.join(sorted(allowed))})")
    return value


def _range(value, where: str, *, positive: bool) -> float | tuple[float, float]:
    """A number, or a [low, high] pair with low <= high (both > 0 when ``positive``)."""
    check = (lambda v, w: _positive(v, w)) if positive else _finite
    if isinstance(value, list):
        if len(value) != 2:
            raise StudyError(f"{where} must be a number or a [low, high] range, got {_shown(value)}")
        low, high = check(value[0], f"{where}[0]"), check(value[1], f"{where}[1]")
        if low > high:
            raise StudyError(f"{where} = [{low:g}, {high:g}] needs low <= high")
        return (low, high)
    return check(value, where)


def _finite(value, where: str) -> float:
    if not _is_number(value) or not math.isfinite(value):
        raise StudyError(f"{where} must be a finite number, got {_shown(value)}")
    if abs(value) > MAX_MAGNITUDE:
        raise StudyError(f"{where} = {value:g} is too large (at most {MAX_MAGNITUDE:g} in magnitude)")
    return float(value)


# ---------------------------------------------------------------------- axes
@dataclass(frozen=True)
class Axis:
    """One axis of the design.

    ``values`` holds a grid's values (``distribution`` None) or a distribution's parameters
    (``distribution`` one of :data:`DISTRIBUTIONS`).
    """

    name: str
    values: tuple
    distribution: str | None = None

    @property
    def random(self) -> bool:
        return self.distribution is not None

    def plain(self) -> dict:
        return {"name": self.name, "values": list(self.values), "distribution": self.distribution}


def _axis_value(name: str, value, where: str):
    kind = AXES[name]
    if kind == "positive":
        return _positive(value, where)
    if kind == "seed":
        return _whole(value, where, low=0, high=2**63 - 1)
    if not isinstance(value, str) or not value:
        raise StudyError(f"{where} must be a name, got {_shown(value)}")
    return value


def _axis(name: str, spec) -> Axis:
    where = f"axes.{name}"
    if isinstance(spec, list):
        if not spec:
            raise StudyError(f"{where} is an empty grid; list at least one value")
        values = tuple(_axis_value(name, v, f"{where}[{i}]") for i, v in enumerate(spec))
        if len(set(values)) != len(values):
            dup = next(v for v in values if values.count(v) > 1)
            raise StudyError(f"{where} lists {dup!r} twice")
        return Axis(name, values)
    if isinstance(spec, dict):
        if len(spec) != 1:
            raise StudyError(f"{where} must name one distribution ({', '.join(DISTRIBUTIONS)}), "
                             f"got {sorted(map(str, spec)) or 'none'}")
        (dist, params), = spec.items()
        if dist not in DISTRIBUTIONS:
            raise StudyError(f"{where}: unknown distribution {dist!r} (known: {', '.join(DISTRIBUTIONS)})")
        dw = f"{where}.{dist}"
        kind = AXES[name]
        if dist == "choice":
            if not isinstance(params, list) or not params:
                raise StudyError(f"{dw} must list one or more values, got {_shown(params)}")
            return Axis(name, tuple(_axis_value(name, v, f"{dw}[{i}]") for i, v in enumerate(params)), dist)
        if not isinstance(params, list) or len(params) != 2:
            raise StudyError(f"{dw} must be [low, high], got {_shown(params)}")
        if dist == "integers":
            if kind != "seed":
                raise StudyError(f"{dw}: integers are for the seed axis; use uniform or loguniform")
            low, high = (_axis_value(name, v, f"{dw}[{i}]") for i, v in enumerate(params))
        else:
            if kind != "positive":
                raise StudyError(f"{dw}: a {kind} axis takes a list or choice, not a {dist} distribution")
            low, high = (_positive(v, f"{dw}[{i}]") for i, v in enumerate(params))
        if low > high:
            raise StudyError(f"{dw} = [{low:g}, {high:g}] needs low <= high")
        return Axis(name, (low, high), dist)
    raise StudyError(f"{where} must be a list (a grid) or a distribution such as {{uniform: [low, high]}}, "
                     f"got {_shown(spec)}")


def _draw(axis: Axis, rng: np.random.Generator, size: int) -> list:
    low_high = axis.values
    if axis.distribution == "uniform":
        return rng.uniform(low_high[0], low_high[1], size).tolist()
    if axis.distribution == "loguniform":
        return np.exp(rng.uniform(math.log(low_high[0]), math.log(low_high[1]), size)).tolist()
    if axis.distribution == "integers":
        return [int(x) for x in rng.integers(low_high[0], low_high[1], size, endpoint=True)]
    picks = rng.integers(0, len(axis.values), size)
    return [axis.values[i] for i in picks]


# ---------------------------------------------------------------------- tasks
@dataclass(frozen=True)
class Task:
    """One point of the design with one seed: plain data, rebuilt into a scenario by a worker.

    ``task`` is the row's index (0-based), ``point`` the design point and ``repeat`` the
    repetition (``task = point * seeds + repeat``); ``seed`` seeds the task's random stream,
    ``numpy.random.default_rng(seed)``; ``values`` are the point's axis values.
    """

    task: int
    point: int
    repeat: int
    seed: int
    values: tuple[tuple[str, Any], ...]

    def plain(self) -> dict:
        return {"task": self.task, "point": self.point, "repeat": self.repeat, "seed": self.seed,
                "values": dict(self.values)}


def task_seed(study_seed: int, task: int) -> int:
    """The seed of task ``task``: SeedSequence(study_seed).spawn(...)[task], as a 63-bit integer,
    so that a row depends on nothing but the study seed and its own index."""
    child = np.random.SeedSequence(study_seed, spawn_key=(task,))   # == .spawn(task + 1)[task]
    return int(child.generate_state(1, np.uint64)[0] >> np.uint64(1))


# ---------------------------------------------------------------------- the study
@dataclass(frozen=True)
class StudySpec:
    """A validated study (module docstring).

    Attributes
    ----------
    name, description : str
    source : Path or None
        The study file.
    base_path : Path or None
        The base scenario file (None for a family).
    base_data : dict or None
        That file's content, parsed (plain data: workers rebuild the scenario from it).
    family : dict or None
        The random family, validated, with defaults filled in.
    randomize : dict
        Per-task redraws of a base file (empty: none).
    axes : tuple of Axis
    samples : int
        Random points (1 when no axis is random).
    seeds, seed : int
        Repetitions per point; the study seed.
    compute : tuple of str
        A subset of :data:`COMPUTE`, in that order.
    roots : int
        Rightmost roots per subsystem for ``analyze``.
    simulation, controller : dict
        Overrides of every task's settings (validated numbers and names).
    batch : int or None
        Tasks per worker call; None picks it from the task count.
    """

    name: str
    description: str
    source: Path | None
    base_path: Path | None
    base_data: dict | None
    family: dict | None
    randomize: dict
    axes: tuple[Axis, ...]
    samples: int
    seeds: int
    seed: int
    compute: tuple[str, ...]
    roots: int
    simulation: dict
    controller: dict
    batch: int | None
    _points: tuple = field(default=(), repr=False, compare=False)

    # ------------------------------------------------------------------ the design
    @property
    def grid_axes(self) -> tuple[Axis, ...]:
        return tuple(a for a in self.axes if not a.random)

    @property
    def random_axes(self) -> tuple[Axis, ...]:
        return tuple(a for a in self.axes if a.random)

    @property
    def axis_names(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.axes)

    @property
    def points(self) -> tuple[dict, ...]:
        """Every design point (axis name -> value): the grid's combinations (the first axis
        slowest), each with the ``samples`` random draws (the same draws for every grid point)."""
        return self._points

    @property
    def num_tasks(self) -> int:
        return len(self._points) * self.seeds

    @property
    def batch_size(self) -> int:
        """Tasks per worker call: the file's ``batch`` or, from the task count alone (never from
        the number of workers, so the grouping and thus every row is the same on any engine),
        enough calls to balance the load while a call still runs a vectorised batch."""
        if self.batch is not None:
            return self.batch
        # at least 8 calls; at most 16 tasks a call, where a batched simulation of 20-agent arms
        # already costs a seventh of separate runs per task (benchmarks/bench_study.py)
        return max(1, min(16, self.num_tasks // 8))

    def tasks(self) -> list[Task]:
        """Every task, in row order."""
        seed_axis = "seed" in self.axis_names
        out = []
        for p, values in enumerate(self._points):
            items = tuple(values.items())
            for r in range(self.seeds):
                index = p * self.seeds + r
                seed = int(values["seed"]) if seed_axis else task_seed(self.seed, index)
                out.append(Task(task=index, point=p, repeat=r, seed=seed, values=items))
        return out

    # ------------------------------------------------------------------ identity
    def plain(self) -> dict:
        """Everything a worker needs, as plain data (no paths are read there)."""
        return {"name": self.name, "base_data": self.base_data, "family": self.family,
                "randomize": self.randomize, "axes": [a.plain() for a in self.axes], "samples": self.samples,
                "seeds": self.seeds, "seed": self.seed, "compute": list(self.compute), "roots": self.roots,
                "simulation": self.simulation, "controller": self.controller, "batch": self.batch_size}

    @property
    def fingerprint(self) -> str:
        """SHA-256 of the study's content (with the base file's data and this toolkit's version):
        a folder's finished rows are reused only by the same study."""
        blob = json.dumps({"study": self.plain(), "version": __version__}, sort_keys=True, allow_nan=False)
        return hashlib.sha256(blob.encode()).hexdigest()


def read_study(path) -> StudySpec:
    """Read and validate the study file ``path``; :class:`StudyError` names what is wrong."""
    path = Path(path)
    try:
        data = read_document(path)
    except DocumentError as exc:
        raise StudyError(str(exc)) from None
    try:
        return parse_study(data, source=path)
    except StudyError as exc:
        raise StudyError(f"{path}: {exc}") from None


def parse_study(data, *, source: Path | None = None) -> StudySpec:
    """Validate parsed study data; a ``base`` file is found relative to ``source``'s folder."""
    if not isinstance(data, dict):
        raise StudyError(f"a study file must hold a mapping with 'base' or 'family', got {_shown(data)}")
    _mapping(data, "top level", TOP_KEYS)
    name = data.get("name", source.stem if source is not None else "study")
    description = data.get("description", "")
    for key, val in (("name", name), ("description", description)):
        if not isinstance(val, str):
            raise StudyError(f"{key} must be a string, got {_shown(val)}")

    if ("base" in data) == ("family" in data):
        raise StudyError("missing 'base' (a scenario file) or 'family' (a random network family)" if "base" not in data
                         else "give either 'base' or 'family', not both")
    base_path = base_data = family = real_link = None
    if "base" in data:
        base_path, base_data, base = _base(data["base"], source)
        real_link = _real_link(base)
        kinds = {m.kind for m in base.models}
    simulation = _overrides(data, "simulation")
    controller = _overrides(data, "controller")
    if "family" in data:
        family = _family(data["family"], simulation)
        kinds = {family["model"]["kind"]}
    randomize = {}
    if "randomize" in data:
        if family is not None:
            raise StudyError("randomize applies to a base file; a family draws every task anew")
        randomize = _randomize(data["randomize"])

    axes_spec = data.get("axes", {})
    if not isinstance(axes_spec, dict):
        raise StudyError(f"axes must be a mapping of axis names to grids or distributions, got {_shown(axes_spec)}")
    for key in axes_spec:
        if key not in AXES:
            raise StudyError(f"axes: unknown axis {str(key)!r} (known: {', '.join(AXES)})")
    axes = tuple(_axis(str(k), v) for k, v in axes_spec.items())
    _capabilities(axes)
    _gains_apply(axes, kinds)
    if real_link is not None:
        # a real link's delay process, receiver buffer and assumed delay are delays too: changing
        # the network's constant delays alone would leave them behind (the scenario refuses that)
        changed = {"axes.delay_scale": "delay_scale" in axes_spec, "randomize.delay": "delay" in randomize}
        for key in (k for k, v in changed.items() if v):
            raise StudyError(f"{key}: the base's {real_link} is a real link; a study changes the delays of "
                             "the paper's constant links only (give the base constant delays, without link keys)")

    seeds = _whole(data.get("seeds", 1), "seeds", high=1_000_000)
    seed = _whole(data.get("seed", 0), "seed", low=0, high=2**63 - 1)
    if any(a.name == "seed" for a in axes) and seeds != 1:
        raise StudyError(f"seeds = {seeds} with a seed axis: the seed axis names every task's seed; use seeds: 1")
    has_random = any(a.random for a in axes)
    if has_random and "samples" not in data:
        raise StudyError("samples: missing; a random axis needs the number of random points")
    if not has_random and "samples" in data:
        raise StudyError("samples is given but no axis is random (a distribution such as {uniform: [low, high]})")
    samples = _whole(data.get("samples", 1), "samples", high=MAX_TASKS)

    compute = _compute(data.get("compute", "all"))
    analyze = _mapping(data.get("analyze", {}), "analyze", ANALYZE_KEYS)
    roots = _whole(analyze.get("roots", 10), "analyze.roots", high=1000)
    batch = None if "batch" not in data else _whole(data["batch"], "batch", high=10_000)

    grid = [a for a in axes if not a.random]
    random = [a for a in axes if a.random]
    combos = math.prod(len(a.values) for a in grid) * samples
    if combos * seeds > MAX_TASKS:
        raise StudyError(f"the design has {combos * seeds:,} tasks, more than the {MAX_TASKS:,} a study may have")
    draws = {}
    if random:
        rng = np.random.default_rng(np.random.SeedSequence([seed, _DESIGN_STREAM]))
        draws = {a.name: _draw(a, rng, samples) for a in random}      # drawn in the file's axis order
    points = []
    order = [a.name for a in axes]
    for combo in itertools.product(*(a.values for a in grid)):
        fixed = dict(zip((a.name for a in grid), combo))
        for j in range(samples):
            values = {**fixed, **{name: vals[j] for name, vals in draws.items()}}
            points.append({name: values[name] for name in order})
    spec = StudySpec(name=name, description=description, source=source, base_path=base_path,
                     base_data=base_data, family=family, randomize=randomize, axes=axes, samples=samples,
                     seeds=seeds, seed=seed, compute=compute, roots=roots, simulation=simulation,
                     controller=controller, batch=batch, _points=tuple(points))
    _try_first_task(spec)
    return spec


def _base(value, source: Path | None) -> tuple[Path, dict, object]:
    """The base file's path, its data and its scenario."""
    if not isinstance(value, str) or not value:
        raise StudyError(f"base must be the path of a scenario file, got {_shown(value)}")
    path = Path(value)
    if not path.is_absolute() and source is not None:
        path = source.absolute().parent / path
    try:
        data = read_document(path)
    except DocumentError as exc:
        raise StudyError(f"base: {exc}") from None
    try:
        sc = parse_scenario(data, default_name=path.stem, base=path.parent)
        protocol = parse_protocol(data.get("protocol"), sc.controller)
    except ScenarioError as exc:
        raise StudyError(f"base: {path}: {exc}") from None
    from .worker import STUDY_PROTOCOLS
    if protocol.kind not in STUDY_PROTOCOLS:
        # its tasks would run the paper's scheme in place of the law the file names
        raise StudyError(f"base: {path}: protocol: the file selects {protocol.kind!r}, which studies do not run "
                         f"yet (studies run: {', '.join(STUDY_PROTOCOLS)})")
    # workers rebuild the base from its data and read no files (a Dask worker may not see them)
    links = [(f"edges[{i}]", e) for i, e in enumerate(data.get("edges") or [])]
    leader = data.get("leader") if isinstance(data.get("leader"), dict) else {}
    links += [(f"leader.edges[{i}]", e) for i, e in enumerate(leader.get("edges") or [])]
    for where, edge in links:
        delay = edge.get("delay") if isinstance(edge, dict) else None
        if isinstance(delay, dict) and delay.get("kind") == "trace":
            raise StudyError(f"base: {path}: {where}.delay: a delay trace file cannot be used in a study "
                             "(its workers read no files); use a uniform or sinusoid delay process")
    if isinstance(data, dict) and "name" not in data:
        data = {"name": path.stem, **data}
    return path, data, sc


def _real_link(sc) -> str | None:
    """The first link of ``sc`` with real-link keys, described (``edges[0] (uniform 0.2..0.6 s,
    loss 0.1, latest sample)``), or None when every link is the paper's."""
    if sc.channels is None:
        return None
    channels = sc.channels.channels
    first = next((c for c in channels if not c.ideal or c.assumed_given is not None), channels[0])
    return f"{first.where} ({first.describe()})"


def _gains_apply(axes: tuple[Axis, ...], kinds: set[str]) -> None:
    """Refuse a gain axis that drives none of the study's agents (``kinds``: their model kinds):
    K and Gamma are the arms' Slotine-Li gains (eqs. 10-11), k is Remark 3's, and an axis of
    gains no agent uses would give rows that differ only in that column."""
    from delaycons.simulation.models import MODELS
    controllers = {MODELS[kind].controller for kind in kinds}
    for axis in axes:
        needs = {"K": "slotine-li", "Gamma": "slotine-li", "k": "remark3"}.get(axis.name)
        if needs is not None and needs not in controllers:
            used = "the arms' K and Gamma (eqs. 10-11)" if "slotine-li" in controllers else "Remark 3's k"
            raise StudyError(f"axes.{axis.name}: no agent of the study is driven by it (models: "
                             f"{', '.join(sorted(kinds))}, whose controllers use {used})")


def _overrides(data: dict, key: str) -> dict:
    """``simulation:`` / ``controller:`` overrides, validated by the scenario loader's own rules."""
    if key not in data:
        return {}
    value = data[key]
    if not isinstance(value, dict):
        raise StudyError(f"{key} must be a mapping, got {_shown(value)}")
    try:
        sc = parse_scenario({"agents": 1, key: value})
    except ScenarioError as exc:
        raise StudyError(str(exc)) from None
    settings = getattr(sc, key)
    return {k: getattr(settings, k) for k in value}


def _compute(value) -> tuple[str, ...]:
    if value == "all":
        return COMPUTE
    items = [value] if isinstance(value, str) else value
    if not isinstance(items, list) or not items:
        raise StudyError(f"compute must list one or more of {', '.join(COMPUTE)} (or be 'all'), got {_shown(value)}")
    for i, item in enumerate(items):
        if item not in COMPUTE:
            raise StudyError(f"compute[{i}]: unknown {_shown(item)} (known: {', '.join(COMPUTE)}, or all)")
    return tuple(c for c in COMPUTE if c in items)


def _generator_parameters(graph: str) -> dict[str, inspect.Parameter]:
    sig = inspect.signature(FAMILIES[graph])
    return {n: p for n, p in list(sig.parameters.items())[1:] if n not in _GENERATOR_OWN}


def _family(value, simulation: dict) -> dict:
    where = "family"
    if not isinstance(value, dict):
        raise StudyError(f"family must be a mapping with 'graph' and 'agents', got {_shown(value)}")
    graph = value.get("graph")
    if graph is None:
        raise StudyError(f"family: missing 'graph' (one of {', '.join(FAMILIES)})")
    if not isinstance(graph, str) or graph not in FAMILIES:     # a list or mapping is no key of FAMILIES
        raise StudyError(f"family.graph: unknown {_shown(graph)} (known: {', '.join(FAMILIES)})")
    params = _generator_parameters(graph)
    _mapping(value, where, FAMILY_KEYS | set(params))
    if "agents" not in value:
        raise StudyError("family: missing 'agents' (the number of agents)")
    out: dict[str, Any] = {"graph": graph,
                           "agents": _whole(value["agents"], "family.agents", low=2, high=MAX_FAMILY_AGENTS),
                           "dof": _whole(value.get("dof", 2), "family.dof", high=64)}
    generator = {}
    for name, param in params.items():
        if name not in value:
            if param.default is inspect.Parameter.empty:
                raise StudyError(f"family: missing {name!r} (a {graph} needs it)")
            continue
        v = value[name]
        if name in ("w", "b", "delay"):
            generator[name] = _range(v, f"family.{name}", positive=True)
        elif name == "delay_step":
            generator[name] = None if v is None else _positive(v, "family.delay_step")
        elif isinstance(param.default, bool):
            if not isinstance(v, bool):
                raise StudyError(f"family.{name} must be true or false, got {_shown(v)}")
            generator[name] = v
        elif name == "p":                          # Erdős–Rényi's link probability
            generator[name] = _finite(v, "family.p")
            if not 0.0 <= generator[name] <= 1.0:
                raise StudyError(f"family.p must be a probability in [0, 1], got {_shown(v)}")
        else:                                      # degree, k, m: counts of links per agent, below n
            generator[name] = _whole(v, f"family.{name}", low=_COUNT_LOW.get(name, 0), high=out["agents"] - 1)
    if "delay_step" in params and "delay_step" not in value and isinstance(generator.get("delay", (0, 1)), tuple):
        # on the sample grid, sampled runs conserve eq. (5)'s quantity exactly (simulation.integrate)
        generator["delay_step"] = simulation.get("sample_period", parse_scenario({"agents": 1}).simulation.sample_period)
    _grid_holds(generator.get("delay"), generator.get("delay_step"), "family.delay")
    for key in ("w", "b", "delay"):                 # JSON-plain ranges
        if isinstance(generator.get(key), tuple):
            generator[key] = list(generator[key])
    out["generator"] = generator
    out["model"] = _family_model(value.get("model", {"kind": "double_integrator"}), out["dof"])
    initial = _mapping(value.get("initial", {}), "family.initial", {"q", "qdot"})
    out["initial"] = {k: list(_as_range(initial.get(k, [-1.0, 1.0]), f"family.initial.{k}")) for k in ("q", "qdot")}
    if "leader" in value:
        out["leader"] = _family_leader(value["leader"], out["dof"], out["agents"])
        _grid_holds(out["leader"]["delay"], generator.get("delay_step"), "family.leader.delay")
    return out


def _grid_holds(spec, step: float | None, where: str) -> None:
    """Refuse a [low, high] delay range that holds no whole multiple of the grid ``step``: its
    delays could not be on the grid and in the range (:func:`generators.on_grid`)."""
    if step is None or not isinstance(spec, (list, tuple)):
        return
    try:
        generators.on_grid(np.asarray(spec, dtype=float), step, spec)
    except ValueError as exc:
        raise StudyError(f"{where}: {exc}") from None


def _as_range(value, where: str) -> tuple[float, float]:
    r = _range(value, where, positive=False)
    return r if isinstance(r, tuple) else (r, r)


def _family_model(value, dof: int) -> dict:
    where = "family.model"
    spec = _mapping(value, where, {"kind", "links", "gravity"})
    kind = spec.get("kind", "planar2" if "links" in spec else "double_integrator")
    if kind == "double_integrator":
        stray = sorted(set(spec) - {"kind"})
        if stray:
            raise StudyError(f"{where}.{stray[0]} does not apply to a double_integrator")
        return {"kind": kind}
    if kind != "planar2":
        raise StudyError(f"{where}.kind must be double_integrator or planar2, got {_shown(kind)}")
    if dof != 2:
        raise StudyError(f"{where}: planar2 arms have dof 2, but family.dof = {dof}")
    if "links" not in spec:
        raise StudyError(f"{where}: a planar2 family needs 'links' (m1, m2, l1, lc1, lc2, I1, I2: numbers "
                         "or [low, high] ranges drawn per agent)")
    keys = ("m1", "m2", "l1", "lc1", "lc2", "I1", "I2")
    links = _mapping(spec["links"], f"{where}.links", set(keys))
    missing = [k for k in keys if k not in links]
    if missing:
        raise StudyError(f"{where}.links: missing {missing[0]!r} (needs {', '.join(keys)})")
    ranges = {k: list(_as_positive_range(links[k], f"{where}.links.{k}")) for k in keys}
    gravity = spec.get("gravity", 0.0)
    if not _is_number(gravity) or not math.isfinite(gravity) or gravity < 0:
        raise StudyError(f"{where}.gravity must be a finite number >= 0, got {_shown(gravity)}")
    return {"kind": kind, "links": ranges, "gravity": float(gravity)}


def _as_positive_range(value, where: str) -> tuple[float, float]:
    r = _range(value, where, positive=True)
    return r if isinstance(r, tuple) else (r, r)


def _family_leader(value, dof: int, n: int) -> dict:
    where = "family.leader"
    spec = _mapping(value, where, FAMILY_LEADER_KEYS)
    if "velocity" not in spec:
        raise StudyError(f"{where}: missing 'velocity' (the leader's constant velocity, {dof} numbers)")

    def vector(key, default):
        v = spec.get(key, default)
        if not isinstance(v, list) or len(v) != dof:
            raise StudyError(f"{where}.{key} must be a list of {dof} numbers (dof), got {_shown(v)}")
        return [_finite(x, f"{where}.{key}[{i}]") for i, x in enumerate(v)]

    out = {"velocity": vector("velocity", None), "position": vector("position", [0.0] * dof),
           "links": _whole(spec.get("links", 1), f"{where}.links", high=n)}
    for key, default in (("w", 1.0), ("b", None), ("delay", 0.5)):
        if key in spec or default is not None:
            r = _range(spec.get(key, default), f"{where}.{key}", positive=True)
            out[key] = list(r) if isinstance(r, tuple) else r
    return out


def _randomize(value) -> dict:
    spec = _mapping(value, "randomize", RANDOMIZE_KEYS)
    if not spec:
        raise StudyError(f"randomize must name at least one of {', '.join(sorted(RANDOMIZE_KEYS - {'delay_step'}))}")
    out = {}
    for key in ("w", "b", "delay"):
        if key in spec:
            out[key] = list(_as_positive_range(spec[key], f"randomize.{key}"))
    for key in ("q", "qdot"):
        if key in spec:
            out[key] = list(_as_range(spec[key], f"randomize.{key}"))
    if "delay_step" in spec:
        if "delay" not in spec:
            raise StudyError("randomize.delay_step needs randomize.delay")
        out["delay_step"] = None if spec["delay_step"] is None else _positive(spec["delay_step"], "randomize.delay_step")
        _grid_holds(out["delay"], out["delay_step"], "randomize.delay")
    return out


def _capabilities(axes: tuple[Axis, ...]) -> None:
    """Refuse, by name and before any work, axes whose models a study cannot run yet."""
    from .worker import STUDY_PROTOCOLS, installed_protocols
    baselines = [p for p in installed_protocols() if p not in STUDY_PROTOCOLS]
    why = (f"the baseline protocols ({', '.join(baselines)}) are installed but studies do not run them yet"
           if baselines else "this installation has no baseline protocols (delaycons.analysis.protocols)")
    for axis in axes:
        if axis.name == "beta":
            raise StudyError(f"axes.beta: beta is the second-order baseline protocol's velocity gain; {why}")
        if axis.name == "receiver":
            raise StudyError("axes.receiver: receiver policies (latest, buffer) need the real-link models, "
                             "which this installation does not have")
        if axis.name == "protocol":
            for value in axis.values:
                if value not in STUDY_PROTOCOLS:
                    raise StudyError(f"axes.protocol: {value!r} cannot be studied (studies run: "
                                     f"{', '.join(STUDY_PROTOCOLS)}; {why})")


def _try_first_task(spec: StudySpec) -> None:
    """Build the first task's scenario (and one per grid value of axes that touch the settings),
    so that a family or an override that cannot work is an error now, not a column of errors."""
    from .worker import build_scenario, WorkerStudy
    study = WorkerStudy.from_plain(spec.plain())
    tasks = spec.tasks()
    probe = [tasks[0]]
    for axis in spec.grid_axes:
        if axis.name in ("sample_period",):
            for value in axis.values:
                probe.append(Task(task=0, point=0, repeat=0, seed=tasks[0].seed,
                                  values=tuple({**dict(tasks[0].values), axis.name: value}.items())))
    for task in probe:
        try:
            build_scenario(study, task.plain())
        except (ScenarioError, ValueError) as exc:
            where = ", ".join(f"{k} = {v}" for k, v in task.values) or "the base"
            raise StudyError(f"the study's tasks cannot be built ({where}): {exc}") from None
