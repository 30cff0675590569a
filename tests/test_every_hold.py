"""``benchmarks/cached_detections.py replay --holds``: every vibration cycle's hold."""

from __future__ import annotations

import importlib.util
from pathlib import Path

from vibrack.evaluate.run import FrameScore, RunResult


def _cached_detections():
    path = Path(__file__).resolve().parents[1] / "benchmarks" / "cached_detections.py"
    spec = importlib.util.spec_from_file_location("cached_detections", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _frame(t, insertion, truth, answer, phase="vibrate", hidden=2):
    return FrameScore(0, t, phase, insertion, truth, answer, None, answer, None,
                      None if answer is not None else "inconsistent_keypoints",
                      hidden_keypoints=hidden)  # fmt: skip


def test_every_hold_is_listed_in_time_order_with_its_worst_second_and_bias(capsys):
    result = RunResult(
        frames=[
            # insertion 3 vibrates first (10-11.5 s), insertion 0 later (40-41.5 s)
            _frame(9.5, 3, 10.0, 14.0, phase="insert"),  # not part of the hold
            _frame(10.0, 3, 10.0, 10.5),
            _frame(10.5, 3, 10.0, 10.5),
            _frame(11.0, 3, 10.0, 12.0),
            _frame(11.5, 3, 10.0, None),  # refused: second 11 is 12.0 alone
            _frame(40.0, 0, -89.5, 89.9),  # across the +-90 wrap: 0.6 deg off
            _frame(40.5, 0, -89.5, 89.9),
        ]
    )
    _cached_detections().print_every_hold(result)
    lines = [line for line in capsys.readouterr().out.splitlines() if "hold:" in line]
    assert len(lines) == 2
    assert "insertion 3 from  10.0 s" in lines[0] and "insertion 0 from  40.0 s" in lines[1]
    assert "worst second 2.00 deg, mean +1.25 deg, 1 refused" in lines[0]
    assert "worst second 0.60 deg, mean -0.60 deg, 0 refused" in lines[1]
