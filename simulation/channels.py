"""Real communication links: delay processes, packet losses, receivers and assumed delays.

The paper's links delay every signal by a constant, exactly known T_ij. Real links deliver
samples (Remark 1): the sample agent j sends at t_k = k h travels with its own delay d_ij,k,
is lost with probability p_ij, and the receiver decides which of the samples that have arrived
it uses. Receivers (:data:`RECEIVER_POLICIES`):

``latest``
    The newest sample that has arrived (the largest send time), held through losses. Samples
    may arrive out of order; one older than a sample already used is discarded, so what a
    receiver uses never moves backwards in send time.
``buffer`` with virtual delay D_ij (Remark 1, time-stamping)
    Every sample is played back exactly D_ij after it was sent; a sample that arrives later
    than that counts as lost (the previous one is held). When no delay the process can produce
    exceeds D_ij and nothing is lost, the link is again a constant, exactly known delay D_ij.

Delay processes (:data:`DELAY_PROCESSES`), per sample sent at t_k = k h:

``constant``  d_k = T (the paper's links)
``uniform``   d_k ~ U(min, max), independent draws
``sinusoid``  d_k = mean + amplitude sin(2 pi t_k / period)
``trace``     d_k = the k-th value of a recorded trace

Three delays per link, one owner each (:class:`Channel`):

* the **assumed** delay T̂_ij, what the compensation term 1 + sum_j w_ij T_ij of eq. (6)/(23)
  uses: given explicitly, else the constant delay, else the buffer's virtual delay, else (an
  unbuffered time-varying delay) the process mean;
* the **nominal** delay, the constant delay the analysis uses (eq. 5, the characteristic
  roots): the constant delay, else the buffer's virtual delay, else the assumed delay;
* the delays the samples actually see, which only a simulation measures.

Random draws come from one seed per scenario (:attr:`LinkChannels.seed`): the delay and loss
draws of link e (follower links in the network's order, then leader links) for sample k depend
only on (seed, e, k), so the same file and seed give the same run bit for bit, and two variants
of a scenario that differ only in their receivers see the same packets.
"""
from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import ClassVar

import numpy as np

__all__ = ["Channel", "ChannelSpecError", "ConstantDelay", "DEFAULT_SEED", "DELAY_PROCESSES",
           "DelayProcess", "LATEST", "LinkChannels", "RECEIVER_POLICIES", "Receiver", "SinusoidDelay",
           "TraceDelay", "UniformDelay", "ON_TIME_TOL"]

#: The seed of a scenario whose file gives none (random draws are reproducible by default).
DEFAULT_SEED = 0
#: A sample whose delay exceeds the buffer's by at most this relative amount is on time
#: (a trace value written as 0.8 must meet a buffer of 0.8).
ON_TIME_TOL = 1e-9
#: The receiver policies.
RECEIVER_POLICIES = ("latest", "buffer")


def _played_after(delay: float, step: float) -> float | None:
    """When a buffer's virtual delay ``delay`` (s) is not a whole number of sample periods
    ``step``: how long after sending a sampled receiver uses each sample (the next whole number
    of periods, s); None when it is a whole number (to 1e-9 relative)."""
    ratio = delay / step
    if abs(ratio - round(ratio)) <= 1e-9 * max(1.0, ratio):
        return None
    return math.ceil(ratio - 1e-9) * step


class ChannelSpecError(ValueError):
    """A link specification that cannot be used; the message names the entry."""


