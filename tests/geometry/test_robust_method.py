"""The robust single-frame solver: accuracy on seeded data, partial racks, failures."""

import numpy as np
import pytest

from vibrack.geometry import AngleEstimator
from vibrack.geometry.evaluation import score_method
from vibrack.geometry.synthetic import random_view
from vibrack.keypoints import RackObservation
from vibrack.rack import RackDimensions


def views(seed, n, noise):
    rng = np.random.default_rng(seed)
    return [[random_view(rng, noise)] for _ in range(n)]


def test_noise_free_keypoints_give_the_angle_to_half_a_degree():
    s = score_method(views(21, 60, 0.0), "robust").summary()
    assert s["failure_rate"] == 0.0
    assert s["mean_deg"] < 0.5


def test_accuracy_regression_at_2px_single_frames():
    # golden figures on fixed seeded data (see benchmarks/bench_geometry.py for the full table)
    robust = score_method(views(22, 150, 2.0), "robust")
    paper = score_method(views(22, 150, 2.0), "paper")
    rs, ps = robust.summary(), paper.summary()
    assert rs["failure_rate"] <= 0.02
    assert rs["mean_deg"] < 8.0
    assert rs["median_deg"] < 5.0
    # the robust method must beat the recipe it replaces
    assert rs["median_deg"] < ps["median_deg"] and rs["failure_rate"] < ps["failure_rate"]


def test_a_half_visible_rack_is_still_solved():
    rng = np.random.default_rng(5)
    fr = random_view(rng, 0.5)
    conf = fr.obs.confidence.copy()
    conf[[8, 9]] = 0.0  # two bottom corners hidden
    res = AngleEstimator().solve(RackObservation(fr.obs.xy, conf, fr.obs.image_size))
    assert res.ok
    assert abs(res.angle_deg - fr.angle_deg) < 5.0


@pytest.mark.parametrize(
    "hidden, reason",
    [
        ([0], "missing_keypoints"),
        ([2, 3, 4, 5], "missing_keypoints"),
        (list(range(10)), "missing_keypoints"),
    ],
)
def test_too_few_keypoints_is_a_named_failure(hidden, reason):
    fr = random_view(np.random.default_rng(6), 0.0)
    conf = fr.obs.confidence.copy()
    conf[hidden] = 0.0
    res = AngleEstimator().solve(RackObservation(fr.obs.xy, conf, fr.obs.image_size))
    assert not res.ok and res.reason == reason


def test_rack_dimensions_matter():
    # keypoints of a bigger rack, solved with the default dimensions, are explained worse
    big = RackDimensions(length_m=2.4, width_m=0.9, height_m=0.5)
    fr = random_view(np.random.default_rng(8), 0.0, dims=big)
    right = AngleEstimator(dims=big).solve(fr.obs)
    wrong = AngleEstimator().solve(fr.obs)
    # (not exactly 0 with the right ones: the synthetic principal point is off-centre)
    assert right.rms_px < 0.2 * wrong.rms_px
    assert abs(right.angle_deg - fr.angle_deg) < 0.5
