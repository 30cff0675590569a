"""The camera model every stage shares: intrinsics, projection and the camera's placement.

Convention (RACK_GEOMETRY.md): pixels x right, y down, origin at the centre of the
top-left pixel; camera frame x right, y down, z forward; K = [[f, 0, cx], [0, f, cy],
[0, 0, 1]] (square pixels, no skew).  A camera rendering W x H with vertical field of
view fovy has f = (H / 2) / tan(fovy / 2) and c = (W / 2 - 0.5, H / 2 - 0.5).

A leaf module (NumPy only): the simulator renders with it and the solvers measure with
it, so neither depends on the other.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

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
