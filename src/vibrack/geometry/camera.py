"""Pinhole camera: intrinsics, projection, back-projection, oriented directions.

Convention (RACK_GEOMETRY.md): pixels x right, y down, origin at the centre of the
top-left pixel; camera frame x right, y down, z forward; K = [[f, 0, cx], [0, f, cy],
[0, 0, 1]] (square pixels, no skew).  A camera rendering W x H with vertical field of
view fovy has f = (H / 2) / tan(fovy / 2) and c = (W / 2 - 0.5, H / 2 - 0.5).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vibrack.geometry.homogeneous import to_homogeneous

#: 1-sigma of a tape measurement of the camera's offset from the arm plane (m)
PLACEMENT_TOLERANCE_M = 0.05


@dataclass(frozen=True)
class CameraPlacement:
    """Where a cab camera sits relative to the machine's arm, as measured at installation.

    ``left_of_arm_m``: the camera's horizontal distance to the left of the arm plane (the
    vertical plane of boom and stick, which the rack's rotation axis lies in), measured
    along the mount axis (keypoint 1 -> 2, RACK_GEOMETRY.md); negative when the camera
    is right of the arm.  Left and right as seen by the operator facing the rack.  In
    the solver's terms it is the arm-plane offset d = m . t (m the mount axis, t the
    rack origin in the camera frame).  ``tolerance_m``: 1-sigma of that measurement.

    Why it matters: one frame fixes the mount axis's heading only weakly (a turn of
    line 1-2 moves its points mostly in depth), and an error of 0.1 m in this offset
    is ~1 deg of heading at 6 m; with it the first frames are as good as later ones.
    """

    left_of_arm_m: float
    tolerance_m: float = PLACEMENT_TOLERANCE_M

    def __post_init__(self):
        if not np.isfinite(self.left_of_arm_m) or not abs(self.left_of_arm_m) < 20.0:
            raise ValueError(
                f"camera offset {self.left_of_arm_m} m from the arm: give metres, |d| < 20"
            )
        if not self.tolerance_m > 0:
            raise ValueError(f"tolerance {self.tolerance_m} m: give a positive 1-sigma in metres")


@dataclass(frozen=True)
class Intrinsics:
    """Square-pixel, zero-skew intrinsics in pixels."""

    focal_px: float
    cx: float
    cy: float

    @classmethod
    def from_fovy(cls, width: int, height: int, fovy_deg: float) -> Intrinsics:
        """Intrinsics of a W x H render with vertical field of view ``fovy_deg``."""
        f = (height / 2.0) / np.tan(np.deg2rad(fovy_deg) / 2.0)
        cx, cy = image_centre(width, height)
        return cls(float(f), cx, cy)

    @classmethod
    def from_matrix(cls, K: np.ndarray) -> Intrinsics:
        K = np.asarray(K, float)
        return cls(float((K[0, 0] + K[1, 1]) / 2), float(K[0, 2]), float(K[1, 2]))

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.focal_px, 0.0, self.cx], [0.0, self.focal_px, self.cy], [0, 0, 1.0]])

    @property
    def K_inv(self) -> np.ndarray:
        f = self.focal_px
        return np.array([[1 / f, 0.0, -self.cx / f], [0.0, 1 / f, -self.cy / f], [0, 0, 1.0]])

    @property
    def principal_point(self) -> tuple[float, float]:
        return (self.cx, self.cy)


def image_centre(width: float, height: float) -> tuple[float, float]:
    """Pixel coordinates of the image centre (OpenCV convention)."""
    return (width / 2.0 - 0.5, height / 2.0 - 0.5)


def project(points_cam: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Camera-frame points (..., 3), metres -> pixels (..., 2)."""
    p = np.asarray(points_cam, float) @ np.asarray(K, float).T
    return p[..., :2] / p[..., 2:3]


def rays(points_px: np.ndarray, K_inv: np.ndarray) -> np.ndarray:
    """Pixels (..., 2) -> unit viewing rays (..., 3) in the camera frame."""
    r = to_homogeneous(points_px) @ np.asarray(K_inv, float).T
    return r / np.linalg.norm(r, axis=-1, keepdims=True)


def vp_direction(vp: np.ndarray, K_inv: np.ndarray) -> np.ndarray:
    """Homogeneous vanishing point (3,) -> unit 3-D direction (3,), sign arbitrary."""
    d = np.asarray(K_inv, float) @ np.asarray(vp, float)
    return d / np.linalg.norm(d)


def segment_sign(direction: np.ndarray, start_px: np.ndarray, end_px: np.ndarray, K_inv):
    """Sign s in {-1, 0, +1} per segment with X_end - X_start = (positive) * s * direction.

    For a 3-D segment X_p -> X_q seen at rays r_p, r_q (both in front of the camera),
    X_q - X_p = s d gives lambda_q (r_q x r_p) = s (d x r_p), so
    sign(s) = sign((r_q x r_p) . (d x r_p)).  Exact for VPs at infinity too.

    Args:
        direction: (3,) camera-frame direction.
        start_px, end_px: (n, 2) segment endpoints, pixels.
    """
    rp, rq = rays(start_px, K_inv), rays(end_px, K_inv)
    # (a x b) . (c x b) = (a . c)(b . b) - (a . b)(b . c)  (Binet-Cauchy), without np.cross
    d = np.asarray(direction, float)
    return np.sign((rq @ d) - np.sum(rq * rp, axis=1) * (rp @ d))


def orient_direction(direction, start_px, end_px, K_inv, weights=None) -> np.ndarray:
    """Flip ``direction`` (3,) so the segments start -> end (n, 2 each) point along it.

    The vote is weighted (default 1 per segment); a tie keeps the input sign.
    """
    s = segment_sign(direction, start_px, end_px, K_inv)
    w = np.ones(len(s)) if weights is None else np.asarray(weights, float)
    return -direction if np.sum(w * s) < 0 else direction
