"""Points the visibility stage calls hidden: left out of the robust fit, taken back as
guesses for a camera's start-up and for the paper's recipe."""

from dataclasses import replace

import numpy as np

from vibrack.angles import rack_angle_error_deg
from vibrack.geometry import AngleEstimator
from vibrack.geometry.synthetic import cab_sequence
from vibrack.pipeline.looks import (
    GUESSED_POINT_WEIGHT,
    guessed_point_weights,
    keypoint_weights,
    solve_with_second_look,
)
from vibrack.pipeline.sources import Frame


def test_a_point_called_hidden_is_left_out_or_taken_as_a_guess():
    kp = np.zeros((10, 3))
    kp[:, 2] = [1.0, 0.01, 0.0, 0.5, 0.2, 1, 1, 1, 1, 1]  # 0.01: called hidden; 0: not placed
    assert np.allclose(keypoint_weights(kp)[:5], [1.0, 0, 0, 0.5, 0])
    g = GUESSED_POINT_WEIGHT
    assert np.allclose(guessed_point_weights(kp)[:5], [1.0, g, 0, 0.5, g])


def _kp(obs, hidden):
    kp = np.column_stack([obs.xy, np.ones(10)])
    kp[hidden, 2] = 0.01  # the visibility stage's floor: placed, not seen
    return kp


def test_a_camera_starts_from_guesses_and_then_leaves_them_out():
    """A camera's first frame with its mount points called hidden cannot start from the
    seen points alone (missing_keypoints); it starts the camera from the guesses (and is
    refused as too uncertain, or answered).  Once the camera is known a frame with one
    seen cuboid point is refused, not answered from guesses."""
    frames = cab_sequence(np.random.default_rng(71), 40, 0.5, sequence="c")
    est = AngleEstimator()
    W, H = frames[0].obs.image_size
    image = np.zeros((H, W, 1), np.uint8)
    first, _ = solve_with_second_look(
        est, _kp(frames[0].obs, [0, 1, 5]), Frame(0, 0.0, image), sequence="c"
    )
    assert first.ok or first.reason == "uncertain_angle", first.message
    assert est.start_up_pending("c")  # the camera was started from it
    kp = _kp(frames[0].obs, [0, 1, 5])
    alone = AngleEstimator().solve(replace(frames[0].obs, confidence=keypoint_weights(kp)))
    assert alone.reason == "missing_keypoints"  # the seen points alone
    for i, fr in enumerate(frames[1:30], start=1):
        r, _ = solve_with_second_look(est, _kp(fr.obs, []), Frame(i, fr.obs.t, image), sequence="c")
        assert r.ok or (i < 4 and r.reason == "uncertain_angle"), r.message
    assert est.camera_known("c")
    assert abs(rack_angle_error_deg(r.angle_deg, frames[29].angle_deg)) < 2.0
    late, _ = solve_with_second_look(
        est, _kp(frames[30].obs, [2, 3, 4, 5, 6, 7, 8]), Frame(30, frames[30].obs.t, image),
        sequence="c",
    )  # fmt: skip
    assert late.reason == "missing_keypoints"


def test_the_paper_recipe_takes_the_guesses():
    frames = cab_sequence(np.random.default_rng(72), 2, 0.5, sequence="c")
    W, H = frames[0].obs.image_size
    image = np.zeros((H, W, 1), np.uint8)
    kp = _kp(frames[0].obs, [5, 9])
    paper, _ = solve_with_second_look(
        AngleEstimator("paper"), kp, Frame(0, 0.0, image), sequence="c"
    )
    assert paper.ok, paper.message


def test_seen_points_off_are_weighed_out_and_guesses_are_no_evidence():
    """Six seen points, two of them 21 px off: the outlier kernel weighs the two out and
    the frame is answered from the other four (the points named).  Five seen with the
    same two off leave three: refused, and taking the five points called hidden back as
    guesses does not answer it (a guess is no evidence of its own)."""
    frames = cab_sequence(np.random.default_rng(73), 40, 0.5, sequence="c")
    W, H = frames[0].obs.image_size
    image = np.zeros((H, W, 1), np.uint8)
    est = AngleEstimator()
    for i, fr in enumerate(frames[:30]):
        r, _ = solve_with_second_look(est, _kp(fr.obs, []), Frame(i, fr.obs.t, image), sequence="c")
        assert r.ok or (i < 4 and r.reason == "uncertain_angle"), r.message

    def frame_with(i, hidden):
        kp = _kp(frames[i].obs, hidden)
        kp[[2, 5], :2] += [18.0, -12.0]  # two seen cuboid points well off
        return kp, Frame(i, frames[i].obs.t, image)

    kp, fr = frame_with(30, [3, 4, 6, 7])
    six, _ = solve_with_second_look(est, kp, fr, sequence="c")
    assert six.ok and six.outlier_keypoints == [3, 6], six
    assert abs(rack_angle_error_deg(six.angle_deg, frames[30].angle_deg)) < 2.0
    kp, fr = frame_with(31, [3, 4, 6, 7, 8])
    five, _ = solve_with_second_look(est, kp, fr, sequence="c")
    assert not five.ok and five.reason in ("inconsistent_keypoints", "missing_keypoints")
