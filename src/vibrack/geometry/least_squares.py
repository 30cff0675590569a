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
from typing import Any, NamedTuple, Protocol

import numpy as np


@dataclass(frozen=True)
class CauchyLoss:
    """Cauchy loss on each point's 2-D residual e (pixels): rho(e) = c^2 log(1 + e^2/c^2).

    Unlike Huber's, its influence falls off beyond ``scale_px``: a keypoint the detector
    guessed 4-10 px off behind an occluder pulls the fit less the further off it is.
    Residual vectors are read as (x, y) pairs, point by point.
    """

    scale_px: float


#: a robust loss: a Huber threshold (residual units), a CauchyLoss, or None (squares)
Loss = float | CauchyLoss | None


def robust_weights(r: np.ndarray, loss: Loss) -> np.ndarray:
    """(M,) IRLS weights of the residuals r (M,) under ``loss`` (``loss_rows``)."""
    return loss_rows(np.asarray(r, float)[None], loss)[0][0]


def robust_cost(r: np.ndarray, loss: Loss) -> float:
    """The robust cost of r (M,) under ``loss`` (for Huber the re-weighted squares w r^2)."""
    return float(loss_rows(np.asarray(r, float)[None], loss)[1][0])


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


def loss_rows(r: np.ndarray, loss: Loss) -> tuple[np.ndarray, np.ndarray]:
    """(IRLS weights (b, M), robust costs (b,)) of b residual rows r (b, M) under ``loss``:
    Cauchy on each (x, y) pair, rho(e) = c^2 log(1 + e^2/c^2), weight 1 / (1 + e^2/c^2) for
    x and y alike; Huber on each residual, weight 1 inside, threshold / |r| outside."""
    if isinstance(loss, CauchyLoss):
        if r.shape[1] % 2:
            raise ValueError(f"CauchyLoss needs (x, y) residual pairs, got {r.shape[1]} residuals")
        c2 = loss.scale_px**2
        e2 = r[:, 0::2] ** 2 + r[:, 1::2] ** 2
        return np.repeat(1.0 / (1.0 + e2 / c2), 2, axis=1), c2 * np.log1p(e2 / c2).sum(axis=1)
    w = huber_weights(r, loss)
    return w, (w * r * r).sum(axis=1)


