"""A small Levenberg-Marquardt for the rack pose fits, plus rotation helpers.

The problems here are tiny (3-8 parameters, <= 20 residuals), where SciPy's
``least_squares`` spends most of its time in Python overhead.  This solver takes an
analytic Jacobian and a ``plus`` (retraction) so rotations are updated on the
manifold, R <- R exp([dw]x) (Madsen, Nielsen & Tingleff, *Methods for Non-Linear
Least Squares Problems*, 2004, sec. 3.2, for the damping strategy).  A robust loss is
applied by iterative re-weighting so a few gross keypoint errors do not drag the fit:
Huber on each residual, or Cauchy on each keypoint's 2-D residual (:class:`CauchyLoss`;
Hartley & Zisserman, *Multiple View Geometry*, 2nd ed., sec. A6.8).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class CauchyLoss:
    """Cauchy loss on each point's 2-D residual e (pixels): rho(e) = c^2 log(1 + e^2/c^2).

    Unlike Huber's, its influence falls off beyond ``scale_px``: a keypoint the detector
    guessed 4-10 px off behind an occluder pulls the fit less the further off it is.
    Residual vectors are read as (x, y) pairs, point by point.
    """

    scale_px: float

    def _sq_norms(self, r: np.ndarray) -> np.ndarray:
        if r.size % 2:
            raise ValueError(f"CauchyLoss needs (x, y) residual pairs, got {r.size} residuals")
        return r[0::2] ** 2 + r[1::2] ** 2

    def weights(self, r: np.ndarray) -> np.ndarray:
        """(M,) IRLS weights rho'(e^2): 1 / (1 + e^2/c^2), the same for x and y."""
        return np.repeat(1.0 / (1.0 + self._sq_norms(r) / self.scale_px**2), 2)

    def cost(self, r: np.ndarray) -> float:
        c2 = self.scale_px**2
        return float(c2 * np.sum(np.log1p(self._sq_norms(r) / c2)))


#: a robust loss: a Huber threshold (residual units), a CauchyLoss, or None (squares)
Loss = float | CauchyLoss | None


def robust_weights(r: np.ndarray, loss: Loss) -> np.ndarray:
    """(M,) IRLS weights of the residuals r (M,) under ``loss``."""
    if isinstance(loss, CauchyLoss):
        return loss.weights(r)
    return huber_weights(r, loss)


def robust_cost(r: np.ndarray, loss: Loss) -> float:
    """The robust cost of r under ``loss`` (for Huber the re-weighted squares w r^2)."""
    if isinstance(loss, CauchyLoss):
        return loss.cost(r)
    return float(huber_weights(r, loss) @ r**2)


@dataclass(frozen=True)
class LeastSquaresResult:
    """Solution of a least-squares fit.

    Attributes:
        state: the solution (whatever the problem's state type is).
        cost: the robust cost at the solution (:func:`robust_cost`).
        residuals: (M,) residuals.
        jtj: (P, P) Gauss-Newton information J^T W J (unit residual variance,
            W the loss's IRLS weights).
        iterations: iterations run.
    """

    state: Any
    cost: float
    residuals: np.ndarray
    jtj: np.ndarray
    iterations: int


