import numpy as np
import pytest

from vibrack.angles import (
    circular_mean_rack_angle_deg,
    rack_angle_error_deg,
    signed_angle_about_deg,
    wrap_rack_angle_deg,
)


@pytest.mark.parametrize(
    "angle, wrapped",
    [
        (0, 0),
        (90, 90),
        (-90, 90),
        (91, -89),
        (-91, 89),
        (180, 0),
        (270, 90),
        (-179, 1),
        (45.5, 45.5),
    ],
)
def test_wrap_into_half_open_range(angle, wrapped):
    assert wrap_rack_angle_deg(angle) == pytest.approx(wrapped)


def test_wrap_is_elementwise_and_in_range():
    a = np.linspace(-1000, 1000, 2001)
    w = wrap_rack_angle_deg(a)
    assert np.all(w > -90) and np.all(w <= 90)
    d = np.mod(w - a, 180.0)  # a multiple of 180 degrees apart
    assert np.all(np.minimum(d, 180.0 - d) < 1e-9)


def test_error_wraps_across_the_symmetry():
    assert rack_angle_error_deg(89.0, -89.0) == pytest.approx(-2.0)
    assert rack_angle_error_deg(-89.0, 89.0) == pytest.approx(2.0)


def test_circular_mean_across_plus_minus_90():
    mean, R = circular_mean_rack_angle_deg(np.array([88.0, -88.0, 90.0]))
    assert mean == pytest.approx(90.0)
    assert R > 0.99
    # arithmetic mean would say ~30: the axial mean must not
    mean, _ = circular_mean_rack_angle_deg(np.array([80.0, -80.0]))
    assert abs(mean) == pytest.approx(90.0)


def test_circular_mean_empty_and_weighted():
    assert np.isnan(circular_mean_rack_angle_deg(np.array([]))[0])
    mean, _ = circular_mean_rack_angle_deg(np.array([10.0, 20.0]), np.array([3.0, 1.0]))
    assert 10 < mean < 15


def test_signed_angle_right_hand_rule():
    x, y, z = np.eye(3)
    assert signed_angle_about_deg(x, y, z) == pytest.approx(90.0)
    assert signed_angle_about_deg(x, y, -z) == pytest.approx(-90.0)
