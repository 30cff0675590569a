import numpy as np
import pytest

from vibrack.errors import GeometryDegenerate
from vibrack.geometry.homogeneous import (
    dehomogenize,
    fit_vanishing_point,
    hartley_transform,
    intersect,
    line_through,
)


def test_line_through_is_unit_normal_signed_distance():
    line = line_through(np.array([0.0, 0.0]), np.array([10.0, 0.0]))
    assert np.isclose(np.hypot(*line[:2]), 1.0)
    assert abs(line @ [5.0, 3.0, 1.0]) == pytest.approx(3.0)


def test_intersection_of_parallel_lines_is_at_infinity():
    l1 = line_through(np.array([0.0, 0.0]), np.array([1.0, 1.0]))
    l2 = line_through(np.array([0.0, 5.0]), np.array([1.0, 6.0]))
    v = intersect(l1, l2)
    assert abs(v[2]) < 1e-12
    assert np.isclose(abs(v[0]), abs(v[1]))


def test_hartley_transform_normalises():
    rng = np.random.default_rng(0)
    pts = rng.uniform(0, 1000, size=(50, 2))
    T = hartley_transform(pts)
    q = (np.column_stack([pts, np.ones(50)]) @ T.T)[:, :2]
    assert np.allclose(q.mean(axis=0), 0, atol=1e-9)
    assert np.mean(np.linalg.norm(q, axis=1)) == pytest.approx(np.sqrt(2))


@pytest.mark.parametrize("vp", [(400.0, -300.0), (1e5, 2e5), (320.0, 5000.0)])
def test_vp_fit_is_exact_on_noise_free_segments(vp):
    rng = np.random.default_rng(1)
    starts = rng.uniform(0, 640, size=(5, 2))
    ends = starts + 0.3 * (np.array(vp) - starts)
    fit = fit_vanishing_point(starts, ends)
    np.testing.assert_allclose(dehomogenize(fit.point), vp, rtol=1e-6)
    assert fit.residual_px < 1e-6


def test_vp_fit_at_infinity_and_near_vertical_segments():
    # near-vertical parallel uprights: y-on-x regression would blow up here
    starts = np.array([[100.0, 100.0], [200.0, 120.0], [300.0, 90.0]])
    ends = starts + np.array([1e-3, 150.0])
    fit = fit_vanishing_point(starts, ends)
    d = fit.point[:2] / np.linalg.norm(fit.point[:2])
    assert abs(fit.point[2]) < 1e-6
    assert abs(d[1]) > 0.999999


def test_vp_weights_down_weight_a_bad_segment():
    vp = np.array([1000.0, 200.0])
    starts = np.array([[0.0, 0.0], [0.0, 400.0], [0.0, 200.0]])
    ends = starts + 0.5 * (vp - starts)
    ends_bad = ends.copy()
    ends_bad[2] += [0.0, 40.0]
    plain = dehomogenize(fit_vanishing_point(starts, ends_bad).point)
    weighted = dehomogenize(fit_vanishing_point(starts, ends_bad, np.array([1.0, 1.0, 1e-6])).point)
    assert np.linalg.norm(weighted - vp) < 1e-3 < np.linalg.norm(plain - vp)


@pytest.mark.parametrize(
    "starts, ends, reason",
    [
        (np.zeros((1, 2)), np.ones((1, 2)), "missing_keypoints"),
        (
            np.array([[0.0, 0.0], [5.0, 5.0]]),
            np.array([[0.0, 0.0], [9.0, 1.0]]),
            "coincident_keypoints",
        ),
    ],
)
def test_vp_fit_degenerate_input(starts, ends, reason):
    with pytest.raises(GeometryDegenerate) as err:
        fit_vanishing_point(starts, ends)
    assert err.value.reason == reason
