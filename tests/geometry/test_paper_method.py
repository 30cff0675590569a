"""The paper's recipe: exact on clean keypoints, signed failures, sign and range of theta."""

import cv2
import numpy as np
import pytest

from vibrack.angles import rack_angle_error_deg
from vibrack.geometry.camera import Intrinsics
from vibrack.geometry.paper_method import solve_paper
from vibrack.geometry.synthetic import look_at, random_view
from vibrack.keypoints import RackObservation
from vibrack.rack import DEFAULT_RACK, rot_z


def observe_with_opencv(theta_deg, cam_pos, target, cam, size=(1280, 720), mount_heading_deg=0.0):
    """Keypoints of a rack at the world origin, projected by OpenCV (an independent projector)."""
    R_wr = rot_z(np.deg2rad(mount_heading_deg + theta_deg))
    X_world = DEFAULT_RACK.keypoints_rack(theta_deg) @ R_wr.T
    R_wc = look_at(np.asarray(cam_pos, float), np.asarray(target, float))
    rvec, _ = cv2.Rodrigues(R_wc.T)
    tvec = -R_wc.T @ np.asarray(cam_pos, float)
    xy, _ = cv2.projectPoints(X_world, rvec, tvec, cam.K, None)
    return RackObservation(xy=xy.reshape(-1, 2), confidence=np.ones(10), image_size=size)


CAM = Intrinsics(900.0, 639.5, 359.5)


@pytest.mark.parametrize("theta", [-75.0, -30.0, -5.0, 12.0, 45.0, 80.0])
def test_sign_and_value_of_theta_from_an_oblique_view(theta):
    # camera behind-right of the rack and above it, like a cab camera
    obs = observe_with_opencv(
        theta, cam_pos=[-3.0, -6.0, 4.0], target=[0, 0, -0.2], cam=CAM, mount_heading_deg=20.0
    )
    res = solve_paper(obs)
    assert res.ok, res.message
    assert res.angle_deg == pytest.approx(theta, abs=1e-6)
    assert res.focal_px == pytest.approx(CAM.focal_px, rel=1e-6)
    np.testing.assert_allclose(res.principal_point, CAM.principal_point, atol=1e-4)
    assert res.aob_deg == pytest.approx(90.0, abs=1e-9)  # AOB is 90 by construction


def test_noise_free_answers_are_exact_and_only_ill_conditioned_frames_refused():
    rng = np.random.default_rng(11)
    reasons, errors = [], []
    for _ in range(300):
        fr = random_view(rng, 0.0)
        res = solve_paper(fr.obs)
        if res.ok:
            errors.append(abs(rack_angle_error_deg(res.angle_deg, fr.angle_deg)))
            assert -90 < res.angle_deg <= 90
        else:
            reasons.append(res.reason)
    assert max(errors) < 0.1
    assert set(reasons) <= {"vp_at_infinity"}
    assert len(reasons) < 0.15 * 300


def test_rows_parallel_to_the_image_plane_are_reported_at_infinity():
    # camera looking straight along -y_world at the rack: x_r (theta = 0, heading 0) is
    # parallel to the image plane, so VP B is at infinity
    obs = observe_with_opencv(
        0.0, cam_pos=[0.0, -8.0, 3.0], target=[0.0, 0.0, 3.0 - 0.0001], cam=CAM
    )
    res = solve_paper(obs)
    assert not res.ok and res.reason == "vp_at_infinity"


def keypoints_with_vanishing_points(A, B, C):
    """Keypoints whose paper edges meet exactly at A (y_r), B (x_r) and C (z_r)."""
    from vibrack.geometry.homogeneous import intersect, line_through

    def meet(p, q, r, s):
        v = intersect(line_through(p, q), line_through(r, s))
        return v[:2] / v[2]

    xy = np.zeros((10, 2))
    p3 = np.array([600.0, 400.0])
    p4, p6, p7 = p3 + 0.2 * (B - p3), p3 + 0.15 * (A - p3), p3 + 0.1 * (C - p3)
    xy[2], xy[3], xy[5], xy[6] = p3, p4, p6, p7
    xy[4] = meet(p4, A, p6, B)
    xy[7] = meet(p4, C, p7, B)
    xy[8], xy[9] = xy[4] + [0, 40], xy[5] + [0, 40]
    xy[0], xy[1] = [640.0, 300.0], [700.0, 302.0]
    return RackObservation(xy=xy, confidence=np.ones(10), image_size=(1280, 720))


@pytest.mark.parametrize(
    "C, reason",
    [
        (np.array([700.0, 900.0]), "obtuse_triangle"),  # C close to AB: obtuse at C
        (np.array([3000.0, 5000.0]), "obtuse_triangle"),  # obtuse at A/B: foot E outside AB
    ],
)
def test_an_obtuse_triangle_is_a_failure_not_a_wrong_focal_length(C, reason):
    A, B = np.array([-2000.0, 200.0]), np.array([2500.0, 150.0])
    obs = keypoints_with_vanishing_points(A, B, C)
    res = solve_paper(obs)
    assert not res.ok and res.reason == reason and res.focal_px is None
    vp = {k: np.array(v[:2]) / v[2] for k, v in res.vanishing_points.items()}
    np.testing.assert_allclose(vp["C"], C, rtol=1e-6)


def test_an_acute_triangle_built_the_same_way_is_solved():
    A, B, C = np.array([-2000.0, 200.0]), np.array([2500.0, 150.0]), np.array([300.0, 6000.0])
    res = solve_paper(keypoints_with_vanishing_points(A, B, C))
    assert res.ok and res.focal_px > 0


def test_missing_keypoints_are_named():
    obs = observe_with_opencv(10.0, cam_pos=[-3.0, -6.0, 4.0], target=[0, 0, 0], cam=CAM)
    conf = obs.confidence.copy()
    conf[[0, 6]] = 0.0
    res = solve_paper(RackObservation(obs.xy, conf, obs.image_size))
    assert res.reason == "missing_keypoints" and "[1, 7]" in res.message


def test_coincident_keypoints_are_a_failure():
    obs = observe_with_opencv(10.0, cam_pos=[-3.0, -6.0, 4.0], target=[0, 0, 0], cam=CAM)
    xy = obs.xy.copy()
    xy[3] = xy[2]
    res = solve_paper(RackObservation(xy, obs.confidence, obs.image_size))
    assert res.reason == "coincident_keypoints"
