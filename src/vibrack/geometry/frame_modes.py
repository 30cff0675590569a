"""Where the sequence estimator starts a new frame's x = (theta, a, b) at a camera, and
the modes it finds there (``geometry.estimator``, "Solving").

A frame's conditional posterior given the camera and the previous frame can have
several modes: the rack held (the motion prior's peak), the rack where its own
keypoints put it (the two part when the rack starts to turn), and, for a weak or
end-on frame, other thetas its data fit nearly as well.  Each start is solved by the
frame's local problem (``window_prior.LocalProblem``) and the distinct results are
kept, best first; all of them are scored and all inform sigma.  Whole window solutions
(the start-up's camera hypotheses) count as distinct by ``distinct_solutions``.
"""

from __future__ import annotations

import numpy as np

from vibrack.geometry.camera import Intrinsics
from vibrack.geometry.noise_model import wrap_pi
from vibrack.geometry.robust_method import (
    fit_rack_vanishing_points,
    oriented_axes,
    translation_given_rotation,
)
from vibrack.geometry.solver_config import SolverConfig
from vibrack.geometry.window_prior import LocalProblem
from vibrack.keypoints import RackObservation
from vibrack.rack import RackDimensions, rot_z

#: starts ending within this of a better one are one mode (radians)
_SAME_MODE_RAD = np.deg2rad(0.5)


def frame_modes(
    local: LocalProblem,
    obs: RackObservation,
    cam: Intrinsics,
    Rb: np.ndarray,
    x_prev: np.ndarray | None,
    dt_s: float,
    dims: RackDimensions,
    config: SolverConfig,
    theta_hint: float | None = None,
    arm_step: np.ndarray | None = None,
) -> list[tuple[float, np.ndarray]]:
    """[(cost, x (3,))], best first: the frame's x at the camera (``cam``, mount
    rotation ``Rb`` (3, 3)), solved under its data and motion terms from the last
    answer ``x_prev``, from the mode its data alone prefer, from a hint (rad), and,
    when none of these fits within ``config.explained_sigmas`` noise sigmas, from its
    own vanishing points and a bracket of theta (``config.bracket_deg``).  ``arm_step``
    (2,) m: the mount's step since ``x_prev``'s frame as the arm's sensors measured it
    (NaN where not), or None."""
    good = config.explained_sigmas

    def solve(x0):
        return local.solve(x0, x_prev, dt_s, arm_step_m=arm_step)

    modes = []
    if x_prev is not None:
        # the held mode (the mount where the arm's sensors moved it), and the mode the
        # frame's data alone prefer (they part when the rack starts to turn: both are
        # scored, and both inform sigma)
        held = x_prev.copy()
        if arm_step is not None:
            held[1:] += np.where(np.isfinite(arm_step), arm_step, 0.0)
        modes.append(solve(held))
        data_only, _ = local.solve(held)
        if local.whitened_rms(data_only) <= good:
            modes.append(solve(data_only))
    if theta_hint is not None:
        modes.append(solve(start_at(obs, cam, Rb, float(theta_hint), dims)))
    if not modes or min(local.whitened_rms(x) for x, _ in modes) > good:
        vp = vanishing_point_theta(obs, cam, Rb, x_prev)
        near = 0.0 if x_prev is None else x_prev[0]
        thetas = [] if vp is None else [vp]
        thetas += [near + wrap_pi(np.deg2rad(b) - near) for b in config.bracket_deg]
        modes += [solve(start_at(obs, cam, Rb, th, dims)) for th in thetas]
    modes.sort(key=lambda m: m[1])
    distinct: list[tuple[float, np.ndarray]] = []
    for x, cost in modes:
        if all(abs(wrap_pi(x[0] - y[0])) > _SAME_MODE_RAD for _, y in distinct):
            distinct.append((cost, x))
    return distinct


def vanishing_point_theta(obs, cam: Intrinsics, Rb, x_near) -> float | None:
    """theta (rad) of the rack's axes from its vanishing points at this camera, the
    representative nearest ``x_near``'s; None without two vanishing-point groups."""
    vps = fit_rack_vanishing_points(obs)
    R = oriented_axes(obs, vps, cam.K_inv) if len(vps) >= 2 else None
    if R is None:
        return None
    u, m = Rb[:, 2], Rb[:, 0]
    xr = R[:, 0] - u * (u @ R[:, 0])
    th = float(np.arctan2(np.cross(m, xr) @ u, m @ xr))
    return th if x_near is None else float(x_near[0] + wrap_pi(th - x_near[0]))


def start_at(obs, cam: Intrinsics, Rb, theta: float, dims: RackDimensions) -> np.ndarray:
    """x = (theta, a, b) with the rack's origin by linear least squares at this theta."""
    t = translation_given_rotation(obs, Rb @ rot_z(theta), cam, dims)
    return np.array([theta, t @ Rb[:, 1], t @ Rb[:, 2]])


def distinct_solutions(a, b, config: SolverConfig) -> bool:
    """Two window solutions that differ in the newest theta, the arm-plane offset or
    the focal length by more than ``config.distinct_hypotheses``."""
    theta_deg, offset_m, log_focal = config.distinct_hypotheses
    return (
        abs(wrap_pi(a.x[-1, 0] - b.x[-1, 0])) > np.deg2rad(theta_deg)
        or abs(a.s[6] - b.s[6]) > offset_m
        or abs(a.s[0] - b.s[0]) > log_focal
    )
