"""A rack fit that leaves out the keypoints no rigid rack explains.

Seen end-on (|theta| near 90 degrees) the near and far rods of the rack overlap in the
image, and the detector sometimes puts a near junction on the far rod; a person or a
machine in front of the rack hides some junctions, which the detector then guesses:
two to four of the ten points land 15-60 px off while the rest are good to a few
pixels.  A fit over every point (even with a robust loss) spreads that error and
lets them pull theta by 10 degrees and more.  Once the camera of a sequence is known, theta and the rack's two
in-plane coordinates are only 3 unknowns against up to 20 residuals, so the frame can
afford to lose a few points.  This module tries the fit without each face of the
cuboid, keeps the hypothesis that explains most of the points well, drops the points
still far off at it and refits the rest.  (Starting angles across the half-turn were
tried as extra hypotheses and changed no held-out frame by more than 0.3 degrees: with
the camera known, the level fit has one wide basin.)

Conventions: keypoint indices 0-based (RACK_GEOMETRY.md); pixels; theta in degrees,
not wrapped.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from vibrack.geometry.camera import Intrinsics
from vibrack.geometry.least_squares import Loss
from vibrack.geometry.rack_pose import RackPoseFit, RackProjector, fit_level
from vibrack.keypoints import RackObservation
from vibrack.rack import RackDimensions

#: at most this many keypoints are left out of one frame
MAX_OUTLIERS = 4
#: at least this many cuboid points (of 8) must remain
MIN_CUBOID_INLIERS = 4
#: a point is an outlier when its residual exceeds both this (pixels) ...
OUTLIER_MIN_PX = 6.0
#: ... and this multiple of the median residual of the best-fitting points (all but
#: MAX_OUTLIERS of them: the good points fit to a pixel or two)
OUTLIER_MEDIAN_FACTOR = 4.0
#: the six faces of the cuboid as 0-based keypoint indices (RACK_GEOMETRY.md: points
#: 3-6 top, 7-10 bottom; 3, 6, 7, 10 at x = -L/2; 3, 4, 7, 8 at y = -W/2)
FACES = (
    (2, 3, 4, 5),
    (6, 7, 8, 9),
    (2, 5, 6, 9),
    (3, 4, 7, 8),
    (2, 3, 6, 7),
    (4, 5, 8, 9),
)
#: residual cap of the score that compares fits over different point sets (pixels):
#: a truncated quadratic over every point, so leaving a point out is not free, but a
#: point costs no more than this however far off it is.  Twice the fit's Cauchy scale:
#: with a cap as wide as 12 px, four hidden junctions 4-14 px off scored better spread
#: over all ten points than left out; 3-4 px keep the choice honest, 2 px start to score
#: a clean fit's own noise as outliers (docs/experiments/solver-rules.md)
SCORE_CAP_PX = 3.0
#: leaving points out must cut the score to this share of the all-points fit's
MAX_SCORE_RATIO = 0.8
#: ... or leave points that fit to this RMS (pixels) at no higher score
CLEAN_RMS_PX = 4.0


def point_residuals_px(proj: RackProjector, fit: RackPoseFit, mount_R: np.ndarray) -> np.ndarray:
    """(n_visible,) reprojection error of each visible keypoint of ``proj`` (pixels,
    weighted by sqrt(confidence) as in the fit)."""
    r = proj.residuals(fit.R[None], fit.t[None], np.array([fit.focal_px]), mount_R[None])[0]
    return np.linalg.norm(r.reshape(-1, 2), axis=1)


def without_points(obs: RackObservation, indices) -> RackObservation:
    """``obs`` with the keypoints ``indices`` (0-based) marked missing (confidence 0)."""
    conf = obs.confidence.copy()
    conf[list(indices)] = 0.0
    return replace(obs, confidence=conf)


def _refit(obs, dims, cam, mount_R, d, start: RackPoseFit, loss) -> RackPoseFit:
    """The level fit of ``obs`` at the known camera, started from ``start``."""
    proj = RackProjector(dims, obs.xy, obs.confidence, cam.principal_point)
    return fit_level(proj, mount_R, start.t, cam.focal_px, start.rack_angle_deg, d, loss=loss)


def _drop_outliers(obs, dims, cam, mount_R, d, fit, loss) -> tuple[RackPoseFit, list[int]]:
    """From a hypothesis's fit: drop the points far off at it, refit, and go on dropping
    the worst point while it is far off, refitting after each (at most MAX_OUTLIERS,
    keeping MIN_CUBOID_INLIERS).  "Far off": above OUTLIER_MIN_PX and
    OUTLIER_MEDIAN_FACTOR x the median residual of the best-fitting points.

    The first round drops every far-off point at once: the hypothesis fit left them out
    (a face), so their residuals are honest; dropped one at a time, the refit takes the
    others back in and spreads their error again (a hidden face 4-13 px off: the face's
    fit 0.5 deg off, one point at a time 3.3 deg: tests/geometry/test_outliers.py)."""
    proj = RackProjector(dims, obs.xy, obs.confidence, cam.principal_point)
    visible = np.flatnonzero(obs.visible)
    drop: list[int] = []
    while len(drop) < MAX_OUTLIERS:
        at_once = not drop  # the first round: every far-off point of the hypothesis fit
        err = point_residuals_px(proj, fit, mount_R)
        kept = np.array([i not in drop for i in visible])
        good = np.sort(err[kept])[: max(kept.sum() - MAX_OUTLIERS + len(drop), 1)]
        limit = max(OUTLIER_MIN_PX, OUTLIER_MEDIAN_FACTOR * float(np.median(good)))
        new: list[int] = []
        for k in np.argsort(-np.where(kept, err, -1.0)):
            if not kept[k] or err[k] <= limit or len(drop) + len(new) >= MAX_OUTLIERS:
                break
            cuboid_left = obs.visible[2:].sum() - sum(i >= 2 for i in drop + new)
            if visible[k] < 2 or cuboid_left > MIN_CUBOID_INLIERS:
                new.append(int(visible[k]))
                if not at_once:
                    break
        if not new:
            break
        drop += new
        fit = _refit(without_points(obs, drop), dims, cam, mount_R, d, fit, loss)
    return fit, drop


def fit_level_without_outliers(
    obs: RackObservation,
    dims: RackDimensions,
    cam: Intrinsics,
    mount_R: np.ndarray,
    arm_plane_offset_m: float,
    first: RackPoseFit,
    loss: Loss = 3.0,
) -> tuple[RackPoseFit, tuple[int, ...]]:
    """The level fit (theta, in-plane origin) of ``obs`` at a known camera, with up to
    MAX_OUTLIERS keypoints left out.

    Hypotheses: every point (the caller's fit), and every point but one face of the
    cuboid (FACES: an occluder or the end-on confusion takes
    out points that lie together).  The hypothesis whose fit has the lowest truncated
    quadratic score over *all* the frame's points (sum of min(e, SCORE_CAP_PX)^2) wins;
    then the points still far off at it are dropped and the rest refitted.

    Args:
        obs: the frame's keypoints.
        cam, mount_R, arm_plane_offset_m: the sequence's camera state (see
            :class:`~vibrack.geometry.sequence.SequenceSolver`).
        first: the frame's ordinary fit with every point.
    Returns:
        (fit, dropped): the fit over the remaining points (its ``rms_px`` over them) and
        the 0-based indices left out, worst first; ``(first, ())`` when no point stands
        out, or when leaving them out neither cuts the score to MAX_SCORE_RATIO of the
        first fit's nor leaves points that fit to CLEAN_RMS_PX (a frame that is merely
        noisy keeps every point).
    """
    d = arm_plane_offset_m
    proj_all = RackProjector(dims, obs.xy, obs.confidence, cam.principal_point)

    def score(fit: RackPoseFit) -> float:
        err = point_residuals_px(proj_all, fit, mount_R)
        return float(np.sum(np.minimum(err, SCORE_CAP_PX) ** 2))

    fits = [first]
    for face in FACES:
        rest = without_points(obs, face)
        if rest.visible[2:].sum() >= MIN_CUBOID_INLIERS:
            fits.append(_refit(rest, dims, cam, mount_R, d, first, loss))
    best = min(fits, key=score)
    fit, dropped = _drop_outliers(obs, dims, cam, mount_R, d, best, loss)
    if not dropped:
        return first, ()
    ratio = score(fit) / max(score(first), 1e-9)
    clean = fit.rms_px <= CLEAN_RMS_PX and ratio <= 1.0
    if ratio > MAX_SCORE_RATIO and not clean:
        return first, ()  # not clearly better than every point: keep them all
    return fit, tuple(dropped)


#: leaving one point out of a frame too few cuboid points for the faces above: at
#: least this many points, this many on the cuboid, must remain (three unknowns: four
#: points leave five residuals to check the fit with, two cuboid points fix theta: the
#: known camera's own rule, ``frame_gates.MIN_KEYPOINTS_KNOWN_CAMERA``, which imports
#: this module)
ONE_OUT_MIN_POINTS = 4
ONE_OUT_MIN_CUBOID = 2
#: ... and the point must stand out: leaving out any other one leaves more than this
#: multiple of the best RMS (floored at ONE_OUT_RMS_FLOOR_PX, the fits' own noise)
ONE_OUT_UNIQUE_FACTOR = 2.0
ONE_OUT_RMS_FLOOR_PX = 0.5


def fit_level_without_one(
    obs: RackObservation,
    dims: RackDimensions,
    cam: Intrinsics,
    mount_R: np.ndarray,
    arm_plane_offset_m: float,
    first: RackPoseFit,
    clean_rms_px: float,
    loss: Loss = 3.0,
) -> tuple[RackPoseFit, tuple[int, ...]]:
    """The level fit of a frame with too few cuboid points for
    :func:`fit_level_without_outliers` (MIN_CUBOID_INLIERS or fewer: a rack mostly
    hidden, its hidden junctions left out by the visibility stage, one seen point
    placed well off), without the one point that explains the doubt.

    Each seen point is left out in turn (keeping ONE_OUT_MIN_POINTS, ONE_OUT_MIN_CUBOID
    on the cuboid) and the rest refitted at the known camera from ``first``.  The best
    is taken when it fits within ``clean_rms_px`` and every other choice leaves more
    than ONE_OUT_UNIQUE_FACTOR x its RMS: one point, and only that one, is off.  Two
    points off leave no clean choice, and the frame stays doubtful (``frame_gates``).

    Returns:
        (fit, (k,)) with k the 0-based index left out, or ``(first, ())``.
    """
    tries: list[tuple[float, int, RackPoseFit]] = []
    for k in np.flatnonzero(obs.visible):
        rest = without_points(obs, (int(k),))
        if rest.visible.sum() < ONE_OUT_MIN_POINTS or rest.visible[2:].sum() < ONE_OUT_MIN_CUBOID:
            continue
        fit = _refit(rest, dims, cam, mount_R, arm_plane_offset_m, first, loss)
        tries.append((fit.rms_px, int(k), fit))
    if not tries:
        return first, ()
    tries.sort(key=lambda t: t[0])
    rms, k, fit = tries[0]
    runner_up = tries[1][0] if len(tries) > 1 else float("inf")
    if rms > clean_rms_px or runner_up <= ONE_OUT_UNIQUE_FACTOR * max(rms, ONE_OUT_RMS_FLOOR_PX):
        return first, ()
    return fit, (k,)
