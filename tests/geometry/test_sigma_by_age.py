"""benchmarks/sigma_by_age.py: its buckets and shares (the study's table)."""

import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "benchmarks"))
from sigma_by_age import by_age  # noqa: E402


def test_answers_are_bucketed_by_age_and_shares_counted_against_their_sigma():
    rows = [
        (False, 0, 2.5, 1.0),  # start-up, 2.5 sigma off
        (False, 3, -0.5, 1.0),
        (True, 0, 12.0, 3.0),  # answered again: 4 sigma, > 10 deg with sigma < 5
        (False, 10, 1.5, 1.0),
        (False, 40, 0.2, 1.0),
        (False, 41, -3.5, 1.0),
    ]
    start, revised, hold, late = by_age(rows, known_after=8)
    assert (start["n"], revised["n"], hold["n"], late["n"]) == (2, 1, 1, 2)
    assert start["beyond_1sigma_pct"] == 50.0 and start["beyond_2sigma_pct"] == 50.0
    assert start["beyond_3sigma_pct"] == 0.0
    assert revised["beyond_3sigma_pct"] == 100.0 and revised["far_confident"] == 1
    assert hold["beyond_1sigma_pct"] == 100.0 and hold["beyond_2sigma_pct"] == 0.0
    assert late["beyond_3sigma_pct"] == 50.0 and late["far_confident"] == 0
