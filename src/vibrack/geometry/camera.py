"""Back-projection and oriented directions for the vanishing-point solvers.

The pinhole model itself (``Intrinsics``, ``project``, ``CameraPlacement``) is
``vibrack.camera``, shared with the simulator; conventions are stated there.
"""

from __future__ import annotations

import numpy as np

from vibrack.camera import (  # noqa: F401  (the solvers' names for the shared model)
    PLACEMENT_TOLERANCE_M,
    CameraPlacement,
    Intrinsics,
    image_centre,
    project,
)
from vibrack.geometry.homogeneous import to_homogeneous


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
