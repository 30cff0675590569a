import cv2
import numpy as np
import pytest

from vibrack.geometry.camera import Intrinsics, orient_direction, project, rays, segment_sign


def test_from_fovy_follows_the_opencv_convention():
    cam = Intrinsics.from_fovy(640, 480, 60.0)
    assert cam.focal_px == pytest.approx(240 / np.tan(np.deg2rad(30)))
    assert cam.principal_point == (319.5, 239.5)
    np.testing.assert_allclose(cam.K @ cam.K_inv, np.eye(3), atol=1e-12)


def test_projection_agrees_with_opencv_project_points():
    rng = np.random.default_rng(3)
    cam = Intrinsics(812.0, 640.3, 355.9)
    X = rng.uniform([-2, -2, 3], [2, 2, 12], size=(20, 3))
    ours = project(X, cam.K)
    theirs, _ = cv2.projectPoints(X, np.zeros(3), np.zeros(3), cam.K, None)
    np.testing.assert_allclose(ours, theirs.reshape(-1, 2), atol=1e-9)
    # and back: the ray through a projection passes through the point
    r = rays(ours, cam.K_inv)
    np.testing.assert_allclose(r, X / np.linalg.norm(X, axis=1, keepdims=True), atol=1e-12)


@pytest.mark.parametrize(
    "d", [np.array([1.0, 0.2, 0.5]), np.array([1.0, 0.0, 0.0]), np.array([0.3, 1.0, -0.4])]
)
def test_segment_sign_recovers_the_3d_orientation(d):
    cam = Intrinsics(700.0, 320.0, 240.0)
    P = np.array([[0.5, -0.2, 6.0], [-1.0, 0.4, 8.0]])
    Q = P + 0.8 * d / np.linalg.norm(d)
    p, q = project(P, cam.K), project(Q, cam.K)
    assert np.all(segment_sign(d, p, q, cam.K_inv) == 1)
    assert np.all(segment_sign(-d, p, q, cam.K_inv) == -1)
    np.testing.assert_allclose(orient_direction(-d, p, q, cam.K_inv), d)
