"""Reading a YAML or JSON document that a user wrote, with bounded time and memory.

Scenario and study files go through :func:`read_document`, which gives plain Python data
(dicts with string keys, lists, str, int, float, bool, None) or raises
:class:`DocumentError` with one line that says what is wrong and where:

* YAML is read by the YAML 1.2 core schema (``5e-3`` and ``1E6`` are numbers, ``1:30`` and
  ``yes`` are strings), with libyaml's C parser when PyYAML has it;
* a mapping may not hold the same key twice (YAML and JSON alike), and keys must be scalars;
* integers too long to be a number anyone means (over :data:`MAX_INT_DIGITS` digits) and
  floats beyond the float range read as infinities, which every numeric entry then refuses by
  name;
* nesting deeper than :data:`MAX_DEPTH` levels and aliases that expand to more than
  :data:`MAX_NODES` values (the "billion laughs") are refused before anything walks them.
"""
from __future__ import annotations

import json
import math
import re
from pathlib import Path

import yaml

__all__ = ["DocumentError", "MAX_DEPTH", "MAX_INT_DIGITS", "MAX_NODES", "parse_text", "read_document"]

#: Deepest nesting of lists and mappings accepted.
MAX_DEPTH = 64
#: Most values (scalars, list items, mapping entries) a document may expand to, aliases counted
#: as often as they are used.
MAX_NODES = 5_000_000
#: Integers with more digits than this read as infinity (Python refuses >4300 digits anyway).
MAX_INT_DIGITS = 400
#: Largest file read, in bytes.
MAX_BYTES = 512 * 1024 * 1024


class DocumentError(ValueError):
    """A file that is not a usable YAML/JSON document; the message says where."""


# ---------------------------------------------------------------------- YAML 1.2 core schema
_BaseLoader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)

