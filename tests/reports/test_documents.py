"""Reading users' YAML and JSON: YAML 1.2 numbers, unique scalar keys, bounded nesting and
alias expansion, numbers out of range; each refusal is one line naming the place."""
from __future__ import annotations

import math
import time

import pytest

from delaycons.reports.documents import MAX_DEPTH, DocumentError, parse_text, read_document


@pytest.mark.parametrize("text, value", [
    ("x: 5e-3", 5e-3), ("x: 1E6", 1e6), ("x: -2.5e+1", -25.0), ("x: .5", 0.5), ("x: 12", 12),
    ("x: 0x1F", 31), ("x: 0o17", 15), ("x: .inf", math.inf), ("x: -.Inf", -math.inf),
    ("x: 1:30", "1:30"),          # YAML 1.1 read this as 90 (sexagesimal); 1.2 as a string
    ("x: yes", "yes"), ("x: on", "on"), ("x: true", True), ("x: ~", None), ("x: 2001-12-14", "2001-12-14"),
    ("x: 1e400", math.inf),       # beyond the float range: refused by name where a number is needed
    ("x: " + "9" * 5000, math.inf),
])
def test_yaml_core_schema_scalars(text, value):
    assert parse_text(text, kind="yaml") == {"x": value}


def test_json_big_integer_and_float():
    data = parse_text('{"a": ' + "7" * 5000 + ', "b": 1e400, "c": 3}', kind="json")
    assert data == {"a": math.inf, "b": math.inf, "c": 3}


@pytest.mark.parametrize("text, kind", [("a: 1\nb: 2\na: 3\n", "yaml"), ('{"w": -5, "w": 1}', "json")])
def test_duplicate_keys_refused(text, kind):
    with pytest.raises(DocumentError, match="duplicate key 'a'|duplicate key 'w'"):
        parse_text(text, kind=kind)


def test_complex_key_refused():
    with pytest.raises(DocumentError, match="line 1: a key must be a plain name"):
        parse_text("? [a, b]\n: 1\n", kind="yaml")


@pytest.mark.parametrize("kind", ["yaml", "json"])
def test_deep_nesting_refused(kind):
    for depth in (200, 1000):           # libyaml itself stops flow nesting at 1000 levels
        text = "[" * depth + "]" * depth
        with pytest.raises(DocumentError, match="nested|flow level"):
            parse_text(text if kind == "json" else "x: " + text, kind=kind)
    ok = "[" * (MAX_DEPTH - 2) + "]" * (MAX_DEPTH - 2)
    parse_text(ok, kind=kind)


def test_billion_laughs_refused_quickly():
    lines = ['a0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    for k in range(1, 10):
        prev = f"*a{k - 1}"
        lines.append(f"a{k}: &a{k} [{', '.join([prev] * 9)}]")
    lines.append("description: *a9")
    start = time.perf_counter()
    with pytest.raises(DocumentError, match="aliases expand"):
        parse_text("\n".join(lines), kind="yaml")
    assert time.perf_counter() - start < 5.0     # linear in the text, not in the 9^10 expansion


def test_recursive_alias_refused():
    with pytest.raises(DocumentError, match="refers to itself"):
        parse_text("a: &x [1, *x]\n", kind="yaml")


def test_files(tmp_path):
    (tmp_path / "bom.yaml").write_bytes(b"\xef\xbb\xbfagents: 2\n")
    assert read_document(tmp_path / "bom.yaml") == {"agents": 2}
    (tmp_path / "latin.yaml").write_bytes("name: caf\xe9\n".encode("latin-1"))
    with pytest.raises(DocumentError, match="latin.yaml: not UTF-8"):
        read_document(tmp_path / "latin.yaml")
    (tmp_path / "nul.yaml").write_bytes(b"agents: 2\x00\n")
    with pytest.raises(DocumentError, match="NUL"):
        read_document(tmp_path / "nul.yaml")
    with pytest.raises(DocumentError, match="no such file"):
        read_document(tmp_path / "missing.yaml")
    with pytest.raises(DocumentError, match="is a folder"):
        read_document(tmp_path)
    with pytest.raises(DocumentError, match="the file name is empty"):     # not the folder "."
        read_document("")
