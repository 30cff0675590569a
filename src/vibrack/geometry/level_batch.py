"""Many level fits at once: :func:`~vibrack.geometry.rack_pose.fit_level` (theta and
the rack origin's two arm-plane coordinates, at a known camera) for a batch of frames,
each with its own camera, mount rotation, arm-plane offset and start, in one set of
array operations.

A sequence's camera is re-solved by re-fitting every buffered frame at each candidate
state (``restart.RestartCandidates``) and at each relinearisation
(``SequenceSolver._relinearise``): up to a hundred independent 3-parameter fits in a
row, where one fit's Python overhead (~0.5 ms) is most of its cost.  Here the problems
run through ``least_squares.levenberg_marquardt_batch``, the solver every fit uses, each
on its own schedule, with the Cauchy loss ``sequence.FIT_LOSS``; the results agree with
one fit at a time to rounding
(tests/geometry/test_level_batch.py).

Shapes: B problems; every problem carries all 10 keypoints (mount points 1-2, then the
eight cuboid points), a keypoint not seen weighing 0, so its residuals and Jacobian
rows are zeros; residuals are (B, 20), point by point, x then y, in pixels weighted by
sqrt(confidence).  Angles in radians inside, degrees at the interface.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from vibrack.geometry.camera import Intrinsics
from vibrack.geometry.least_squares import (
    CauchyLoss,
    LeastSquaresResult,
    levenberg_marquardt_batch,
    loss_rows,
)
from vibrack.geometry.rack_pose import _BEHIND_CAMERA_PX, _MIN_DEPTH_M, RackPoseFit
from vibrack.keypoints import RackObservation
from vibrack.rack import RackDimensions


class LevelStart(NamedTuple):
    """One level fit to run: a frame, the camera it is fitted at, and where to start.

    ``mount_rotation`` (3, 3) mount -> camera rotation; ``arm_plane_offset_m`` the arm plane's
    m . t; ``t0`` (3,) a start of the rack origin (camera frame, metres), projected
    onto the arm plane as fit_level does; ``theta0_deg`` the start of theta."""

    obs: RackObservation
    camera: Intrinsics
    mount_rotation: np.ndarray
    arm_plane_offset_m: float
    theta0_deg: float
    t0: np.ndarray


class _Batch:
    """The fixed arrays of B level problems and their residuals / Jacobians."""

    def __init__(self, starts: list[LevelStart], dims: RackDimensions):
        B = len(starts)
        self.Rb = np.stack([np.asarray(s.mount_rotation, float) for s in starts])  # (B, 3, 3)
        self.f = np.array([s.camera.focal_px for s in starts])
        self.c = np.array([s.camera.principal_point for s in starts], float)  # (B, 2)
        conf = np.stack([np.asarray(s.obs.confidence, float) for s in starts])  # (B, 10)
        self.seen = conf > 0
        self.n_seen = self.seen.sum(axis=1)
        self.sqrt_w = np.sqrt(np.where(self.seen, conf, 0.0))
        xy = np.stack([np.asarray(s.obs.xy, float) for s in starts])
        self.obs = np.where(self.seen[..., None], xy, 0.0)  # unseen: any finite value
        half, h = dims.ref_separation_m / 2, dims.ref_height_m
        mount = np.array([[-half, 0.0, h], [half, 0.0, h]])
        P = dims.cuboid_points_rack()  # (8, 3), rack frame
        # Rb Rz(theta) P = cos(theta) U0 + sin(theta) U1 + W, each (B, 8, 3)
        Rb0, Rb1, Rb2 = (self.Rb[:, None, :, k] for k in range(3))
        self.U0 = P[None, :, 0:1] * Rb0 + P[None, :, 1:2] * Rb1
        self.U1 = P[None, :, 0:1] * Rb1 - P[None, :, 1:2] * Rb0
        self.W = P[None, :, 2:3] * Rb2
        self.base = np.array([s.arm_plane_offset_m for s in starts])[:, None] * self.Rb[:, :, 0]
        self.T = self.Rb[:, :, 1:3]  # (B, 3, 2): d t / d (a, b)
        self.Xm = np.einsum("nj,bij->bni", mount, self.Rb)  # the mount points do not turn
        self.x0 = np.empty((B, 3))
        self.x0[:, 0] = np.deg2rad([s.theta0_deg for s in starts])
        t0 = np.stack([np.asarray(s.t0, float) for s in starts])
        self.x0[:, 1:] = np.einsum("bi,bik->bk", t0, self.T)
        self.x = self.x0.copy()  # the states (theta rad, a m, b m), moved by the solver
        self._candidate = np.empty_like(self.x)

    # the least_squares.BatchProblem protocol
    def evaluate(self, idx: np.ndarray):
        return self.residuals(self.x[idx], idx)

    def propose(self, idx: np.ndarray, dx: np.ndarray) -> np.ndarray:
        self._candidate[idx] = self.x[idx] + dx
        return self.residuals(self._candidate[idx], idx, jacobian=False)[0]

    def accept(self, idx: np.ndarray) -> None:
        self.x[idx] = self._candidate[idx]

    def points(self, x: np.ndarray, idx: np.ndarray):
        """Camera-frame points (b, 10, 3) of problems ``idx`` at states x (b, 3), and
        d (cuboid points) / d theta (b, 8, 3)."""
        c, s = np.cos(x[:, 0])[:, None, None], np.sin(x[:, 0])[:, None, None]
        U0, U1 = self.U0[idx], self.U1[idx]
        t = self.base[idx] + self.Rb[idx, :, 1] * x[:, 1:2] + self.Rb[idx, :, 2] * x[:, 2:3]
        X = np.empty((len(idx), 10, 3))
        X[:, :2] = self.Xm[idx]
        X[:, 2:] = c * U0 + s * U1 + self.W[idx]
        X += t[:, None, :]
        return X, c * U1 - s * U0

    def residuals(self, x: np.ndarray, idx: np.ndarray, jacobian: bool = True):
        """Weighted residuals (b, 20) of problems ``idx`` at x (b, 3), and J (b, 20, 3)."""
        X, dXc = self.points(x, idx)
        z = X[..., 2]
        front = z > _MIN_DEPTH_M
        zs = np.where(front, z, 1.0)
        f, sw = self.f[idx], self.sqrt_w[idx]
        proj = X[..., :2] / zs[..., None]  # (b, 10, 2)
        r = (f[:, None, None] * proj + self.c[idx][:, None, :] - self.obs[idx]) * sw[..., None]
        # a seen point behind the camera gets a large residual, as in RackProjector
        r = np.where((front | ~self.seen[idx])[..., None], r, _BEHIND_CAMERA_PX)
        r = r.reshape(len(idx), -1)
        if not jacobian:
            return r, None
        # d r / d X = k [[1, 0, -x/z], [0, 1, -y/z]] (k = sqrt(w) f / z, 0 behind the
        # camera), times d X / d (theta, a, b): the mount points do not turn, a and b move
        # every point along the arm plane's axes
        k = np.where(front, sw * f[:, None] / zs, 0.0)[..., None]  # (b, 10, 1)
        J = np.empty((len(idx), 10, 2, 3))
        J[:, :2, :, 0] = 0.0
        J[:, 2:, :, 0] = k[:, 2:] * (dXc[..., :2] - proj[:, 2:] * dXc[..., 2:3])
        for p, axis in ((1, self.Rb[idx, :, 1]), (2, self.Rb[idx, :, 2])):
            J[..., p] = k * (axis[:, None, :2] - proj * axis[:, None, 2:3])
        return r, J.reshape(len(idx), -1, 3)


def fit_level_batch(
    starts: list[LevelStart], dims: RackDimensions, loss: CauchyLoss
) -> list[RackPoseFit]:
    """``fit_level(proj, mount_rotation, t0, f, theta0, arm_plane_offset_m, loss)`` for
    each of ``starts``, in order (see the module text)."""
    if not starts:
        return []
    P, x, r, J, iterations = _levenberg_marquardt(starts, dims, loss)
    return [_fit(P, i, x[i], r[i], J[i], int(iterations[i]), loss) for i in range(len(starts))]


def level_costs(starts: list[LevelStart], dims: RackDimensions, loss: CauchyLoss) -> np.ndarray:
    """(B,) the robust costs (px^2) of :func:`fit_level_batch`'s fits, without the
    fits (what a restart compares its candidates by)."""
    if not starts:
        return np.zeros(0)
    _, _, r, _, _ = _levenberg_marquardt(starts, dims, loss)
    return loss_rows(r, loss)[1]


def _levenberg_marquardt(starts: list[LevelStart], dims: RackDimensions, loss: CauchyLoss):
    """The batch's fits: (problems, states (B, 3), residuals (B, 20), J (B, 20, 3),
    iterations (B,)), through ``least_squares.levenberg_marquardt_batch``."""
    if not isinstance(loss, CauchyLoss):
        raise TypeError("fit_level_batch runs the Cauchy loss only (sequence.FIT_LOSS)")
    P = _Batch(starts, dims)
    # the solver's defaults, as fit_level's single fits use them
    r, J, iterations = levenberg_marquardt_batch(P, len(starts), loss)
    return P, P.x, r, J, iterations


def _fit(P: _Batch, i: int, x, r_full, J_full, iterations: int, loss) -> RackPoseFit:
    """Problem i's RackPoseFit as fit_level returns it (its residuals of seen points)."""
    rows = np.repeat(P.seen[i], 2)
    r, J = r_full[rows], J_full[rows]
    w, cost = loss_rows(r[None], loss)
    jtj = (J * w[0][:, None]).T @ J
    lsq = LeastSquaresResult(state=x.copy(), cost=float(cost[0]), residuals=r, jtj=jtj,
                             iterations=iterations)  # fmt: skip
    try:
        var_theta = np.linalg.inv(jtj)[0, 0]
    except np.linalg.LinAlgError:
        var_theta = np.inf
    c, s = np.cos(x[0]), np.sin(x[0])
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return RackPoseFit(
        R=P.Rb[i] @ Rz,
        t=P.base[i] + P.T[i] @ x[1:],
        focal_px=float(P.f[i]),
        rack_angle_deg=float(np.rad2deg(x[0])),
        rms_px=float(np.sqrt(np.sum(r**2) / max(int(P.n_seen[i]), 1))),
        angle_std_deg=float(np.rad2deg(np.sqrt(max(var_theta, 0.0)))),
        focal_std_px=0.0,
        lsq=lsq,
    )