_INT = re.compile(r"^(?:[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+)$")
_FLOAT = re.compile(r"^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"
                    r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$")


_NUMBER_START = frozenset("-+0123456789.")
_BOOLS = {"true": True, "True": True, "TRUE": True, "false": False, "False": False, "FALSE": False}
_NULLS = frozenset({"~", "null", "Null", "NULL", ""})
_STR, _SEQ, _MAP = "tag:yaml.org,2002:str", "tag:yaml.org,2002:seq", "tag:yaml.org,2002:map"
_INT_TAG, _FLOAT_TAG = "tag:yaml.org,2002:int", "tag:yaml.org,2002:float"
_BOOL_TAG, _NULL_TAG = "tag:yaml.org,2002:bool", "tag:yaml.org,2002:null"


class _Loader(_BaseLoader):
    """libyaml's parser (when present) with YAML 1.2 core-schema tag resolution.

    Only parsing and composing happen here; :func:`_construct` turns the node graph into data.
    """

    def resolve(self, kind, value, implicit):
        if kind is yaml.ScalarNode:
            if not implicit[0]:
                return _STR
            if value[:1] in _NUMBER_START:
                if _INT.match(value):
                    return _INT_TAG
                if _FLOAT.match(value):
                    return _FLOAT_TAG
            if value in _BOOLS:
                return _BOOL_TAG
            if value in _NULLS:
                return _NULL_TAG
            return _STR
        return _SEQ if kind is yaml.SequenceNode else _MAP


def _int_text(text: str) -> int | float:
    digits = text.lstrip("+-")
    if len(digits) > MAX_INT_DIGITS:
        return -math.inf if text.startswith("-") else math.inf
    if digits.startswith("0o"):
        value = int(digits[2:], 8)
    elif digits.startswith("0x"):
        value = int(digits[2:], 16)
    else:
        value = int(digits, 10)
    return -value if text.startswith("-") else value


def _float_text(text: str) -> float:
    lowered = text.lower()
    if lowered.endswith(".inf"):
        return -math.inf if lowered.startswith("-") else math.inf
    if lowered == ".nan":
        return math.nan
    return float(text)            # out-of-range magnitudes become +-inf, refused by name later


def _scalar(node):
    tag, value = node.tag, node.value
    if tag == _STR:
        return value
    if tag == _INT_TAG:
        return _int_text(value)
    if tag == _FLOAT_TAG:
        return _float_text(value)
    if tag == _BOOL_TAG:
        return _BOOLS.get(value, value.lower() == "true")
    if tag == _NULL_TAG:
        return None
    raise DocumentError(f"line {node.start_mark.line + 1}: the tag {tag!r} is not supported")


def _where(node) -> str:
    return f"line {node.start_mark.line + 1}"


def _construct(root):
    """Plain data from a composed node graph, in one iterative pass (no recursion limit).

    Refuses nesting deeper than MAX_DEPTH, aliases that refer to themselves or expand to more
    than MAX_NODES values (each node's expanded size is counted once, memoised by identity, so a
    billion-laughs document costs time linear in its text), non-scalar keys and repeated keys.
    """
    built: dict[int, object] = {}
    sizes: dict[int, int] = {}
    stack = [(root, 0, False)]
    while stack:
        node, depth, done = stack.pop()
        key = id(node)
        if depth > MAX_DEPTH:
            raise DocumentError(f"{_where(node)}: nested more than {MAX_DEPTH} levels deep")
        if not done:
            if key in built:
                continue
            if key in sizes:                               # entered but not finished: a cycle
                raise DocumentError(f"{_where(node)}: an alias refers to itself")
            if isinstance(node, yaml.ScalarNode):
                built[key], sizes[key] = _scalar(node), 1
                continue
            if node.tag not in (_SEQ, _MAP):
                raise DocumentError(f"{_where(node)}: the tag {node.tag!r} is not supported")
            sizes[key] = -1
            stack.append((node, depth, True))
            children = [c for pair in node.value for c in pair] if node.tag == _MAP else node.value
            for child in reversed(children):
                if sizes.get(id(child)) == -1:
                    raise DocumentError(f"{_where(child)}: an alias refers to itself")
                stack.append((child, depth + 1, False))
            continue
        if node.tag == _SEQ:
            items = node.value
            sizes[key] = total = 1 + sum(sizes[id(c)] for c in items)
            value = [built[id(c)] for c in items]
        else:
            total = 1
            value = {}
            for k_node, v_node in node.value:
                if not isinstance(k_node, yaml.ScalarNode):
                    kind = "list" if isinstance(k_node, yaml.SequenceNode) else "mapping"
                    raise DocumentError(f"{_where(k_node)}: a key must be a plain name, not a {kind}")
                k = built[id(k_node)]
                if k in value:
                    raise DocumentError(f"duplicate key {k!r} ({_where(k_node)})")
                value[k] = built[id(v_node)]
                total += 1 + sizes[id(v_node)]
            sizes[key] = total
        if total > MAX_NODES:
            raise DocumentError(f"aliases expand the document to more than {MAX_NODES:,} values")
        built[key] = value
    return built[id(root)]


def _load_yaml(text: str):
    loader = _Loader(text)
    try:
        node = loader.get_single_node()
        return None if node is None else _construct(node)
    finally:
        loader.dispose()


# ---------------------------------------------------------------------- JSON
def _unique_pairs(pairs):
    out = {}
    for key, value in pairs:
        if key in out:
            raise DocumentError(f"duplicate key {key!r}")
        out[key] = value
    return out


def _json_int(text: str):
    return _int_text(text)


def _load_json(text: str):
    return json.loads(text, object_pairs_hook=_unique_pairs, parse_int=_json_int)


def _check_depth(data) -> None:
    """JSON has no aliases; bound its nesting (the decoder recurses) and its size."""
    stack = [(data, 0)]
    count = 0
    while stack:
        value, depth = stack.pop()
        count += 1
        if count > MAX_NODES:
            raise DocumentError(f"the document holds more than {MAX_NODES:,} values")
        if depth > MAX_DEPTH:
            raise DocumentError(f"nested more than {MAX_DEPTH} levels deep")
        if isinstance(value, dict):
            stack.extend((v, depth + 1) for v in value.values())
        elif isinstance(value, list):
            stack.extend((v, depth + 1) for v in value)


# ---------------------------------------------------------------------- entry points
def parse_text(text: str, *, kind: str):
    """Parse ``text`` as ``kind`` ("yaml" or "json") into plain data; :class:`DocumentError` if not."""
    name = "JSON" if kind == "json" else "YAML"
    if "\x00" in text:
        raise DocumentError(f"not a valid {name} file (it holds a NUL character)")
    try:
        if kind == "json":
            data = _load_json(text)
            _check_depth(data)
            return data
        return _load_yaml(text)
    except DocumentError:
        raise
    except RecursionError:
        raise DocumentError(f"nested too deeply to read (more than {MAX_DEPTH} levels)") from None
    except (yaml.YAMLError, json.JSONDecodeError, ValueError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise DocumentError(f"not a valid {name} file ({first})") from None


def read_document(path):
    """Read ``path`` (``.json`` as JSON, anything else as YAML 1.2) into plain data.

    Raises :class:`DocumentError` for a missing or unreadable file, one larger than
    :data:`MAX_BYTES`, text that is not UTF-8 (a byte-order mark is allowed), and everything
    :func:`parse_text` refuses; the message starts with the path.
    """
    if str(path) == "":
        raise DocumentError("the file name is empty")           # Path("") would read as the folder "."
    path = Path(path)
    try:
        if path.is_dir():
            raise DocumentError(f"{path}: is a folder, not a file")
        size = path.stat().st_size
        if size > MAX_BYTES:
            raise DocumentError(f"{path}: {size / 2**20:.0f} MiB is larger than the {MAX_BYTES // 2**20} MiB "
                                "a scenario file may be")
        raw = path.read_bytes()
    except FileNotFoundError:
        raise DocumentError(f"{path}: no such file") from None
    except OSError as exc:
        raise DocumentError(f"{path}: cannot read: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise DocumentError(f"{path}: not UTF-8 text (byte {exc.start})") from None
    try:
        return parse_text(text, kind="json" if path.suffix.lower() == ".json" else "yaml")
    except DocumentError as exc:
        raise DocumentError(f"{path}: {exc}") from None
