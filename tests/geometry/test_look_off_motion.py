"""A further look must follow the rack's motion: recorded detections of fresh seed 9625,
run 1, to 8 s, with the 8-bit pose model (``benchmarks/cached_detections.py cache --seed
9625 --weights weights/rack_pose_int8.onnx``).  The rack turns at ~12 deg/s and is mostly
hidden from 4 s on; at 5 s the first look is refused and the mirrored look, one edge
put on the wrong rod, fits four points of one face 16.4 deg off: 6.9 deg from the last
answer, within the jump allowance, but 18.9 deg from where the turn puts it."""

from pathlib import Path

import pytest

from vibrack.geometry import frame_gates

from .recorded import replay_recording

DATA = Path(__file__).parent / "data" / "seed9625_run1_to8s_int8.npz"


def replay() -> dict[float, tuple[float | None, str | None, str | None]]:
    """{t: (|error| deg or None, reason, second look)} of the recorded frames."""
    return {
        t: (e, r.reason, r.extra.get("second_look")) for t, (e, r) in replay_recording(DATA).items()
    }


def test_a_further_look_off_the_racks_motion_is_not_taken():
    """Every answer within 3 deg of the truth; 5 s answered from a look that follows the
    turn (or refused), not from the mirrored one 16 deg off."""
    out = replay()
    assert 5.0 in out
    answered = {t: e for t, (e, _, _) in out.items() if e is not None}
    assert len(answered) >= len(out) - 2, out
    assert max(answered.values()) < 3.0, out


def test_without_the_motion_check_the_mirrored_look_is_taken(monkeypatch):
    """The check is what makes the difference (so the test above can fail)."""
    monkeypatch.setattr(frame_gates, "MAX_LOOK_OFF_MOTION_DEG", 1e9)
    error, _, look = replay()[5.0]
    assert look == "answered" and error == pytest.approx(16.4, abs=1.0)
