"""Benchmarks keep what they print (benchmarks/results.py)."""

import json
import sys

from tests.conftest import REPO

sys.path.insert(0, str(REPO / "benchmarks"))
from results import parse_tables, recorded  # noqa: E402

PRINTED = """machine: x86_64, 2 cores

| stage | per frame ms | frames/s |
|---|---|---|
| physics | 6.2 | **161.4** |
| full frame | 151.4 | 6.6 |

after the table
"""


def test_tables_are_parsed_with_numbers_as_numbers():
    (table,) = parse_tables(PRINTED)
    assert table["title"] == "machine: x86_64, 2 cores"
    assert table["columns"] == ["stage", "per frame ms", "frames/s"]
    assert table["rows"] == [["physics", 6.2, 161.4], ["full frame", 151.4, 6.6]]


def test_a_finished_run_is_written_a_failed_one_is_not(tmp_path, monkeypatch):
    monkeypatch.setenv("VIBRACK_RESULTS_DIR", str(tmp_path))
    with recorded("demo_bench"):
        print(PRINTED)
    rec = json.loads((tmp_path / "demo_bench.json").read_text())
    assert rec["benchmark"] == "demo_bench" and rec["tables"][0]["rows"][1][2] == 6.6
    assert rec["stdout"].startswith("machine") and rec["commit"]
    try:
        with recorded("failed_bench"):
            raise RuntimeError("the run fails")
    except RuntimeError:
        pass
    assert not (tmp_path / "failed_bench.json").exists()