# ---------------------------------------------------------------------- delay processes
class DelayProcess(ABC):
    """The delay each sample of a link travels with (s); one subclass per ``kind``.

    Class attributes
    ----------------
    kind : str
        The scenario files' ``delay.kind``.
    spec_keys : frozenset of str
        The keys a file's ``delay`` mapping may hold besides ``kind``.
    random : bool
        Whether its delays are random draws (they then use the link's uniform numbers).
    """

    kind: ClassVar[str]
    spec_keys: ClassVar[frozenset] = frozenset()
    random: ClassVar[bool] = False

    @property
    @abstractmethod
    def bounds(self) -> tuple[float, float]:
        """(smallest, largest) delay it can produce (s)."""

    @property
    @abstractmethod
    def mean(self) -> float:
        """Its mean delay (s) over samples (the default assumed delay of an unbuffered link)."""

    @abstractmethod
    def late_fraction(self, limit: float) -> float:
        """The expected fraction of samples whose delay exceeds ``limit`` (s)."""

    @abstractmethod
    def describe(self) -> str:
        """One line, e.g. ``uniform 0.1..0.6 s``."""

    def check_run(self, samples: int, where: str) -> None:
        """Refuse a run of ``samples`` samples it cannot serve (a trace that is too short)."""

    @classmethod
    @abstractmethod
    def sampler(cls, members: Sequence["DelayProcess"], step: float) -> Callable[[int, int, np.ndarray], np.ndarray]:
        """A vectorised sampler for the links ``members`` (all of this kind).

        Returns f(first, count, u) -> (count, M) delays (s) of the samples k = first ..
        first + count - 1 (sent at t_k = k ``step``) of the M links, from u (count, M) uniform
        numbers in [0, 1) (used by random kinds only).
        """

    @classmethod
    @abstractmethod
    def from_spec(cls, spec: Mapping, *, where: str, number, read_trace) -> "DelayProcess":
        """Build from a file's ``delay`` mapping (``kind`` removed); ``number(value, where, ...)``
        reads a number (the loader's reader), ``read_trace(path, where)`` a trace's values."""


def _fraction_above(values: np.ndarray, limit: float) -> float:
    return float(np.mean(values > limit * (1.0 + ON_TIME_TOL))) if values.size else 0.0


@dataclass(frozen=True)
class ConstantDelay(DelayProcess):
    """d_k = ``value`` for every sample: the paper's constant delay (s, > 0)."""

    value: float
    kind: ClassVar[str] = "constant"

    def __post_init__(self):
        if not (math.isfinite(self.value) and self.value > 0):
            raise ChannelSpecError(f"a constant delay must be a finite number > 0, got {self.value}")

    @property
    def bounds(self):
        return float(self.value), float(self.value)

    @property
    def mean(self):
        return float(self.value)

    def late_fraction(self, limit):
        return 1.0 if self.value > limit * (1.0 + ON_TIME_TOL) else 0.0

    def describe(self):
        return f"constant {self.value:g} s"

    @classmethod
    def sampler(cls, members, step):
        value = np.array([p.value for p in members], dtype=float)
        return lambda first, count, u: np.broadcast_to(value, (count, value.size))

    @classmethod
    def from_spec(cls, spec, *, where, number, read_trace):
        return cls(number(spec.get("value"), f"{where}.value", positive=True))


@dataclass(frozen=True)
class UniformDelay(DelayProcess):
    """d_k ~ U(``low``, ``high``), drawn independently for every sample (s, 0 <= low <= high, high > 0)."""

    low: float
    high: float
    kind: ClassVar[str] = "uniform"
    spec_keys: ClassVar[frozenset] = frozenset({"min", "max"})
    random: ClassVar[bool] = True

    def __post_init__(self):
        if not (math.isfinite(self.low) and math.isfinite(self.high)):
            raise ChannelSpecError(f"uniform delay bounds must be finite, got {self.low}, {self.high}")
        if self.low < 0:
            raise ChannelSpecError(f"min must be >= 0, got {self.low}")
        if self.low > self.high:
            raise ChannelSpecError(f"min = {self.low:g} exceeds max = {self.high:g}")
        if self.high <= 0:
            raise ChannelSpecError(f"max must be > 0, got {self.high}")

    @property
    def bounds(self):
        return float(self.low), float(self.high)

    @property
    def mean(self):
        return 0.5 * (self.low + self.high)

    def late_fraction(self, limit):
        edge = limit * (1.0 + ON_TIME_TOL)
        if self.high <= edge:
            return 0.0
        if self.high == self.low:
            return 1.0
        return float(min(1.0, (self.high - max(edge, self.low)) / (self.high - self.low)))

    def describe(self):
        return f"uniform {self.low:g}..{self.high:g} s"

    @classmethod
    def sampler(cls, members, step):
        low = np.array([p.low for p in members], dtype=float)
        width = np.array([p.high for p in members], dtype=float) - low
        return lambda first, count, u: low + width * u

    @classmethod
    def from_spec(cls, spec, *, where, number, read_trace):
        for key in ("min", "max"):
            if key not in spec:
                raise ChannelSpecError(f"{where}: missing key {key!r} (a uniform delay needs min and max)")
        low = number(spec["min"], f"{where}.min", nonnegative=True)
        high = number(spec["max"], f"{where}.max", nonnegative=True)
        if low > high:
            raise ChannelSpecError(f"{where}: min = {low:g} exceeds max = {high:g}")
        if high <= 0:
            raise ChannelSpecError(f"{where}.max must be > 0, got {high}")
        return cls(low, high)


