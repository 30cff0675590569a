"""Term (1) of the sequence estimator (``geometry.estimator``): its noise and outlier
model, estimated from the camera's own frames.

* a keypoint's weight: the detector's confidence (0 where not seen), a guessed point's
  capped so that its scale is ``guessed_noise_px``;
* each keypoint's noise scale sigma_j, from the window's residuals;
* the correlation rho of the detector's errors between frames of one view, and the
  share of a repeated view's evidence a new frame of it adds;
* a frame's misfit (Birge ratio), by which its sigma is widened.

The Cauchy kernel itself (the outlier model's influence) is in ``window_terms``.
"""

from __future__ import annotations

import numpy as np

from vibrack.geometry.solver_config import SolverConfig
from vibrack.geometry.window_terms import N_LOCAL, N_SHARED


def wrap_pi_array(a: np.ndarray) -> np.ndarray:
    """Angle differences (rad) wrapped into [-pi/2, pi/2) (the rack's 180 deg symmetry)."""
    return (a + np.pi / 2) % np.pi - np.pi / 2


def wrap_pi(a: float) -> float:
    return float(wrap_pi_array(np.asarray(a, float)))


def point_weights(observations, noise_px: np.ndarray, config: SolverConfig) -> np.ndarray:
    """(N, 10) each point's weight in term (1) for N observations: the detector's
    confidence, 0 where not seen; a point taken as a guess (placed by the pose model,
    called hidden by the visibility stage) weighs as if its scale were
    ``guessed_noise_px``."""
    conf = np.stack([obs.confidence for obs in observations])
    guessed = [obs.guessed for obs in observations]
    if all(g is None or not g.any() for g in guessed):
        return conf
    flags = np.stack([np.zeros(10, bool) if g is None else g for g in guessed])
    guess = (noise_px / config.guessed_noise_px) ** 2
    return np.where(flags & (conf > 0), np.minimum(conf, guess), conf)


def same_view(xa: np.ndarray, xb: np.ndarray, config: SolverConfig) -> np.ndarray:
    """Whether poses xa (..., 3) and xb (..., 3) are one view: theta within
    ``view_theta_deg``, the origin within ``view_shift_m``."""
    close = np.abs(wrap_pi_array(xa[..., 0] - xb[..., 0])) < np.deg2rad(config.view_theta_deg)
    return close & (np.max(np.abs(xa[..., 1:] - xb[..., 1:]), axis=-1) < config.view_shift_m)


def view_weight(x: np.ndarray, earlier, rho: float, config: SolverConfig) -> float:
    """Term (1)'s weight of a frame whose pose x repeats ``k`` earlier frames'.  The
    detector's errors on one view are correlated from frame to frame (rho): n
    equicorrelated looks carry the information of I(n) = n / (1 + (n - 1) rho)
    independent ones, so the (k+1)-th adds I(k + 1) - I(k) (at least
    ``view_weight_floor``): a held rack's hundredth frame is not a hundredth independent
    look at the camera."""
    if not rho or not len(earlier):
        return 1.0
    k = int(same_view(np.asarray(earlier), x, config).sum())
    info = lambda n: n / (1.0 + (n - 1) * rho)  # noqa: E731
    return float(max(info(k + 1) - info(k), config.view_weight_floor))


def view_correlation(frames, residual_vec_px: np.ndarray, config: SolverConfig) -> float:
    """rho: the correlation of consecutive window frames' residual vectors (N, 10, 2)
    where both show one view, shrunk towards ``view_error_correlation`` with
    ``view_correlation_weight`` pairs' weight and kept in [0, 0.95].  Independent
    keypoint noise gives ~0; a detector that makes the same error on a held rack, frame
    after frame, gives ~1."""
    r = residual_vec_px
    x = np.stack([fr.x for fr in frames])
    pairs = same_view(x[1:], x[:-1], config)
    both = (np.abs(r[1:]).sum(axis=2) > 0) & (np.abs(r[:-1]).sum(axis=2) > 0)  # (N-1, 10)
    use = both & pairs[:, None]
    n_pairs = int((pairs & both.any(axis=1)).sum())
    num = float(np.sum(r[1:] * r[:-1] * use[..., None]))
    den_a = float(np.sum(r[:-1] ** 2 * use[..., None]))
    den_b = float(np.sum(r[1:] ** 2 * use[..., None]))
    measured = num / np.sqrt(den_a * den_b) if n_pairs and den_a > 0 and den_b > 0 else 0.0
    w0 = config.view_correlation_weight
    rho = (w0 * config.view_error_correlation + n_pairs * measured) / (w0 + n_pairs)
    return float(np.clip(rho, 0.0, 0.95))


def noise_scales(seen: np.ndarray, residual_px: np.ndarray, noise_now: np.ndarray,
                 config: SolverConfig):  # fmt: skip
    """sigma_j of each keypoint (10,) from the window's residual norms (N, 10) of the
    points seen (N, 10) (their weights in term (1) above 0).  The
    median 2-D norm of Gaussian residuals is sigma sqrt(2 ln 2), scaled by
    sqrt(R / (R - P)) for the P parameters fitted to R residuals.  The pooled scale is
    shrunk towards ``noise_prior_px`` (worth ``noise_prior_weight`` points), and each
    keypoint's towards the pooled one (worth ``keypoint_noise_weight`` frames): a
    detector finds the rack's junctions far better than the mount's ends."""
    c = config
    r = np.where(seen, residual_px, np.nan)
    n = int(seen.sum())
    if not n:
        return noise_now
    n_par = N_SHARED + N_LOCAL * len(seen)
    dof = np.sqrt(2 * n / max(2 * n - n_par, 0.5 * n)) / np.sqrt(2 * np.log(2))
    pooled = float(np.median(residual_px[seen])) * dof
    w0 = c.noise_prior_weight
    pooled = np.sqrt((w0 * c.noise_prior_px**2 + n * pooled**2) / (w0 + n))
    n_j = seen.sum(axis=0)
    each = np.where(n_j > 0, _column_medians(r, n_j), pooled) * dof
    wk = c.keypoint_noise_weight
    sigma = np.sqrt((wk * pooled**2 + n_j * each**2) / (wk + n_j))
    return np.maximum(sigma, c.noise_floor_px)


def _column_medians(r: np.ndarray, n_j: np.ndarray) -> np.ndarray:
    """Each column's median of r (N, 10) over its n_j (10,) values that are not NaN (NaN
    sorts last); 0 where a column has none."""
    ordered = np.sort(r, axis=0)
    lo, hi = np.maximum((n_j - 1) // 2, 0), np.maximum(n_j // 2, 0)
    cols = np.arange(r.shape[1])
    med = 0.5 * (ordered[lo, cols] + ordered[np.minimum(hi, len(r) - 1), cols])
    return np.where(n_j > 0, med, 0.0)


def birge_ratio(weights: np.ndarray, residual_px: np.ndarray, noise_px, config: SolverConfig):
    """A frame's misfit max(1, sqrt(chi^2 / (2n - 3))) over its kept points (kernel
    weights (10,) at least ``outlier_weight``; residual norms (10,) whitened by the
    sigmas): a frame its noise model does not explain (a pose model that pulled
    junctions onto the wrong rods fits no rigid rack well) has its sigma widened by it,
    never narrowed."""
    kept = weights >= config.outlier_weight
    n = int(kept.sum())
    if n < 2:
        return 1.0
    chi2 = float(np.sum((residual_px[kept] / np.broadcast_to(noise_px, kept.shape)[kept]) ** 2))
    return max(1.0, float(np.sqrt(chi2 / max(2 * n - N_LOCAL, 1))))
