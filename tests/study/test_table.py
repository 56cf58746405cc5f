"""The results log and the tables: repaired after a kill, refused when damaged, columns in order."""
import csv
import json

import pytest

from delaycons.reports.study.table import LogError, ResultsLog, columns, write_tables


def test_log_appends_and_repairs_a_cut_last_line(tmp_path):
    log = ResultsLog(tmp_path / "results.jsonl")
    assert log.read() == {}
    log.append([{"task": 1, "x": 1.5}, {"task": 0, "x": None}])
    with open(log.path, "ab") as fh:
        fh.write(b'{"task": 2, "x"')                 # a kill in the middle of a write
    assert set(log.read()) == {0, 1}
    assert log.path.read_bytes().endswith(b"\n")   # the cut line is gone, the next append is clean
    log.append([{"task": 2, "x": 3.0}])
    assert log.read()[2] == {"task": 2, "x": 3.0}


def test_a_damaged_line_inside_the_log_is_refused(tmp_path):
    path = tmp_path / "results.jsonl"
    path.write_text('{"task": 0}\nnot json\n{"task": 2}\n')
    with pytest.raises(LogError, match="line 2 is damaged"):
        ResultsLog(path).read()


def test_columns_follow_the_quantity_order_and_vector_components():
    rows = [{"task": 0, "point": 0, "repeat": 0, "seed": 5, "gain": 1.0, "error": "", "vbar_2": 0.2, "vbar_1": 0.1,
             "velocity_error": 1e-3, "sigma_v": 0.5, "vbar_10": 1.0, "timing": {"check": 0.1}, "zzz": 1},
            {"task": 1, "point": 0, "repeat": 1, "seed": 6, "gain": 1.0, "error": "simulate: boom"}]
    assert columns(rows, ("gain",)) == ["task", "point", "repeat", "seed", "gain", "error", "sigma_v", "vbar_1",
                                        "vbar_2", "vbar_10", "velocity_error", "zzz"]


def test_tables_are_sorted_by_task_and_exact(tmp_path):
    rows = [{"task": 1, "v": 0.1 + 0.2, "ok": True, "e": ""}, {"task": 0, "v": None, "ok": False, "e": "x"}]
    write_tables(rows, ["task", "v", "ok", "e"], tmp_path)
    with open(tmp_path / "results.csv", newline="") as fh:
        got = list(csv.DictReader(fh))
    assert [r["task"] for r in got] == ["0", "1"]
    assert float(got[1]["v"]) == 0.1 + 0.2 and got[0]["v"] == ""       # shortest repr round-trips
    pq = pytest.importorskip("pyarrow.parquet")
    table = pq.read_table(tmp_path / "results.parquet").to_pylist()
    assert table == [{"task": 0, "v": None, "ok": False, "e": "x"}, {"task": 1, "v": 0.1 + 0.2, "ok": True, "e": ""}]
    assert json.dumps(table)      # plain values