@dataclass(frozen=True)
class SinusoidDelay(DelayProcess):
    """d_k = ``mean`` + ``amplitude`` sin(2 pi t_k / ``period``) (s; 0 <= amplitude <= mean, period > 0)."""

    mean_delay: float
    amplitude: float
    period: float
    kind: ClassVar[str] = "sinusoid"
    spec_keys: ClassVar[frozenset] = frozenset({"mean", "amplitude", "period"})

    def __post_init__(self):
        for name in ("mean_delay", "amplitude", "period"):
            if not math.isfinite(getattr(self, name)):
                raise ChannelSpecError(f"a sinusoid delay's {name} must be finite")
        if self.mean_delay <= 0 or self.period <= 0:
            raise ChannelSpecError("a sinusoid delay's mean and period must be > 0")
        if not 0 <= self.amplitude <= self.mean_delay:
            raise ChannelSpecError(f"amplitude = {self.amplitude:g} must be in [0, mean = {self.mean_delay:g}] "
                                   "(a delay cannot be negative)")

    @property
    def bounds(self):
        return self.mean_delay - self.amplitude, self.mean_delay + self.amplitude

    @property
    def mean(self):
        return float(self.mean_delay)

    def late_fraction(self, limit):
        # the fraction of a period where mean + A sin(theta) > limit: arccos(x) / pi, x = (limit - mean) / A
        edge = limit * (1.0 + ON_TIME_TOL)
        if self.amplitude == 0:
            return 1.0 if self.mean_delay > edge else 0.0
        x = (edge - self.mean_delay) / self.amplitude
        return float(np.arccos(np.clip(x, -1.0, 1.0)) / np.pi)

    def describe(self):
        return f"sinusoid {self.mean_delay:g} ± {self.amplitude:g} s, period {self.period:g} s"

    @classmethod
    def sampler(cls, members, step):
        mean = np.array([p.mean_delay for p in members], dtype=float)
        amp = np.array([p.amplitude for p in members], dtype=float)
        omega = 2.0 * np.pi / np.array([p.period for p in members], dtype=float)

        def sample(first, count, u):
            t = (first + np.arange(count, dtype=float))[:, None] * step
            return mean + amp * np.sin(omega * t)
        return sample

    @classmethod
    def from_spec(cls, spec, *, where, number, read_trace):
        for key in ("mean", "amplitude", "period"):
            if key not in spec:
                raise ChannelSpecError(f"{where}: missing key {key!r} (a sinusoid delay needs mean, amplitude, period)")
        mean = number(spec["mean"], f"{where}.mean", positive=True)
        amp = number(spec["amplitude"], f"{where}.amplitude", nonnegative=True)
        period = number(spec["period"], f"{where}.period", positive=True)
        if amp > mean:
            raise ChannelSpecError(f"{where}: amplitude = {amp:g} exceeds mean = {mean:g} (the delay would be negative)")
        return cls(mean, amp, period)


