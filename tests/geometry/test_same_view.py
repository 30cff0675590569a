"""A rack at rest is one view, fused at most twice: recorded detections of fresh seed
2486, run 0, to 28 s, with the 8-bit pose model (``benchmarks/cached_detections.py cache
--seed 2486 --weights weights/rack_pose_int8.onnx``).  The rack holds at 57.3 deg from
11.5 s (the camera's 24th frame) to 27.5 s with 1 of 10 keypoints out of sight; fused
frame after frame, the same view's detection errors pulled the camera and the answers
drifted from 0.7 to 1.6 deg off."""

from pathlib import Path

import numpy as np
import pytest

from vibrack.geometry import views

from .recorded import replay_recording

DATA = Path(__file__).parent / "data" / "seed2486_run0_to28s_int8.npz"


def hold_errors(monkeypatch=None, same_view_deg=None) -> list[float]:
    """|error| (deg) of the answers in the hold's last 4 s (23.5-27.5 s)."""
    if same_view_deg is not None:
        monkeypatch.setattr(views, "SAME_VIEW_DEG", same_view_deg)
    out = replay_recording(DATA)
    late = [e for t, (e, _) in out.items() if 23.5 <= t <= 27.5]
    assert len(late) == 9 and None not in late, late
    return late


def test_the_hold_does_not_drift():
    """The hold's last 4 s within 1 deg (measured 0.6-0.7)."""
    assert max(hold_errors()) < 1.0


def test_fused_frame_after_frame_the_hold_drifts(monkeypatch):
    """Every frame fused (the rule off): 1.3-1.6 deg off by the hold's end."""
    errors = hold_errors(monkeypatch, same_view_deg=-1.0)
    assert np.mean(errors) > 1.2
    assert max(errors) == pytest.approx(1.5, abs=0.3)
