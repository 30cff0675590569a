"""Frames with few seen points (the visibility stage leaves hidden ones out): a camera
starts only from a frame that fixes it alone; once known, four points with two on the
cuboid answer (eight residuals for three parameters, so one wrong point shows); a fit
whose outlier kernel leaves fewer than four points is refused, one far-off point among
five is left out."""

from dataclasses import replace

import numpy as np

from vibrack.angles import rack_angle_error_deg
from vibrack.geometry import AngleEstimator
from vibrack.geometry.synthetic import cab_sequence


def warm_up(est, frames) -> None:
    """Feed a camera's first frames: each answered, or refused only as too uncertain
    while the camera starts; the camera is then known."""
    for fr in frames:
        r = est.solve(fr.obs)
        assert r.ok or r.reason == "uncertain_angle", r.message
    assert est.camera_known("c")


def seen_only(obs, keep):
    """The observation with only the points ``keep`` (indices) seen."""
    conf = np.zeros(10)
    conf[list(keep)] = 1.0
    return replace(obs, confidence=conf)


def test_the_known_camera_needs_fewer_points_than_a_new_one():
    rng = np.random.default_rng(61)
    frames = cab_sequence(rng, 40, 0.5, sequence="c")
    new = AngleEstimator().solve(seen_only(frames[0].obs, [0, 1, 2, 4, 7, 9]))
    assert new.reason == "missing_keypoints" and "cuboid points" in new.message, new.message
    est = AngleEstimator()
    warm_up(est, frames[:30])
    for i, keep in ((30, [0, 4, 7, 9]), (31, [0, 1, 4, 7]), (32, [2, 3, 6, 9])):
        four = est.solve(seen_only(frames[i].obs, keep))
        assert four.ok, (keep, four.message)
        assert abs(rack_angle_error_deg(four.angle_deg, frames[i].angle_deg)) < 2.0, keep
    # three points, or one on the cuboid (the mount points do not turn with theta)
    for i, keep in ((33, [0, 4, 7]), (34, [0, 1, 7])):
        few = est.solve(seen_only(frames[i].obs, keep))
        assert few.reason == "missing_keypoints", (keep, few.message)


def test_a_doubtful_fit_of_too_few_points_to_check_is_refused():
    """Five seen points, two of them 21 px off (a rack mostly hidden whose pose model
    pulled two junctions onto the wrong rods): the outlier kernel leaves three, too few
    to tell a wrong fit from a right one, so the frame is refused; with all ten seen the
    same two points are weighed out and the frame answered."""
    rng = np.random.default_rng(62)
    frames = cab_sequence(rng, 40, 0.5, sequence="c")
    est = AngleEstimator()
    warm_up(est, frames[:30])
    obs = frames[30].obs
    xy = obs.xy.copy()
    xy[[3, 6]] += np.array([18.0, -12.0])
    few = est.solve(seen_only(replace(obs, xy=xy), [0, 1, 2, 3, 6]))
    assert not few.ok and few.reason == "inconsistent_keypoints", few.message
    every = est.solve(replace(frames[31].obs, xy=frames[31].obs.xy + _offsets([3, 6])))
    assert every.ok and set(every.outlier_keypoints or []) == {4, 7}  # numbered from 1
    assert abs(rack_angle_error_deg(every.angle_deg, frames[31].angle_deg)) < 2.0


def _offsets(points):
    off = np.zeros((10, 2))
    off[points] = [18.0, -12.0]
    return off


def test_one_point_off_among_few_is_left_out():
    """Five seen points, one of them 21 px off: the kernel weighs it out and the frame
    is answered from the other four; with four seen points three would remain, and the
    same frame is refused."""
    rng = np.random.default_rng(63)
    frames = cab_sequence(rng, 40, 0.5, sequence="c")
    est = AngleEstimator()
    warm_up(est, frames[:30])
    for i, keep, answered in ((30, [0, 1, 2, 3, 6], True), (31, [0, 2, 3, 6], False)):
        obs = frames[i].obs
        xy = obs.xy.copy()
        xy[3] += np.array([18.0, -12.0])
        r = est.solve(seen_only(replace(obs, xy=xy), keep))
        if answered:
            assert r.ok, r.message
            assert r.outlier_keypoints == [4]  # numbered from 1
            assert abs(rack_angle_error_deg(r.angle_deg, frames[i].angle_deg)) < 2.0
        else:
            assert r.reason == "inconsistent_keypoints", r.message