@dataclass(frozen=True, eq=False)
class TraceDelay(DelayProcess):
    """d_k = ``values[k]``: a recorded trace, one delay (s, >= 0) per sample sent at t_k = k h.

    ``source`` names where it came from (for messages). A run must not send more samples than
    the trace holds.
    """

    values: np.ndarray
    source: str = "trace"
    kind: ClassVar[str] = "trace"
    spec_keys: ClassVar[frozenset] = frozenset({"file"})

    def __post_init__(self):
        arr = np.array(self.values, dtype=float).reshape(-1)
        if arr.size == 0:
            raise ChannelSpecError(f"{self.source} holds no delays")
        bad = np.flatnonzero(~np.isfinite(arr) | (arr < 0))
        if bad.size:
            raise ChannelSpecError(f"{self.source}: delay {bad[0] + 1} must be a finite number >= 0, got {arr[bad[0]]}")
        if arr.max() <= 0:
            raise ChannelSpecError(f"{self.source}: every delay is 0; a link needs a delay > 0")
        arr.setflags(write=False)
        object.__setattr__(self, "values", arr)

    @property
    def bounds(self):
        return float(self.values.min()), float(self.values.max())

    @property
    def mean(self):
        return float(self.values.mean())

    def late_fraction(self, limit):
        return _fraction_above(self.values, limit)

    def describe(self):
        return f"trace {self.source} ({self.values.size} samples, {self.values.min():g}..{self.values.max():g} s)"

    def check_run(self, samples, where):
        if samples > self.values.size:
            raise ChannelSpecError(f"{where}: the trace {self.source} holds {self.values.size} delays but the run "
                                   f"sends {samples} samples; give a longer trace or a shorter run")

    @classmethod
    def sampler(cls, members, step):
        length = max(p.values.size for p in members)
        table = np.zeros((length, len(members)))
        for col, p in enumerate(members):
            table[:p.values.size, col] = p.values
        return lambda first, count, u: table[first:first + count]

    @classmethod
    def from_spec(cls, spec, *, where, number, read_trace):
        if "file" not in spec:
            raise ChannelSpecError(f"{where}: missing key 'file' (a trace delay names a CSV file of delays)")
        path = spec["file"]
        if not isinstance(path, str) or not path:
            raise ChannelSpecError(f"{where}.file must be a file name, got {path!r}")
        values, source = read_trace(path, f"{where}.file")
        try:
            return cls(values, source)
        except ChannelSpecError as exc:     # e.g. every delay 0: name the link, as read_trace does
            raise ChannelSpecError(f"{where}.file: {exc}") from None


#: kind -> delay process class
DELAY_PROCESSES = {cls.kind: cls for cls in (ConstantDelay, UniformDelay, SinusoidDelay, TraceDelay)}


# ---------------------------------------------------------------------- receivers and channels
@dataclass(frozen=True)
class Receiver:
    """How a receiver picks among the samples that have arrived (module docstring).

    ``policy`` is ``"latest"`` or ``"buffer"``; ``delay`` is the buffer's virtual delay D (s,
    > 0) and only a buffer has one.
    """

    policy: str = "latest"
    delay: float | None = None

    def __post_init__(self):
        if self.policy not in RECEIVER_POLICIES:
            raise ChannelSpecError(f"receiver policy must be one of {', '.join(RECEIVER_POLICIES)}, got {self.policy!r}")
        if self.policy == "buffer":
            if self.delay is None or not (math.isfinite(self.delay) and self.delay > 0):
                raise ChannelSpecError(f"a buffer's delay must be a finite number > 0, got {self.delay}")
        elif self.delay is not None:
            raise ChannelSpecError("only a buffer receiver has a delay")

    def describe(self) -> str:
        return "latest sample" if self.policy == "latest" else f"buffer {self.delay:g} s"


#: The default receiver: the newest sample that has arrived.
LATEST = Receiver("latest")


@dataclass(frozen=True)
class Channel:
    """One link's delays, losses and receiver (module docstring).

    Attributes
    ----------
    process : DelayProcess
    loss : float
        Probability that a sample is lost, in [0, 1).
    receiver : Receiver
    assumed_given : float or None
        The assumed delay T̂ the file gives (s, > 0), or None for the default.
    where : str
        The file entry it came from (``edges[3]``, ``leader.edges[0]``), for messages.
    """

    process: DelayProcess
    loss: float = 0.0
    receiver: Receiver = LATEST
    assumed_given: float | None = None
    where: str = ""

    def __post_init__(self):
        if not isinstance(self.process, DelayProcess):
            raise ChannelSpecError(f"{self.where or 'channel'}: process must be a DelayProcess")
        if not (math.isfinite(self.loss) and 0.0 <= self.loss < 1.0):
            raise ChannelSpecError(f"{self.where or 'channel'}: loss must be in [0, 1), got {self.loss}")
        if self.assumed_given is not None and not (math.isfinite(self.assumed_given) and self.assumed_given > 0):
            raise ChannelSpecError(f"{self.where or 'channel'}: assumed_delay must be a finite number > 0, "
                                   f"got {self.assumed_given}")

    @property
    def buffered(self) -> bool:
        return self.receiver.policy == "buffer"

    @property
    def longest_wait(self) -> float:
        """The longest a sample of this link can wait before it is used or dropped (s): its
        buffer's delay, or the largest delay its process can produce."""
        return float(self.receiver.delay if self.buffered else self.process.bounds[1])

    @property
    def ideal(self) -> bool:
        """The paper's link: a constant delay, nothing lost, each sample used as it arrives."""
        return isinstance(self.process, ConstantDelay) and self.loss == 0.0 and not self.buffered

    @property
    def constant_equivalent(self) -> bool:
        """It delivers the constant delay :attr:`nominal_delay` exactly: the paper's link, or a
        buffer no delay of the process exceeds, without losses (Remark 1)."""
        if self.ideal:
            return True
        return (self.buffered and self.loss == 0.0
                and self.process.bounds[1] <= self.receiver.delay * (1.0 + ON_TIME_TOL))

    @property
    def assumed_delay(self) -> float:
        """T̂ of eq. (6)'s compensation term (s): given, or the constant delay, or the buffer's
        virtual delay, or the process mean."""
        if self.assumed_given is not None:
            return float(self.assumed_given)
        if self.buffered:
            return float(self.receiver.delay)
        return self.process.mean

    @property
    def nominal_delay(self) -> float:
        """The constant delay of the analysis (s): the constant delay, or the buffer's virtual
        delay, or the assumed delay."""
        if self.buffered:
            return float(self.receiver.delay)
        if isinstance(self.process, ConstantDelay):
            return float(self.process.value)
        return self.assumed_delay

    @property
    def mismatched(self) -> bool:
        """Eq. (6) compensates with a delay other than the nominal one."""
        return self.assumed_delay != self.nominal_delay

    @property
    def late_fraction(self) -> float:
        """Expected fraction of samples that arrive after the buffer plays them (0 unbuffered)."""
        return self.process.late_fraction(self.receiver.delay) if self.buffered else 0.0

    def describe(self) -> str:
        parts = [self.process.describe()]
        if self.loss:
            parts.append(f"loss {self.loss:g}")
        parts.append(self.receiver.describe())
        if self.assumed_given is not None:
            parts.append(f"assumed {self.assumed_given:g} s")
        return ", ".join(parts)


