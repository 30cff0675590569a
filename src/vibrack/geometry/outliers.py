"""A rack fit that leaves out the keypoints no rigid rack explains.

Seen end-on (|theta| near 90 degrees) the near and far rods of the rack overlap in the
image, and the detector sometimes puts a near junction on the far rod: two or three of
the ten points land 30-60 px off while the rest are good to a few pixels.  A Huber
fit still lets such points pull theta by tens of degrees.  Once the camera of a
sequence is known, theta and the rack's two in-plane coordinates are only 3 unknowns
against up to 20 residuals, so the frame can afford to lose a few points: this module
removes them one at a time (the worst first, while it is far worse than the rest) and
refits, from several starting angles, so a wrong basin of the first fit does not decide
which points look wrong.

Conventions: keypoint indices 0-based (RACK_GEOMETRY.md); pixels; theta in degrees,
not wrapped.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from vibrack.geometry.camera import Intrinsics
from vibrack.geometry.rack_pose import RackPoseFit, RackProjector, fit_level
from vibrack.geometry.robust_method import translation_given_rotation
from vibrack.keypoints import RackObservation
from vibrack.rack import RackDimensions, rot_z

#: at most this many keypoints are left out of one frame
MAX_OUTLIERS = 3
#: at least this many cuboid points (of 8) must remain
MIN_CUBOID_INLIERS = 5
#: a point is an outlier when its residual exceeds both this (pixels) ...
OUTLIER_MIN_PX = 6.0
#: ... and this multiple of the median residual of the frame's points
OUTLIER_MEDIAN_FACTOR = 4.0
#: residual cap of the score that compares fits over different point sets (pixels):
#: a truncated quadratic over every point, so leaving a point out is not free
SCORE_CAP_PX = 12.0
#: starting angles tried besides the caller's (degrees): across the half-turn
START_ANGLES_DEG = tuple(range(-75, 90, 30))


def point_residuals_px(proj: RackProjector, fit: RackPoseFit, mount_R: np.ndarray) -> np.ndarray:
    """(n_visible,) reprojection error of each visible keypoint of ``proj`` (pixels,
    weighted by sqrt(confidence) as in the fit)."""
    r = proj.residuals(fit.R[None], fit.t[None], np.array([fit.focal_px]), mount_R[None])[0]
    return np.linalg.norm(r.reshape(-1, 2), axis=1)


def _masked(obs: RackObservation, drop: list[int]) -> RackObservation:
    conf = obs.confidence.copy()
    conf[drop] = 0.0
    return replace(obs, confidence=conf)


def _fit(obs, dims, cam, mount_R, arm_plane_offset_m, theta0_deg, t0, huber_px) -> RackPoseFit:
    proj = RackProjector(dims, obs.xy, obs.confidence, cam.principal_point)
    if t0 is None:
        R0 = mount_R @ rot_z(np.deg2rad(theta0_deg))
        t0 = translation_given_rotation(obs, R0, cam, dims)
    return fit_level(
        proj, mount_R, t0, cam.focal_px, theta0_deg, arm_plane_offset_m, huber_px=huber_px
    )


def _eliminate(obs, dims, cam, mount_R, d, fit, huber_px) -> tuple[RackPoseFit, list[int]]:
    """Backward elimination from one fit: drop the worst point while it is an outlier."""
    drop: list[int] = []
    while True:
        current = _masked(obs, drop)
        proj = RackProjector(dims, current.xy, current.confidence, cam.principal_point)
        err = point_residuals_px(proj, fit, mount_R)
        worst = int(np.argmax(err))
        limit = max(OUTLIER_MIN_PX, OUTLIER_MEDIAN_FACTOR * float(np.median(err)))
        if err[worst] <= limit or len(drop) == MAX_OUTLIERS:
            return fit, drop
        index = int(np.flatnonzero(current.visible)[worst])
        if index >= 2 and current.visible[2:].sum() <= MIN_CUBOID_INLIERS:
            return fit, drop  # dropping it would leave too few cuboid points
        drop.append(index)
        fit = _fit(_masked(obs, drop), dims, cam, mount_R, d, fit.rack_angle_deg, fit.t, huber_px)


def fit_level_without_outliers(
    obs: RackObservation,
    dims: RackDimensions,
    cam: Intrinsics,
    mount_R: np.ndarray,
    arm_plane_offset_m: float,
    first: RackPoseFit,
    huber_px: float = 3.0,
) -> tuple[RackPoseFit, tuple[int, ...]]:
    """The level fit (theta, in-plane origin) of ``obs`` at a known camera, with up to
    MAX_OUTLIERS keypoints left out.

    Args:
        obs: the frame's keypoints.
        cam, mount_R, arm_plane_offset_m: the sequence's camera state (see
            :class:`~vibrack.geometry.sequence.SequenceSolver`).
        first: the frame's ordinary fit with every point (one of the starts).
    Returns:
        (fit, dropped): the fit over the remaining points (its ``rms_px`` over them) and
        the 0-based indices left out, in the order they were removed (empty when no
        point stands out).  Of the starts, the result with the lowest truncated
        quadratic score over *all* the frame's points wins (sum of min(e, SCORE_CAP_PX)^2).
    """
    proj_all = RackProjector(dims, obs.xy, obs.confidence, cam.principal_point)

    def score(candidate: tuple[RackPoseFit, list[int]]) -> float:
        err = point_residuals_px(proj_all, candidate[0], mount_R)
        return float(np.sum(np.minimum(err, SCORE_CAP_PX) ** 2))

    candidates = [_eliminate(obs, dims, cam, mount_R, arm_plane_offset_m, first, huber_px)]
    for theta0 in START_ANGLES_DEG:
        if abs(((theta0 - first.rack_angle_deg + 90) % 180) - 90) < 10:
            continue  # the first fit already started there
        fit = _fit(obs, dims, cam, mount_R, arm_plane_offset_m, theta0, None, huber_px)
        candidates.append(_eliminate(obs, dims, cam, mount_R, arm_plane_offset_m, fit, huber_px))
    fit, dropped = min(candidates, key=score)
    return fit, tuple(dropped)
