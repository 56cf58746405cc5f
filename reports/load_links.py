"""The link keys of a scenario file: delay processes, losses, receivers, assumed delays, seed.

Per follower link (``edges[k]``) and per leader link (``leader.edges[k]``)::

    delay: 0.5                                    # constant (the paper's links), or a process:
    delay: {kind: uniform, min: 0.1, max: 0.6}    # each sample's delay drawn independently
    delay: {kind: sinusoid, mean: 0.4, amplitude: 0.2, period: 5.0}
    delay: {kind: trace, file: delays.csv}        # one delay (s) per sample sent, in order;
                                                  # the path is relative to the scenario file
    loss: 0.1                                     # each sample lost with this probability, [0, 1)
    assumed_delay: 0.45                           # the T_ij eq. (6) compensates with
    receiver: {policy: latest}                    # or {policy: buffer, delay: 0.8} (Remark 1)

Top level: ``receiver:`` (every link's, unless a link gives its own) and ``seed:`` (a whole
number >= 0 seeding every random draw; default :data:`simulation.channels.DEFAULT_SEED`).
The meaning of every key is in :mod:`simulation.channels`.

A trace file holds one delay per line (s, >= 0); blank lines, lines starting with ``#`` and
one header line of words (e.g. ``delay``) are skipped.
"""
from __future__ import annotations

import re
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

from delaycons.simulation.channels import (DELAY_PROCESSES, LATEST, Channel, ChannelSpecError, ConstantDelay,
                                           Receiver)

__all__ = ["LINK_KEYS", "RECEIVER_KEYS", "TOP_LINK_KEYS", "read_channel", "read_receiver", "read_seed",
           "read_trace"]

#: Keys a link may hold besides its endpoints and weights.
LINK_KEYS = frozenset({"delay", "loss", "assumed_delay", "receiver"})
#: Top-level keys about links.
TOP_LINK_KEYS = frozenset({"receiver", "seed"})
#: Keys of a ``receiver`` mapping.
RECEIVER_KEYS = frozenset({"policy", "delay"})
#: Largest seed accepted (fits a JSON integer exactly and numpy's SeedSequence).
MAX_SEED = 2**63 - 1
#: Largest trace file read (bytes): about 10^7 delays.
MAX_TRACE_BYTES = 256 * 2**20

_HEADER = re.compile(r"^[A-Za-z_][A-Za-z0-9_ ()\[\]/.-]*$")


def read_seed(value, where: str = "seed") -> int:
    """A seed: a whole number in [0, 2^63)."""
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= MAX_SEED:
        raise ChannelSpecError(f"{where} must be a whole number in [0, 2^63), got {value!r}")
    return int(value)


def read_receiver(spec, where: str, *, number, mapping) -> Receiver:
    """``{policy: latest}`` or ``{policy: buffer, delay: D}`` (D > 0, s)."""
    spec = mapping(spec, where, set(RECEIVER_KEYS))
    if "policy" not in spec:
        raise ChannelSpecError(f"{where}: missing key 'policy' (latest or buffer)")
    policy = spec["policy"]
    if policy == "latest":
        if "delay" in spec:
            raise ChannelSpecError(f"{where}.delay does not apply to the latest policy (only a buffer has a delay)")
        return LATEST
    if policy == "buffer":
        if "delay" not in spec:
            raise ChannelSpecError(f"{where}: missing key 'delay' (a buffer plays samples back that long after "
                                   "they were sent)")
        return Receiver("buffer", number(spec["delay"], f"{where}.delay", positive=True))
    raise ChannelSpecError(f"{where}.policy must be latest or buffer, got {policy!r}")


def read_trace(path_text: str, where: str, base: Path | None) -> tuple[np.ndarray, str]:
    """The delays of a trace file (s), and its name for messages.

    ``path_text`` is relative to ``base`` (the scenario file's folder; None: the working folder).
    """
    path = Path(path_text)
    if not path.is_absolute() and base is not None:
        path = base / path
    if not path.exists():
        raise ChannelSpecError(f"{where}: the trace file {path} does not exist")
    if not path.is_file():
        raise ChannelSpecError(f"{where}: the trace {path} is not a file")
    try:
        if path.stat().st_size > MAX_TRACE_BYTES:
            raise ChannelSpecError(f"{where}: the trace file {path} is larger than {MAX_TRACE_BYTES // 2**20} MiB")
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ChannelSpecError(f"{where}: the trace file {path} is not UTF-8 text") from None
    except OSError as exc:
        raise ChannelSpecError(f"{where}: cannot read the trace file {path} ({exc.strerror or exc})") from None
    values = []
    header_seen = False
    for number, raw in enumerate(text.splitlines(), 1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        fields = [f.strip() for f in line.split(",")]
        if len(fields) != 1:
            raise ChannelSpecError(f"{where}: {path.name} line {number}: expected one delay (s) per line, got "
                                   f"{len(fields)} columns")
        try:
            value = float(fields[0])
        except ValueError:
            if not values and not header_seen and _HEADER.match(fields[0]):
                header_seen = True            # a column name such as "delay"
                continue
            raise ChannelSpecError(f"{where}: {path.name} line {number}: {fields[0][:40]!r} is not a delay "
                                   "in seconds") from None
        if not np.isfinite(value) or value < 0:
            raise ChannelSpecError(f"{where}: {path.name} line {number}: a delay must be a finite number >= 0, "
                                   f"got {fields[0][:40]}")
        values.append(value)
    if not values:
        raise ChannelSpecError(f"{where}: the trace file {path.name} holds no delays")
    return np.array(values, dtype=float), path.name


def read_channel(link: Mapping, where: str, *, receiver: Receiver | None, base: Path | None,
                 number: Callable, mapping: Callable) -> Channel:
    """One link's channel from its file entry (the keys of :data:`LINK_KEYS`).

    ``receiver`` is the file's top-level receiver (None: ``latest``); ``number`` and ``mapping``
    are the loader's readers, so that numbers and mappings follow one set of rules.
    """
    spec = link["delay"]
    if isinstance(spec, Mapping):
        kinds = {k: cls for k, cls in DELAY_PROCESSES.items() if k != "constant"}
        kind = spec.get("kind")
        if not isinstance(kind, str) or kind not in kinds:     # a list or mapping is unhashable
            raise ChannelSpecError(f"{where}.delay.kind must be one of {', '.join(kinds)}, got {kind!r}")
        cls = kinds[kind]
        mapping(spec, f"{where}.delay", set(cls.spec_keys) | {"kind"})
        process = cls.from_spec({k: v for k, v in spec.items() if k != "kind"}, where=f"{where}.delay",
                                number=number, read_trace=lambda path, at: read_trace(path, at, base))
    else:
        process = ConstantDelay(number(spec, f"{where}.delay", positive=True))
    loss = number(link.get("loss", 0.0), f"{where}.loss", nonnegative=True)
    if loss >= 1.0:
        raise ChannelSpecError(f"{where}.loss must be in [0, 1) (a probability below 1), got {loss}")
    assumed = (number(link["assumed_delay"], f"{where}.assumed_delay", positive=True)
               if "assumed_delay" in link else None)
    rec = (read_receiver(link["receiver"], f"{where}.receiver", number=number, mapping=mapping)
           if "receiver" in link else (receiver or LATEST))
    try:
        return Channel(process, loss=loss, receiver=rec, assumed_given=assumed, where=where)
    except ChannelSpecError as exc:
        raise ChannelSpecError(f"{where}: {exc}") from None
