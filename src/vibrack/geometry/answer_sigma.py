"""The sequence estimator's stated sigma_theta, and its refusal rule (``geometry.estimator``,
"Answer and refusal").

sigma_theta^2 of a window frame k is

    misfit_k^2 (Var_Laplace(theta_k) + sum_h p_h (theta_k^h - theta_k)^2) + excess_k

with the Laplace variance from the solve's information (``window_prior.solve_window``),
the other hypotheses h (start-up cameras, a frame's other modes) weighted by their
posterior mass p_h = exp(-(F_h - F)), the frame's misfit (its Birge ratio,
``noise_model.birge_ratio``), and the excess: the newest theta's profile beyond the
Gaussian (``theta_profile``: a weak frame held back by the motion prior's peak; until
the camera is known, and for the start-up frames answered again, with the camera
re-solved at each theta, the trade between an unknown camera and theta) plus
``moving_model_mass`` times the square of theta's shift when the window is solved as a
moving machine's (``window_prior.theta_shift_under``: the hold's mount prior pulls a
moving mount back and the camera absorbs the pull, a bias the curvature does not see),
each a prior's pull, so not scaled by the misfit.

A frame is refused for one of two reasons: ``uncertain_angle`` when sigma_theta is above
``max_angle_std_deg`` (the frame is still fused: it informs the camera), or
``inconsistent_keypoints`` when fewer than ``min_inlier_points`` keypoints, seen and not
guessed, carry an outlier weight of at least ``outlier_weight`` (the frame is then not
fused, and the state stays as it was).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from vibrack.errors import GeometryDegenerate
from vibrack.geometry.noise_model import wrap_pi
from vibrack.geometry.solver_config import SolverConfig
from vibrack.geometry.window_prior import WindowSolution, theta_shift_under
from vibrack.keypoints import RackObservation
from vibrack.rack import rot_z


@dataclass(frozen=True)
class FrameAnswer:
    """One frame's estimate: theta (deg, unwrapped), its 1-sigma (deg), the pose R
    (3, 3), t (3,) (rack -> camera), RMS of the kept points (px), the 0-based keypoints
    the outlier kernel weighs below ``outlier_weight``, each keypoint's noise scale
    (10,) px."""

    rack_angle_deg: float
    angle_std_deg: float
    R: np.ndarray
    t: np.ndarray
    rms_px: float
    outliers: tuple[int, ...]
    noise_px: np.ndarray


def spread_deg(
    result: WindowSolution,
    others: list[tuple[float, float]],
    excess_rad2: float = 0.0,
    misfit: float = 1.0,
    k: int = -1,
) -> float:
    """sigma_theta (deg) of the window's frame ``k`` (the newest by default), the module
    docstring's formula; ``others``: (cost, theta of that frame, rad) of each other
    hypothesis."""
    var = result.theta_var[k]
    for cost, theta in others:
        p = float(np.exp(-max(cost - result.cost, 0.0)))
        d = wrap_pi(theta - result.x[k, 0])
        var += p * d * d
    var = misfit**2 * var + excess_rad2
    return float(np.rad2deg(np.sqrt(max(var, 0.0))))


def moving_model_var(result: WindowSolution, frames, config: SolverConfig) -> np.ndarray:
    """rad^2 per window frame (N,): ``moving_model_mass`` times the square of how far
    each theta shifts when the window is solved as a moving machine's, the mount's
    Cauchy at the move's rate ``move_mount_rate_m_s`` (one Gauss-Newton step from this
    optimum; docs/experiments/moving-machine-sigma.md).  Where the arm's sensors measure
    the mount's steps the two models agree on them, and the term vanishes there."""
    if config.moving_model_mass <= 0:
        return np.zeros(len(result.x))
    moving = _as_moving(config)
    return config.moving_model_mass * theta_shift_under(result, frames, config, moving) ** 2


@lru_cache(maxsize=8)
def _as_moving(config: SolverConfig) -> SolverConfig:
    """The config with the hold's mount rate set to a move's (made once per config: a
    frozen config validates every field when made)."""
    return replace(config, mount_rate_m_s=config.move_mount_rate_m_s)


def check_inliers(result: WindowSolution, obs: RackObservation, noise_px, config: SolverConfig):
    """Raise ``inconsistent_keypoints`` when too few of the newest frame's keypoints fit
    one rigid rack with the camera (module docstring)."""
    sure = np.ones(10, bool) if obs.guessed is None else ~obs.guessed
    inliers = int(np.sum((result.weights[-1] >= config.outlier_weight) & sure))
    if inliers < config.min_inlier_points:
        raise GeometryDegenerate(
            "inconsistent_keypoints",
            f"only {inliers} of {int(obs.visible.sum())} keypoints, seen and not guessed, fit one "
            f"rigid rack with the camera (noise {np.median(noise_px):.1f} px): a wrong "
            "detection, not fused",
        )


def uncertain(std_deg: float, config: SolverConfig) -> GeometryDegenerate:
    """The ``uncertain_angle`` refusal of an answer whose sigma is above the limit."""
    return GeometryDegenerate(
        "uncertain_angle",
        f"theta only known to +/-{std_deg:.0f} deg (limit {config.max_angle_std_deg:.0f}): "
        "the camera's first frames, or a rack seen end-on",
    )


def frame_answer(Rb, d_m, x, residual_px, weights, std_deg, noise_px, config) -> FrameAnswer:
    """The answer of a window frame of x = (theta, a, b) at mount rotation Rb (3, 3)
    and arm-plane offset d_m, from its residual norms (10,) px and kernel weights (10,)."""
    seen = residual_px[weights > 0] if np.any(weights > 0) else residual_px
    rms = float(np.sqrt(np.mean(seen**2))) if len(seen) else 0.0
    outliers = tuple(
        int(j) for j in np.flatnonzero((weights > 0) & (weights < config.outlier_weight))
    )
    t = Rb @ np.array([d_m, x[1], x[2]])
    return FrameAnswer(float(np.rad2deg(x[0])), std_deg, Rb @ rot_z(x[0]), t, rms, outliers,
                       np.array(noise_px, float).copy())  # fmt: skip
