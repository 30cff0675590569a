"""Replaying a recorded run of detections through the pipeline's solve.

A recording (``tests/geometry/data/seed*_run*.npz``, cut from ``benchmarks/
cached_detections.py cache``) holds, per frame: t (s), the true angle (deg), the first
look's keypoints (10, 3; NaN without a rack) and the further looks (5, 10, 3), with the
image size and the scenario seed whose camera placement the solver is given."""

from pathlib import Path

import numpy as np

from vibrack.angles import rack_angle_error_deg
from vibrack.geometry import AngleEstimator, AngleResult


class CachedLooks:
    """A frame's recorded further looks (mirrored, then the other crops), as
    ``DetectorKeypoints.looks_again`` gives them."""

    def __init__(self, looks):
        self.looks = looks

    def looks_again(self, _frame):
        for kp in self.looks:
            yield None if np.isnan(kp).all() else (kp, None, 1, "recorded")


def further_looks(rec, i: int) -> np.ndarray:
    """Frame ``i``'s recorded further looks (K, 10, 3): all of them, the mirrored one
    alone (older recordings), or none."""
    if "kp_looks" in rec:
        return rec["kp_looks"][i]
    if "kp_mirror" in rec:
        return rec["kp_mirror"][i][None]
    return np.empty((0, 10, 3))


def replay_recording(path: Path) -> dict[float, tuple[float | None, AngleResult]]:
    """{t (s, 1 decimal): (|error| deg or None when refused, the result)} of every frame
    with a rack, through ``solve_with_second_look`` (further looks included)."""
    from vibrack.pipeline import solve_with_second_look
    from vibrack.pipeline.sources import Frame
    from vibrack.sim.model import installed_camera_placement
    from vibrack.sim.scenario import load_scenario

    rec = np.load(path)
    placement = installed_camera_placement(load_scenario(None, seed=int(rec["seed"])))
    W, H = (int(v) for v in rec["size"])
    est = AngleEstimator(placement=placement)
    out = {}
    for i, (kp, t) in enumerate(zip(rec["kp"], rec["t"], strict=True)):
        if np.isnan(kp).all():
            continue
        frame = Frame(i, float(t), np.zeros((H, W, 1), np.uint8))
        r, _ = solve_with_second_look(est, kp, frame, CachedLooks(further_looks(rec, i)), "r")
        error = abs(rack_angle_error_deg(r.angle_deg, float(rec["truth"][i]))) if r.ok else None
        out[round(float(t), 1)] = (error, r)
    return out
