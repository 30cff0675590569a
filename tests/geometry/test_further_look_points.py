"""A further look needs four sure points, two on the cuboid: recorded detections of fresh
seed 4414, run 0, to 44 s, with the 8-bit pose model (``benchmarks/cached_detections.py
cache --seed 4414 --weights weights/rack_pose_int8.onnx``).  The rack comes to rest at
66 deg mostly hidden, is out of sight at 41.0 and 41.5 s, and at 42.0 s the first look
is refused; the mirrored look's three sure points (one mount point 11 px off, two
junctions) fit at 1 px RMS 10.9 deg off."""

from pathlib import Path

import pytest

from vibrack.geometry import frame_gates

from .recorded import replay_recording

DATA = Path(__file__).parent / "data" / "seed4414_run0_to44s_int8.npz"


def test_a_further_look_on_three_points_is_not_taken():
    """Every answer from 5 s on (the camera known) within 3 deg; 42.0 s refused, or
    answered from a look with enough points, not 10.9 deg off."""
    out = replay_recording(DATA)
    assert 42.0 in out
    late = {t: e for t, (e, _) in out.items() if t >= 5.0}
    answered = [e for e in late.values() if e is not None]
    assert len(answered) >= len(late) - 3, late
    assert max(answered) < 3.0, sorted(answered)[-3:]


def test_with_the_known_cameras_minimum_the_mirrored_look_is_taken(monkeypatch):
    """The further look's own minimum is what refuses it (so the test above can fail)."""
    monkeypatch.setattr(frame_gates, "MIN_KEYPOINTS_FURTHER_LOOK", (2, 2))
    error, result = replay_recording(DATA)[42.0]
    assert result.extra.get("second_look") == "answered"
    assert error == pytest.approx(10.9, abs=1.0)
