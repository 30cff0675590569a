"""A further look must follow the rack's motion: recorded detections of fresh seed 9625,
run 1, to 8 s, with the 8-bit pose model (``benchmarks/cached_detections.py cache --seed
9625 --weights weights/rack_pose_int8.onnx``).  The rack turns at ~12 deg/s and is mostly
hidden from 4 s on; at 5 s the first look is refused and the mirrored look, one edge
put on the wrong rod, fits four points of one face 16.4 deg off: 6.9 deg from the last
answer, within the jump allowance, but 18.9 deg from where the turn puts it."""

from pathlib import Path

import numpy as np
import pytest

from vibrack.geometry import AngleEstimator, frame_gates
from vibrack.geometry.angles import rack_angle_error_deg

DATA = Path(__file__).parent / "data" / "seed9625_run1_to8s_int8.npz"


class CachedLooks:
    """A frame's recorded further looks (mirrored, then the other crops)."""

    def __init__(self, looks):
        self.looks = looks

    def looks_again(self, _frame):
        for kp in self.looks:
            yield None if np.isnan(kp).all() else (kp, None, 1, "recorded")


def replay() -> dict[float, tuple[float | None, str | None, str | None]]:
    """{t: (|error| deg or None, reason, second look)} of the recorded frames through the
    pipeline's solve, further looks included."""
    from vibrack.pipeline import solve_with_second_look
    from vibrack.sim.model import installed_camera_placement
    from vibrack.sim.scenario import load_scenario
    from vibrack.sources import Frame

    rec = np.load(DATA)
    placement = installed_camera_placement(load_scenario(None, seed=int(rec["seed"])))
    W, H = (int(v) for v in rec["size"])
    est = AngleEstimator(placement=placement)
    out = {}
    for i, (kp, t) in enumerate(zip(rec["kp"], rec["t"], strict=True)):
        if np.isnan(kp).all():
            continue
        frame = Frame(i, float(t), np.zeros((H, W, 1), np.uint8))
        r, _ = solve_with_second_look(est, kp, frame, CachedLooks(rec["kp_looks"][i]), "r")
        error = abs(rack_angle_error_deg(r.angle_deg, float(rec["truth"][i]))) if r.ok else None
        out[round(float(t), 1)] = (error, r.reason, r.extra.get("second_look"))
    return out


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
