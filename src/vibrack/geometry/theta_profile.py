"""The newest frame's theta beyond the Gaussian approximation: its profile posterior.

The window's sigma_theta is a Laplace (Gauss-Newton) approximation.  For the newest
frame it can be far too narrow: the motion prior is a Cauchy in the step, sharply
peaked at "the rack held" with heavy tails, and a frame whose keypoints pin theta down
only weakly (a small or end-on rack) sits between that peak and what its data say.
The curvature at the answer then sees the prior's peak and states a sigma of about a
degree while the data leave tens of degrees possible: the answers that were confidently
wrong at a turn's onset.

With the camera and the previous frame at their estimates, the conditional posterior
of theta is evaluated on a grid: for each theta the frame's in-plane offsets (a, b) are
re-solved (Gauss-Newton, Cauchy-weighted data, the motion prior), giving the profile
cost F(theta) (data term (1) and motion term (2) of ``geometry.estimator``).  Its
variance about the answer, sum p (theta - theta_hat)^2 with p = exp(-(F - F_min)),
is compared with the variance its curvature at the answer implies; where the profile
is wider, the difference is added to the window's variance (``excess_theta_var``).
Where the conditional is Gaussian the two agree and nothing is added.

While a camera starts up its own state is as uncertain as theta, and the conditional
at a fixed camera misses the trade between them: a camera's first frame stated
+/-9 deg on an answer 52 deg off, where the information in its keypoints allows no
better than +/-16 deg (``evaluate.information_bound``).  Until the camera is known the
profile is therefore taken with the whole window re-solved at each theta (camera,
every frame; ``camera_free_excess_var``), on a grid half a Laplace sigma apart within
three of them and every ``_COARSE_STEP_DEG`` beyond, over theta's whole half-turn.
"""

from __future__ import annotations

import numpy as np

from vibrack.geometry.motion_prior import MotionPrior
from vibrack.geometry.solver_config import SolverConfig
from vibrack.geometry.window_kernel import profile_kernel
from vibrack.geometry.window_prior import WindowFrame, WindowState, solve_window
from vibrack.geometry.window_terms import MIN_DEPTH_M

#: the widest the grid reaches (radians); its points are half a curvature sigma apart
_MAX_HALF_WIDTH_RAD = np.deg2rad(45.0)
#: Gauss-Newton steps on (a, b) at each theta of the grid
_OFFSET_STEPS = 3
#: the camera-free profile's grid beyond three Laplace sigmas (deg), and the stiffness
#: (rad^-2) that holds the newest theta at a grid point while the window is re-solved
_COARSE_STEP_DEG = 10.0
_PIN_STIFFNESS = 1e8


def profile_cost(local, thetas: np.ndarray, x: np.ndarray, x_prev, motion):
    """F(theta) (K,) for thetas (K,) rad: ``local``'s data term plus the motion term
    from ``x_prev`` (None: data only; ``motion`` a ``motion_prior.MotionPrior``), the
    offsets (a, b) re-solved at each theta from ``x``'s.  ``local`` is a
    ``window_prior.LocalProblem``."""
    has_prev = x_prev is not None
    # the step's centre moves the previous x: the kernel measures steps from there
    prev = np.asarray(x_prev, float) + motion.centre if has_prev else np.zeros(3)
    hold = np.broadcast_to(motion.hold, (3,)).astype(float)
    move = np.broadcast_to(motion.move, (3,)).astype(float)
    return profile_kernel(
        local.A, local.B, local.C, local._Da, local._Db, local.f, local.c, local.obs, local.sw,
        local.k2, MIN_DEPTH_M, np.asarray(thetas, float), np.asarray(x[1:3], float), prev,
        has_prev, hold, move, float(motion.move_share), _OFFSET_STEPS,
    )  # fmt: skip