def levenberg_marquardt(
    evaluate: Callable[[Any], tuple[np.ndarray, np.ndarray]],
    residual: Callable[[Any], np.ndarray],
    plus: Callable[[Any, np.ndarray], Any],
    state0: Any,
    max_iter: int = 30,
    loss: Loss = None,
    rel_tol: float = 1e-4,
    step_tol: float = 1e-8,
) -> LeastSquaresResult:
    """Minimise the robust cost of r(state) (``loss``; plain squares when None).

    Args:
        evaluate: state -> (r (M,), J (M, P)).
        residual: state -> r (M,), the cheap call used to test a step.
        plus: (state, dx (P,)) -> new state.
        state0: the start.
        loss: a Huber threshold in residual units, a CauchyLoss, or None.
        rel_tol: stop when the relative cost decrease falls below this.
        step_tol: stop when max |dx| falls below this.
    """
    state = state0
    r, J = evaluate(state)
    lam = 1e-4
    it = 0
    cost = robust_cost(r, loss)
    on_diagonal = np.diag_indices(J.shape[1])
    for it in range(1, max_iter + 1):  # noqa: B007 - `it` is reported
        w = robust_weights(r, loss)
        Jw = J * w[:, None]
        jtj = Jw.T @ J
        g = Jw.T @ r
        diag = jtj.diagonal() + 1e-12
        accepted = converged = False
        for _ in range(10):
            damped = jtj.copy()  # jtj + lam diag(diag), the damping added in place
            damped[on_diagonal] += lam * diag
            try:
                dx = -np.linalg.solve(damped, g)
            except np.linalg.LinAlgError:
                lam *= 10
                continue
            # the decrease the local quadratic model promises: when it is negligible
            # the fit has converged, and testing the step would only cost evaluations
            predicted = -(2.0 * g @ dx + dx @ jtj @ dx)
            if predicted <= rel_tol * max(cost, 1e-300) or np.max(np.abs(dx)) < step_tol:
                converged = True
                break
            cand = plus(state, dx)
            rn = residual(cand)
            cost_new = robust_cost(rn, loss)
            if np.isfinite(cost_new) and cost_new <= cost:
                state, accepted = cand, True
                lam = max(lam * 0.3, 1e-10)
                break
            lam *= 10
        if converged or not accepted:
            break
        r, J = evaluate(state)  # the residuals the accepted step was tested on
        if cost - cost_new <= rel_tol * max(cost, 1e-300):
            break
        cost = cost_new
    w = robust_weights(r, loss)
    return LeastSquaresResult(
        state=state,
        cost=robust_cost(r, loss),
        residuals=r,
        jtj=(J * w[:, None]).T @ J,
        iterations=it,
    )


def huber_weights(r: np.ndarray, huber: float | None) -> np.ndarray:
    """IRLS weights of the Huber loss: 1 inside the threshold, huber / |r| outside."""
    if huber is None:
        return np.ones_like(r)
    a = np.abs(r)
    return np.where(a <= huber, 1.0, huber / np.maximum(a, 1e-300))


def skew(v: np.ndarray) -> np.ndarray:
    """[v]x for v (..., 3) -> (..., 3, 3)."""
    v = np.asarray(v, float)
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def rodrigues(omega: np.ndarray) -> np.ndarray:
    """Rotation vector (3,), radians -> rotation matrix (3, 3)."""
    x, y, z = float(omega[0]), float(omega[1]), float(omega[2])
    theta = math.sqrt(x * x + y * y + z * z)
    if theta < 1e-12:
        return np.eye(3)
    x, y, z = x / theta, y / theta, z / theta
    s, c = math.sin(theta), math.cos(theta)
    v = 1.0 - c
    return np.array(
        [
            [c + x * x * v, x * y * v - z * s, x * z * v + y * s],
            [y * x * v + z * s, c + y * y * v, y * z * v - x * s],
            [z * x * v - y * s, z * y * v + x * s, c + z * z * v],
        ]
    )


def rodrigues_batch(omega: np.ndarray) -> np.ndarray:
    """Rotation vectors (B, 3), radians -> rotation matrices (B, 3, 3)."""
    omega = np.asarray(omega, float)
    theta = np.linalg.norm(omega, axis=1)
    small = theta < 1e-12
    Kx = skew(omega / np.where(small, 1.0, theta)[:, None])
    s, c = np.sin(theta)[:, None, None], np.cos(theta)[:, None, None]
    R = np.eye(3)[None] + s * Kx + (1 - c) * (Kx @ Kx)
    R[small] = np.eye(3)
    return R


def finite_difference_problem(fun: Callable[[np.ndarray], np.ndarray], steps: np.ndarray):
    """(evaluate, residual, plus) for a vector state from a *batched* residual function
    fun: (B, P) -> (B, M); the Jacobian comes from forward differences of ``steps``
    (P,), all probes evaluated in one vectorised call."""
    steps = np.asarray(steps, float)

    def evaluate(x):
        r_all = fun(np.vstack([x, x + np.diag(steps)]))
        return r_all[0], ((r_all[1:] - r_all[0][None]) / steps[:, None]).T

    def residual(x):
        return fun(x[None])[0]

    return evaluate, residual, lambda x, dx: x + dx
