"""Accuracy regression of the shipped detector (pose model + refiner) on the rack seen
end-on, the view the fifth training run was made for (|theta| 75-85 deg, where the
near and far rods overlap and the previous model put junctions on the wrong rod).

Fixed seeded frames the training never saw (``detect.evaluate.END_ON_SETS``).  Measured
with the shipped weights (``python benchmarks/bench_detector.py end-on``): mean
keypoint error 3.3 px over 60 frames, 6 frames with a point more than 15 px off or no
rack; the previous default: 8.7 px, 11.
"""

import pytest

from vibrack.detect.runtime import DEFAULT_WEIGHTS

SHIPPED_POSE = DEFAULT_WEIGHTS  # the pose model the pipeline runs by default


@pytest.mark.skipif(not SHIPPED_POSE.is_file(), reason="no shipped pose weights")
def test_shipped_detector_on_end_on_racks():
    from vibrack.detect.evaluate import end_on_keypoint_errors
    from vibrack.detect.runtime import rack_detector

    s = end_on_keypoint_errors(rack_detector())
    assert s["frames"] >= 50
    assert s["mean_err_px"] < 6.0, s
    assert s["far_off_frames"] <= 9, s
