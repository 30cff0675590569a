import numpy as np
import pytest

from vibrack.rack import (
    DEFAULT_RACK,
    EDGE_GROUPS,
    EDGE_REFERENCE,
    FLIP_IDX,
    KEYPOINT_NAMES,
    NUM_KEYPOINTS,
    RackDimensions,
)


def test_names_follow_paper_numbering():
    assert len(KEYPOINT_NAMES) == NUM_KEYPOINTS == 10
    assert KEYPOINT_NAMES[0] == "ref_left" and KEYPOINT_NAMES[2] == "top_near_left"
    assert KEYPOINT_NAMES[9] == "bottom_far_left"


def test_cuboid_matches_rack_geometry_md():
    X = DEFAULT_RACK.cuboid_points_rack()
    L, W, H = 1.6, 0.6, 0.35
    np.testing.assert_allclose(X[0], [-L / 2, -W / 2, 0])  # point 3
    np.testing.assert_allclose(X[2], [L / 2, W / 2, 0])  # point 5
    np.testing.assert_allclose(X[4], [-L / 2, -W / 2, -H])  # point 7 under 3


@pytest.mark.parametrize("group, axis", [("B", 0), ("A", 1), ("C", 2)])
def test_edge_groups_run_along_their_axis_in_the_positive_sense(group, axis):
    X = DEFAULT_RACK.keypoints_rack(0.0)
    for a, b in EDGE_GROUPS[group]:
        d = X[b] - X[a]
        assert d[axis] > 0
        assert np.allclose(np.delete(d, axis), 0)


def test_reference_points_turn_against_the_rack_angle():
    # theta rotates x_m onto x_r, so in the rack frame the mount axis sits at -theta
    P = DEFAULT_RACK.reference_points_rack(30.0)
    d = P[1] - P[0]
    assert np.isclose(np.rad2deg(np.arctan2(d[1], d[0])), -30.0)
    assert np.isclose(np.linalg.norm(d), 0.5) and np.allclose(P[:, 2], 0.3)
    assert EDGE_REFERENCE == (0, 1)


def test_flip_idx_is_an_involution_swapping_left_and_right():
    flip = np.array(FLIP_IDX)
    assert np.array_equal(flip[flip], np.arange(10))
    for i, j in enumerate(FLIP_IDX):
        a, b = KEYPOINT_NAMES[i], KEYPOINT_NAMES[j]
        assert a.replace("left", "X").replace("right", "left").replace("X", "right") == b


@pytest.mark.parametrize("kw", [{"length_m": 0}, {"width_m": -1}, {"height_m": float("nan")}])
def test_bad_dimensions_are_refused(kw):
    with pytest.raises(ValueError, match="must be a positive number"):
        RackDimensions(**kw)