def excess_theta_var(local, x: np.ndarray, x_prev, dt_s: float, config: SolverConfig,
                     arm_step_m=None) -> float:  # fmt: skip
    """rad^2 to add to the newest frame's Laplace variance of theta: the profile
    posterior's variance about x[0] less the variance its curvature there implies
    (module docstring); 0 where the conditional is Gaussian, and 0 when
    ``config.theta_profile_sigmas`` is 0 (the profile left out)."""
    if config.theta_profile_sigmas <= 0:
        return 0.0
    motion = MotionPrior.of(dt_s, config, arm_step_m)
    h = 1e-3  # rad: the curvature by central differences
    F0, Fm, Fp = profile_cost(local, x[0] + np.array([0.0, -h, h]), x, x_prev, motion)
    curv = (Fm + Fp - 2.0 * F0) / h**2
    if not np.isfinite(curv) or curv <= 0:
        return 0.0
    sigma = 1.0 / np.sqrt(curv)
    half = config.theta_profile_sigmas
    grid = np.linspace(-half, half, int(round(4 * half)) + 1)  # half a sigma apart
    offsets = grid * min(sigma, _MAX_HALF_WIDTH_RAD / half)
    F = profile_cost(local, x[0] + offsets, x, x_prev, motion)
    p = np.exp(-(F - np.min(F)))
    var = float(np.sum(p * offsets**2) / np.sum(p))
    return max(var - sigma**2, 0.0)


def start_up_grid_rad(sigma_rad: float) -> np.ndarray:
    """Offsets (rad, sorted, 0 included) of the camera-free profile's grid about the
    answer: half a Laplace sigma apart within three sigmas, every ``_COARSE_STEP_DEG``
    beyond, within theta's half-turn (-90, 90) deg."""
    half_turn = np.pi / 2
    dense = 0.5 * sigma_rad * np.arange(-6, 7)
    coarse = np.deg2rad(np.arange(-90.0 + _COARSE_STEP_DEG, 90.0, _COARSE_STEP_DEG))
    coarse = coarse[np.abs(coarse) > 3 * sigma_rad]
    grid = np.concatenate([dense[np.abs(dense) < half_turn], coarse])
    return np.unique(grid)


def camera_free_excess_var(state, data, sigma_px, config: SolverConfig, solution,
                           k: int = -1) -> float:  # fmt: skip
    """rad^2 to add to window frame k's Laplace variance of theta (the newest by
    default) while the camera starts up: the variance about its answer of its profile
    posterior with the camera and every frame of the window re-solved at each theta
    (module docstring), less the Laplace variance; 0 when ``config.theta_profile_sigmas``
    is 0.  ``solution`` is the window's ``WindowSolution`` at ``state``, ``data`` its
    ``WindowData``."""
    if config.theta_profile_sigmas <= 0:
        return 0.0
    laplace = float(solution.theta_var[k])
    if not np.isfinite(laplace) or laplace <= 0:
        return 0.0
    offsets = start_up_grid_rad(np.sqrt(laplace))
    theta_hat = float(solution.x[k, 0])
    cost = {0.0: solution.cost}
    for side in (offsets[offsets > 0], offsets[offsets < 0][::-1]):
        s, x = solution.s, solution.x  # each point starts from its neighbour's solution
        for off in side:
            frames = [WindowFrame(fr.obs, xi.copy(), fr.dt_s, fr.weight)
                      for fr, xi in zip(state.frames, x, strict=True)]  # fmt: skip
            frames[k].x[0] = theta_hat + off
            trial = WindowState(state.R_b0, s.copy(), state.prior, state.width_px, frames)
            pin = (theta_hat + off, _PIN_STIFFNESS)
            r = solve_window(trial, data, sigma_px, config, pin_theta=pin, pin_frame=k)
            cost[float(off)] = r.cost - 0.5 * _PIN_STIFFNESS * (r.x[k, 0] - pin[0]) ** 2
            s, x = r.s, r.x
    grid = np.array(sorted(cost))
    F = np.array([cost[g] for g in grid])
    p = np.exp(-(F - np.min(F)))
    var = float(np.trapezoid(p * grid**2, grid) / np.trapezoid(p, grid))
    return max(var - laplace, 0.0)
