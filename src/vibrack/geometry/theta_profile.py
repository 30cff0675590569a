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
"""

from __future__ import annotations

import numpy as np

from vibrack.geometry.motion_prior import MotionPrior
from vibrack.geometry.solver_config import SolverConfig

#: the widest the grid reaches (radians); its points are half a curvature sigma apart
_MAX_HALF_WIDTH_RAD = np.deg2rad(45.0)
#: Gauss-Newton steps on (a, b) at each theta of the grid
_OFFSET_STEPS = 3


def profile_cost(local, thetas: np.ndarray, x: np.ndarray, x_prev, motion):
    """F(theta) (K,) for thetas (K,) rad: ``local``'s data term plus the motion term
    from ``x_prev`` (None: data only; ``motion`` a ``motion_prior.MotionPrior``), the
    offsets (a, b) re-solved at each theta from ``x``'s.  ``local`` is a
    ``window_prior.LocalProblem``."""
    K = len(thetas)
    cos, sin = np.cos(thetas)[:, None, None], np.sin(thetas)[:, None, None]
    cub = cos * local.A[None] + sin * local.B[None] + local.C[None]
    base = np.concatenate([np.broadcast_to(local.mount, (K, *local.mount.shape)), cub], axis=1)
    base = base + local.Rb[:, 0] * local.d
    Da, Db = local.Rb[:, 1], local.Rb[:, 2]
    ab = np.tile(x[1:3], (K, 1))
    prev = None if x_prev is None else np.asarray(x_prev, float)
    for step in range(_OFFSET_STEPS + 1):
        X = base + ab[:, 0, None, None] * Da + ab[:, 1, None, None] * Db
        z = np.maximum(X[..., 2], 1e-3)
        iz = 1.0 / z
        r = (local.f * X[..., :2] * iz[..., None] + local.c - local.obs) * local.sw[:, None]
        e2 = np.sum(r * r, axis=-1)  # (K, n)
        data = 0.5 * np.sum(local.k2 * np.log1p(e2 / local.k2), axis=1)
        data = np.where(np.any(X[..., 2] <= 1e-3, axis=1), np.inf, data)
        if prev is not None:
            d = np.column_stack([thetas - prev[0], ab - prev[1:3]])
            step_cost, step_curv, _ = motion.terms(d)
            motion_f = np.sum(step_cost, axis=1)
        else:
            motion_f = np.zeros(K)
        if step == _OFFSET_STEPS:
            return data + motion_f
        w = 1.0 / (1.0 + e2 / local.k2)
        k = (local.f * iz)[..., None] * local.sw[:, None]
        Ja = k * (Da[:2] - X[..., :2] * (iz * Da[2])[..., None])  # (K, n, 2)
        Jb = k * (Db[:2] - X[..., :2] * (iz * Db[2])[..., None])
        haa = np.sum(w * np.sum(Ja * Ja, -1), 1)
        hab = np.sum(w * np.sum(Ja * Jb, -1), 1)
        hbb = np.sum(w * np.sum(Jb * Jb, -1), 1)
        ga = np.sum(w * np.sum(Ja * r, -1), 1)
        gb = np.sum(w * np.sum(Jb * r, -1), 1)
        if prev is not None:
            dab = ab - prev[1:3]
            curv = step_curv[:, 1:]
            haa, hbb = haa + curv[:, 0], hbb + curv[:, 1]
            ga, gb = ga + curv[:, 0] * dab[:, 0], gb + curv[:, 1] * dab[:, 1]
        det = haa * hbb - hab * hab
        ok = det > 1e-12
        det = np.where(ok, det, 1.0)
        ab = ab - np.where(
            ok[:, None],
            np.column_stack([hbb * ga - hab * gb, haa * gb - hab * ga]) / det[:, None],
            0,
        )
    raise AssertionError("unreachable")


def excess_theta_var(local, x: np.ndarray, x_prev, dt_s: float, config: SolverConfig) -> float:
    """rad^2 to add to the newest frame's Laplace variance of theta: the profile
    posterior's variance about x[0] less the variance its curvature there implies
    (module docstring); 0 where the conditional is Gaussian, and 0 when
    ``config.theta_profile_sigmas`` is 0 (the profile left out)."""
    if config.theta_profile_sigmas <= 0:
        return 0.0
    motion = MotionPrior.of(dt_s, config)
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
