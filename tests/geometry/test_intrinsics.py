import numpy as np
import pytest

from vibrack.errors import GeometryDegenerate
from vibrack.geometry.camera import Intrinsics
from vibrack.geometry.intrinsics import (
    altitude_foot,
    focal_from_vps,
    focal_squared_paper,
    orthocentre,
)


def random_rotation(rng):
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def vps_of(R, cam):
    """Finite VPs (3, 2) of the three columns of R."""
    v = (cam.K @ R).T
    return v[:, :2] / v[:, 2:3]


@pytest.mark.parametrize("seed", range(5))
def test_orthocentre_is_the_principal_point_and_f2_agrees_over_all_pairs(seed):
    rng = np.random.default_rng(seed)
    cam = Intrinsics(600.0 + 100 * seed, 330.0, 250.0)
    while True:
        R = random_rotation(rng)
        if np.all(np.abs(R[2]) > 0.2):  # all three VPs comfortably finite
            break
    A, B, C = vps_of(R, cam)
    D = orthocentre(A, B, C)
    np.testing.assert_allclose(D, cam.principal_point, atol=1e-6)
    pairs = [(A, B), (B, C), (C, A)]
    f2 = [-(p - D) @ (q - D) for p, q in pairs]
    np.testing.assert_allclose(f2, cam.focal_px**2, rtol=1e-9)
    E, s = altitude_foot(A, B, C)
    assert 0 < s < 1  # an acute triangle: the foot lies between A and B
    assert focal_squared_paper(A, B, D, E) == pytest.approx(cam.focal_px**2, rel=1e-9)
    # the orthocentre of an acute triangle lies inside it (barycentric weights > 0)
    w = np.linalg.solve(np.vstack([np.column_stack([A, B, C]), np.ones(3)]), np.append(D, 1.0))
    assert np.all(w > 0)


def test_obtuse_triangle_gives_negative_f2_not_a_wrong_f():
    A, B, C = np.array([0.0, 0.0]), np.array([100.0, 0.0]), np.array([150.0, 40.0])  # obtuse at B
    D = orthocentre(A, B, C)
    E, s = altitude_foot(A, B, C)
    assert s > 1  # foot outside AB
    assert focal_squared_paper(A, B, D, E) < 0
    assert focal_from_vps(np.array([[*A, 1], [*B, 1], [*C, 1]]), D, 200.0) is None


def test_collinear_vps_are_degenerate():
    with pytest.raises(GeometryDegenerate) as err:
        orthocentre(np.array([0.0, 0.0]), np.array([1.0, 1.0]), np.array([2.0, 2.0]))
    assert err.value.reason == "collinear_vanishing_points"


def test_focal_from_vps_with_one_vp_at_infinity():
    rng = np.random.default_rng(7)
    cam = Intrinsics(750.0, 320.0, 240.0)
    # direction x parallel to the image plane (its VP at infinity), y and z finite
    a = rng.uniform(0, 2 * np.pi)
    x = np.array([np.cos(a), np.sin(a), 0.0])
    y = np.cross([0.0, 0.0, 1.0], x) * 0.8 + np.array([0.0, 0.0, 0.6])
    y -= x * (x @ y)
    y /= np.linalg.norm(y)
    z = np.cross(x, y)
    v = (cam.K @ np.column_stack([x, y, z])).T
    assert abs(v[0, 2]) < 1e-12
    f = focal_from_vps(v, cam.principal_point, 800.0)
    assert f == pytest.approx(cam.focal_px, rel=1e-9)