class BatchProblem(Protocol):
    """B least-squares problems of the same shape (M residuals, P parameters), each with
    its own state, solved side by side by :func:`levenberg_marquardt_batch`."""

    def evaluate(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(r (b, M), J (b, M, P)) at the current states of problems ``idx`` (b,)."""

    def propose(self, idx: np.ndarray, dx: np.ndarray) -> np.ndarray:
        """r (b, M) at each problem's state moved by dx (b, P); kept as its candidate."""

    def accept(self, idx: np.ndarray) -> None:
        """The candidates of problems ``idx`` become their states."""


class BatchResult(NamedTuple):
    """What :func:`levenberg_marquardt_batch` ends with: residuals (B, M) and Jacobians
    (B, M, P) at each problem's final state, and the iterations each ran (B,)."""

    residuals: np.ndarray
    jacobians: np.ndarray
    iterations: np.ndarray


def _solve_damped(A: np.ndarray, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(dx (b, P, 1) = -A^-1 g, solved (b,) bool) for stacks A (b, P, P), g (b, P, 1)."""
    try:
        if len(A) == 1:  # NumPy's stacked solve costs more per call than one 2-D solve
            return -np.linalg.solve(A[0], g[0])[None], None
        return -np.linalg.solve(A, g), None
    except np.linalg.LinAlgError:  # one singular system: the others one at a time
        dx, ok = np.zeros_like(g), np.ones(len(A), bool)
        for i in range(len(A)):
            try:
                dx[i] = -np.linalg.solve(A[i], g[i])
            except np.linalg.LinAlgError:
                ok[i] = False
        return dx, ok


def levenberg_marquardt_batch(
    problem: BatchProblem,
    n_problems: int,
    loss: Loss = None,
    max_iter: int = 30,
    rel_tol: float = 1e-4,
    step_tol: float = 1e-8,
    damping_tries: int = 10,
) -> BatchResult:
    """Minimise each problem's robust cost (``loss``; plain squares when None), every
    problem on its own schedule but all in one set of array operations.

    The one Levenberg-Marquardt of the project (Madsen, Nielsen & Tingleff 2004, sec. 3.2):
    IRLS weights w from ``loss`` at the current residuals; the step solves (J^T W J + lam
    diag(J^T W J)) dx = -J^T W r; a problem has converged when the decrease the local
    quadratic model promises is below ``rel_tol`` of its cost or max |dx| < ``step_tol``;
    otherwise the step is tried and kept if the cost does not rise (lam x 0.3), else lam
    x 10 and up to ``damping_tries`` tries; a problem stops when it converged, no damping
    gave a decrease, or an accepted step lowered its cost by less than ``rel_tol``.
    Written for small problems (P <= 8, M <= 40) where NumPy's per-call cost dominates:
    whole arrays where every problem takes part, index subsets only where some do not.
    """
    r, J = problem.evaluate(np.arange(n_problems))
    r, J = np.array(r, float), np.array(J, float)
    cost = loss_rows(r, loss)[1]
    eye = np.eye(J.shape[2])
    lam = np.full(n_problems, 1e-4)
    iterations = np.zeros(n_problems, int)
    active = np.ones(n_problems, bool)
    for it in range(1, max_iter + 1):
        idx = np.flatnonzero(active)
        if not idx.size:
            break
        iterations[idx] = it
        rI, JI = (r, J) if idx.size == n_problems else (r[idx], J[idx])
        w, _ = loss_rows(rI, loss)
        JwT = (JI * w[..., None]).transpose(0, 2, 1)
        jtj = JwT @ JI
        g = JwT @ rI[..., None]  # (b, P, 1)
        scaled = (np.einsum("bii->bi", jtj) + 1e-12)[..., None] * eye  # diag(J^T W J)
        cost_i = cost[idx]
        floor = rel_tol * np.maximum(cost_i, 1e-300)
        accepted = np.zeros(idx.size, bool)
        trying = np.ones(idx.size, bool)  # neither converged, accepted nor out of tries
        cost_new = cost_i.copy()
        for _ in range(damping_tries):
            k = np.flatnonzero(trying)
            if not k.size:
                break
            every = k.size == idx.size
            jk, gk = (jtj, g) if every else (jtj[k], g[k])
            lam_k = lam[idx[k]]
            dx, solved = _solve_damped(
                jk + lam_k[:, None, None] * (scaled if every else scaled[k]), gk
            )
            if solved is not None:  # a singular system: damp it more and try again
                lam[idx[k[~solved]]] *= 10
                k, dx, jk, gk = k[solved], dx[solved], jk[solved], gk[solved]
            # the decrease the local quadratic model promises: when it is negligible
            # the fit has converged, and testing the step would only cost evaluations
            predicted = -(2.0 * (gk * dx).sum(axis=(1, 2)) + (dx * (jk @ dx)).sum(axis=(1, 2)))
            done = (predicted <= floor[k]) | (np.abs(dx).max(axis=(1, 2)) < step_tol)
            if done.any():
                trying[k[done]] = False
                k, dx = k[~done], dx[~done]
                if not k.size:
                    continue
            c_new = loss_rows(problem.propose(idx[k], dx[..., 0]), loss)[1]
            ok = np.isfinite(c_new) & (c_new <= cost_i[k])
            good = k[ok]
            if good.size:
                problem.accept(idx[good])
                cost_new[good] = c_new[ok]
                lam[idx[good]] = np.maximum(lam[idx[good]] * 0.3, 1e-10)
                accepted[good] = True
                trying[good] = False
            if not ok.all():
                lam[idx[k[~ok]]] *= 10
        # a problem goes on only where a step was accepted (a converged one took none)
        active[idx[~accepted]] = False
        moved = idx[accepted]
        if moved.size:
            r[moved], J[moved] = problem.evaluate(moved)  # where the accepted steps went
            small = cost[moved] - cost_new[accepted] <= floor[accepted]
            active[moved[small]] = False
            cost[moved] = cost_new[accepted]
    return BatchResult(r, J, iterations)


class _OneProblem:
    """One problem with any state type, as a batch of one (``levenberg_marquardt``)."""

    def __init__(self, evaluate, residual, plus, state0):
        self._evaluate, self._residual, self._plus = evaluate, residual, plus
        self.state, self._candidate = state0, None

    def evaluate(self, idx):
        r, J = self._evaluate(self.state)
        return r[None], J[None]

    def propose(self, idx, dx):
        self._candidate = self._plus(self.state, dx[0])
        return self._residual(self._candidate)[None]

    def accept(self, idx):
        self.state = self._candidate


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
    """Minimise the robust cost of r(state) (``loss``; plain squares when None): one
    problem through :func:`levenberg_marquardt_batch`.

    Args:
        evaluate: state -> (r (M,), J (M, P)).
        residual: state -> r (M,), the cheap call used to test a step.
        plus: (state, dx (P,)) -> new state (a retraction: rotations on the manifold).
        state0: the start.
        loss: a Huber threshold in residual units, a CauchyLoss, or None.
        rel_tol: stop when the relative cost decrease falls below this.
        step_tol: stop when max |dx| falls below this.
    """
    one = _OneProblem(evaluate, residual, plus, state0)
    r, J, iterations = levenberg_marquardt_batch(one, 1, loss, max_iter, rel_tol, step_tol)
    w, cost = loss_rows(r, loss)
    return LeastSquaresResult(
        state=one.state,
        cost=float(cost[0]),
        residuals=r[0],
        jtj=(J[0] * w[0][:, None]).T @ J[0],
        iterations=int(iterations[0]),
    )


def minimise_damped(
    x0: np.ndarray,
    system: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    cost: Callable[[np.ndarray], float],
    iterations: int,
    min_decrease: float = 1e-3,
    cost0: float | None = None,
    linear_solve: Callable[[np.ndarray, np.ndarray], np.ndarray] = np.linalg.solve,
) -> tuple[np.ndarray, float, np.ndarray]:
    """Levenberg-Marquardt on a scalar cost given its Gauss-Newton model: ``system(x)``
    returns (H (P, P), gradient (P,)), ``cost(x)`` the cost; the same damping schedule
    as ``levenberg_marquardt_batch`` (Marquardt's diagonal scaling).  Stops after
    ``iterations``, when no damped step lowers the cost, or when one lowers it by less
    than ``min_decrease``.  ``linear_solve(A, b)`` solves the damped system (one that
    knows H's sparsity; it raises ``LinAlgError`` where A is singular).  Returns (x,
    cost, H at x)."""
    x = np.asarray(x0, float).copy()
    c_now = cost(x) if cost0 is None else cost0
    H, g = system(x)
    lam = 1e-3
    for _ in range(iterations):
        D = np.maximum(np.diag(H), 1e-9)
        while lam < 1e8:
            damped = H.copy()
            damped.flat[:: len(D) + 1] += lam * D
            try:
                dx = -linear_solve(damped, g)
            except np.linalg.LinAlgError:
                lam *= 10
                continue
            x_new = x + dx
            c_new = cost(x_new)
            if c_new < c_now:
                break
            lam *= 5
        else:
            break
        x, lam = x_new, max(lam / 5, 1e-7)
        done = c_now - c_new < min_decrease
        c_now = c_new
        H, g = system(x)
        if done:
            break
    return x, c_now, H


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
