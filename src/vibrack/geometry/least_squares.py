"""A small batched Levenberg-Marquardt for the rack pose fits.

The problems here are tiny (4-8 parameters, <= 20 residuals), where SciPy's
``least_squares`` spends most of its time in Python overhead.  This solver evaluates
the residuals of all finite-difference probes in one vectorised call, so one
iteration costs one NumPy pass (Madsen, Nielsen & Tingleff, *Methods for Non-Linear
Least Squares Problems*, 2004, sec. 3.2, for the damping strategy).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

#: residual function: params (B, P) -> residuals (B, M)
BatchedResiduals = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class LeastSquaresResult:
    """Solution of a least-squares fit.

    Attributes:
        x: (P,) parameters.
        cost: sum of squared (weighted) residuals at x.
        residuals: (M,) residuals at x.
        jtj: (P, P) Gauss-Newton information J^T J at x (unit residual variance).
        iterations: iterations run.
    """

    x: np.ndarray
    cost: float
    residuals: np.ndarray
    jtj: np.ndarray
    iterations: int


def levenberg_marquardt(
    fun: BatchedResiduals,
    x0: np.ndarray,
    steps: np.ndarray,
    max_iter: int = 30,
    huber: float | None = None,
    rel_tol: float = 1e-10,
) -> LeastSquaresResult:
    """Minimise sum rho(r_i(x)^2) from x0.

    Args:
        fun: batched residuals, (B, P) -> (B, M).
        x0: (P,) start.
        steps: (P,) forward-difference step per parameter (its natural scale).
        max_iter: iteration cap.
        huber: Huber threshold in residual units (None = plain squares).  Applied by
            iteratively re-weighting, which keeps a few gross keypoint errors from
            dragging the fit.
        rel_tol: stop when the relative cost decrease falls below this.
    """
    x = np.asarray(x0, float).copy()
    steps = np.asarray(steps, float)
    P = x.size
    probes = np.vstack([x, x + np.diag(steps)])
    r_all = fun(probes)
    lam = 1e-3
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007 - `it` is reported
        r = r_all[0]
        J = (r_all[1:] - r[None, :]).T / steps[None, :]
        w = _huber_weights(r, huber)
        Jw = J * w[:, None]
        jtj = Jw.T @ J
        g = Jw.T @ r
        cost = float(np.sum(w * r**2))
        improved = False
        for _ in range(8):
            A = jtj + lam * np.diag(np.diag(jtj) + 1e-12)
            try:
                dx = -np.linalg.solve(A, g)
            except np.linalg.LinAlgError:
                lam *= 10
                continue
            xn = x + dx
            probes = np.vstack([xn, xn + np.diag(steps)])
            rn_all = fun(probes)
            rn = rn_all[0]
            cost_new = float(np.sum(_huber_weights(rn, huber) * rn**2))
            if np.isfinite(cost_new) and cost_new < cost:
                x, r_all = xn, rn_all
                lam = max(lam / 3, 1e-9)
                improved = True
                break
            lam *= 10
        if not improved or (cost - cost_new) <= rel_tol * max(cost, 1e-300):
            break
    r = r_all[0]
    J = (r_all[1:] - r[None, :]).T / steps[None, :]
    w = _huber_weights(r, huber)
    jtj = (J * w[:, None]).T @ J
    return LeastSquaresResult(
        x=x, cost=float(np.sum(w * r**2)), residuals=r, jtj=jtj, iterations=it
    )


def _huber_weights(r: np.ndarray, huber: float | None) -> np.ndarray:
    if huber is None:
        return np.ones_like(r)
    a = np.abs(r)
    return np.where(a <= huber, 1.0, huber / np.maximum(a, 1e-300))


def rodrigues_batch(omega: np.ndarray) -> np.ndarray:
    """Rotation vectors (B, 3), radians -> rotation matrices (B, 3, 3)."""
    omega = np.asarray(omega, float)
    theta = np.linalg.norm(omega, axis=1)
    small = theta < 1e-12
    k = omega / np.where(small, 1.0, theta)[:, None]
    Kx = np.zeros((len(omega), 3, 3))
    Kx[:, 0, 1], Kx[:, 0, 2] = -k[:, 2], k[:, 1]
    Kx[:, 1, 0], Kx[:, 1, 2] = k[:, 2], -k[:, 0]
    Kx[:, 2, 0], Kx[:, 2, 1] = -k[:, 1], k[:, 0]
    s, c = np.sin(theta)[:, None, None], np.cos(theta)[:, None, None]
    R = np.eye(3)[None] + s * Kx + (1 - c) * (Kx @ Kx)
    R[small] = np.eye(3)
    return R
