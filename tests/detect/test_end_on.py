"""Accuracy regression of the shipped detector (pose model + refiner) on the rack seen
end-on, the view the fourth training run was made for (|theta| 75-85 deg, where the
near and far rods overlap and the previous model put junctions on the wrong rod).

Fixed seeded frames the training never saw (seeds 4343 / 4344; training used 1000,
1300, 1400-1402).  Measured with the shipped weights: mean keypoint error 3.8 px over
58 frames, 6 frames with a point more than 15 px off; the previous default: 9.1 px, 11.
"""

from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
SHIPPED_POSE = REPO / "weights" / "rack_pose.onnx"


@pytest.mark.skipif(not SHIPPED_POSE.is_file(), reason="no shipped pose weights")
def test_shipped_detector_on_end_on_racks():
    from vibrack.detect.runtime import rack_detector
    from vibrack.sim.scenario import Scenario
    from vibrack.sources import SimulatorSource

    det = rack_detector()
    per_frame, far_off, frames = [], 0, 0
    for lo, hi, seed in ((75.0, 85.0, 4343), (-85.0, -75.0, 4344)):
        sc = Scenario(seed=seed, frames=30, fps=0.5, vibration={"random_angle_range_deg": (lo, hi)})
        for frame in SimulatorSource(sc):
            gt = frame.meta["sim"].labels.keypoints_2d
            if frame.meta["sim"].labels.box_xyxy is None:
                continue
            frames += 1
            d = det.detect(frame.image)
            if d is None:
                far_off += 1
                continue
            vis = gt[:, 2] == 2
            err = np.linalg.norm(d.keypoints[vis, :2] - gt[vis, :2], axis=1)
            per_frame.append(err.mean())
            far_off += int(err.max() > 15.0)
    assert frames >= 50
    assert np.mean(per_frame) < 6.0, np.mean(per_frame)
    assert far_off <= 9, far_off
