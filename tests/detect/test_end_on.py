"""Accuracy regression of the shipped detector (pose model + refiner) on the rack seen
end-on, the view the fifth training run was made for (|theta| 75-85 deg, where the
near and far rods overlap and the previous model put junctions on the wrong rod).

Fixed seeded frames the training never saw (``detect.evaluate.END_ON_SETS``).  Measured
(``python benchmarks/bench_detector.py end-on --weights W``, 60 frames, the shipped
refiner and visibility stage): the 8-bit default ``rack_pose_int8.onnx`` 2.87 px mean
keypoint error, 9 frames with a point more than 15 px off or no rack; the float
``rack_pose.onnx`` it was made from 2.37 px, 5 frames.  The limits leave the spread
between the two forms of one trained model (0.5 px, 4 frames) again as margin: the
model before the end-on training run (8.7 px mean) fails them.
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
    assert s["mean_err_px"] < 3.5, s
    assert s["far_off_frames"] <= 12, s