@dataclass(frozen=True)
class LinkChannels:
    """The channels of one scenario's links.

    Attributes
    ----------
    edges : tuple of Channel
        One per follower link, in the network's link order (``Network.to`` / ``Network.frm``).
    leader : tuple of Channel
        One per leader link, in ``Leader.to`` order.
    seed : int
        Seeds every random draw of the scenario (module docstring).
    """

    edges: tuple[Channel, ...]
    leader: tuple[Channel, ...] = ()
    seed: int = DEFAULT_SEED

    def __post_init__(self):
        object.__setattr__(self, "edges", tuple(self.edges))
        object.__setattr__(self, "leader", tuple(self.leader))
        if not all(isinstance(c, Channel) for c in self.edges + self.leader):
            raise ChannelSpecError("every link needs a Channel")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ChannelSpecError(f"seed must be a whole number >= 0, got {self.seed!r}")

    @classmethod
    def ideal_links(cls, network, *, seed: int = DEFAULT_SEED) -> "LinkChannels":
        """The paper's links of ``network``: its constant delays, nothing lost."""
        lead = network.leader
        return cls(edges=tuple(Channel(ConstantDelay(float(d)), where=f"link {i + 1}") for i, d in
                               enumerate(network.delay)),
                   leader=() if lead is None else tuple(Channel(ConstantDelay(float(d)), where=f"leader link {i + 1}")
                                                        for i, d in enumerate(lead.delay)),
                   seed=seed)

    @property
    def channels(self) -> tuple[Channel, ...]:
        """Follower links, then leader links."""
        return self.edges + self.leader

    @property
    def assumed_delay(self) -> np.ndarray:
        """(E,) T̂_ij of the follower links (s)."""
        return np.array([c.assumed_delay for c in self.edges], dtype=float)

    @property
    def leader_assumed_delay(self) -> np.ndarray:
        """(E0,) T̂_i0 of the leader links (s)."""
        return np.array([c.assumed_delay for c in self.leader], dtype=float)

    @property
    def nominal_delay(self) -> np.ndarray:
        """(E,) the follower links' nominal delays (s): what the network carries."""
        return np.array([c.nominal_delay for c in self.edges], dtype=float)

    @property
    def leader_nominal_delay(self) -> np.ndarray:
        return np.array([c.nominal_delay for c in self.leader], dtype=float)

    @property
    def longest_delay(self) -> float:
        """The longest a sample can wait before it is used or dropped (s): the largest delay a
        process can produce, or a buffer's delay (what packet delay lines must store)."""
        return max((c.longest_wait for c in self.channels), default=0.0)

    @property
    def ideal(self) -> bool:
        """Every link is the paper's (the assumed delays may still differ)."""
        return all(c.ideal for c in self.channels)

    @property
    def has_assumed(self) -> bool:
        """Some link's assumed delay is given explicitly."""
        return any(c.assumed_given is not None for c in self.channels)

    @property
    def mismatched(self) -> bool:
        """Some link's compensation uses a delay other than its nominal one."""
        return any(c.mismatched for c in self.channels)

    @property
    def random(self) -> bool:
        """Some draw is random (a random process or a loss)."""
        return any(c.process.random or c.loss > 0 for c in self.channels)

    def warnings(self, step: float | None = None) -> list[str]:
        """What a reader must know before trusting a run: buffers shorter than a delay their
        process can produce (with the expected fraction of late samples) and, given the sample
        period ``step`` (s), buffers that are not a whole number of samples (a sampled receiver
        then plays each sample at the next sample instant after its playback time)."""
        out = []
        for c in self.channels:
            if not c.buffered:
                continue
            hi = c.process.bounds[1]
            if hi > c.receiver.delay * (1.0 + ON_TIME_TOL):
                out.append(f"{c.where}: the buffer delay {c.receiver.delay:g} s is shorter than the largest delay "
                           f"its process can produce ({hi:g} s, {c.process.describe()}): about "
                           f"{100.0 * c.late_fraction:.3g}% of the samples arrive late and count as lost")
            if step is not None:
                played = _played_after(c.receiver.delay, step)
                if played is not None:
                    out.append(f"{c.where}: the buffer delay {c.receiver.delay:g} s is not a whole number of sample "
                               f"periods ({step:g} s): a sampled receiver uses each sample from "
                               f"{played:g} s after it was sent")
        return out

    def as_sampled(self, step: float) -> "LinkChannels":
        """The links as a sampled run with period ``step`` (s) delivers them.

        A lossless buffer that covers every delay of its process but whose virtual delay D is not
        a whole number of samples plays each sample at the first sample instant after D, i.e.
        ceil(D / h) h after it was sent, while eq. (6)/(23) still compensates with D: in that run
        it is the constant delay ceil(D / h) h with the assumed delay D (a delay mismatch). Every
        other link is kept as it is."""
        def delivered(c: Channel) -> Channel:
            if not (c.buffered and c.constant_equivalent):
                return c
            played = _played_after(c.receiver.delay, step)
            if played is None:
                return c
            return Channel(ConstantDelay(played), assumed_given=c.assumed_delay, where=c.where)
        return replace(self, edges=tuple(map(delivered, self.edges)), leader=tuple(map(delivered, self.leader)))

    def with_receiver(self, make: Callable[[Channel], Receiver]) -> "LinkChannels":
        """The same links, delays, losses and given assumed delays, each with receiver ``make(channel)``
        (the draws stay the same: they depend on the seed and the link only)."""
        return replace(self, edges=tuple(replace(c, receiver=make(c)) for c in self.edges),
                       leader=tuple(replace(c, receiver=make(c)) for c in self.leader))

    def covering_buffers(self, step: float) -> "LinkChannels":
        """Every link buffered at the smallest whole number of sample periods ``step`` (s) that
        covers the largest delay its process can produce, and compensated with that virtual
        delay: Remark 1's choice, every sample on time and every delay known."""
        def cover(c: Channel) -> Channel:
            virtual = max(1, math.ceil(c.process.bounds[1] / step * (1.0 - 1e-12))) * step
            return replace(c, receiver=Receiver("buffer", virtual), assumed_given=None)
        return replace(self, edges=tuple(map(cover, self.edges)), leader=tuple(map(cover, self.leader)))

    def nominal(self) -> "LinkChannels":
        """The paper's links at the nominal delays, compensated with the same assumed delays
        (what continuous mode can integrate for any channels)."""
        def constant(c: Channel) -> Channel:
            return Channel(ConstantDelay(c.nominal_delay), assumed_given=c.assumed_delay if c.mismatched else None,
                           where=c.where)
        return replace(self, edges=tuple(map(constant, self.edges)), leader=tuple(map(constant, self.leader)))

    def unbuffered(self) -> "LinkChannels":
        """Every link with the ``latest`` receiver."""
        return self.with_receiver(lambda c: LATEST)

    def check_run(self, samples: int) -> None:
        """Refuse a run of ``samples`` samples some process cannot serve."""
        for c in self.channels:
            c.process.check_run(samples, c.where)
