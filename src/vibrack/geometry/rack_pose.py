"""The single-frame reprojection fit of the rack model to its 10 keypoints (analytic
Jacobians): one frame, unknown camera, the **free** model: rack rotation R (3),
translation t (3), log focal length (1) and rack angle theta (1); principal point
fixed (the image centre, or a fused value).  8 parameters against up to 20 residuals.
(A camera's sequence, its mount rotation shared by the frames, is fitted by
``geometry.estimator``.)

Residuals are sqrt(confidence) * (projected - observed) pixels of the visible
keypoints, so the fit is the maximum-likelihood pose under isotropic pixel noise with
known rack dimensions (Hartley & Zisserman sec. 7.2, PnP by reprojection error).
Convention: R maps rack-frame vectors to the camera frame, X_cam = R X_rack + t; the
mount points are X = R Rz(-theta) X_mount + t (RACK_GEOMETRY.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vibrack.geometry.least_squares import (
    LeastSquaresResult,
    Loss,
    levenberg_marquardt,
    rodrigues,
    skew,
)
from vibrack.rack import RackDimensions

#: residual assigned to a point that projects behind the camera (pixels)
_BEHIND_CAMERA_PX = 1e4
_MIN_DEPTH_M = 1e-6


@dataclass(frozen=True)
class RackPoseFit:
    """Result of a rack pose fit.

    Attributes:
        R: (3, 3) rack -> camera rotation.
        t: (3,) rack origin in the camera frame, metres.
        focal_px: focal length used or fitted.
        rack_angle_deg: theta (not wrapped).
        rms_px: RMS reprojection error of the visible keypoints.
        angle_std_deg: 1-sigma of theta at 1 px keypoint noise (from J^T J).
        focal_std_px: 1-sigma of f at 1 px noise (free model only, else 0).
        lsq: the underlying solver result.
        outliers: 0-based keypoints left out of the fit as ones no rigid rack explains
            (``vibrack.geometry.outliers``); empty for an ordinary fit.
    """

    R: np.ndarray
    t: np.ndarray
    focal_px: float
    rack_angle_deg: float
    rms_px: float
    angle_std_deg: float
    focal_std_px: float
    lsq: LeastSquaresResult
    outliers: tuple[int, ...] = ()


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _drz(a: float) -> np.ndarray:
    """d Rz(a) / da."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[-s, -c, 0.0], [c, -s, 0.0], [0.0, 0.0, 0.0]])


def rot_z_batch(angle_rad: np.ndarray) -> np.ndarray:
    """Rz for a batch of angles (B,) -> (B, 3, 3)."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    out = np.zeros((len(angle_rad), 3, 3))
    out[:, 0, 0], out[:, 0, 1], out[:, 1, 0], out[:, 1, 1] = c, -s, s, c
    out[:, 2, 2] = 1.0
    return out


class RackProjector:
    """The visible keypoints of one observation and the rack model that explains them.

    Args:
        dims: rack dimensions.
        xy: (10, 2) observed keypoints, pixels.
        weights: (10,) confidences; points with 0 are left out.
        principal_point: (cx, cy) pixels.
    """

    def __init__(self, dims: RackDimensions, xy, weights, principal_point):
        self.visible = np.asarray(weights) > 0
        self.sqrt_w = np.sqrt(np.asarray(weights, float)[self.visible])
        self.obs = np.asarray(xy, float)[self.visible]
        self.c = np.asarray(principal_point, float)
        s, h = dims.ref_separation_m / 2, dims.ref_height_m
        self.mount = np.array([[-s, 0.0, h], [s, 0.0, h]])[self.visible[:2]]  # mount frame
        self.cuboid = dims.cuboid_points_rack()[self.visible[2:]]  # rack frame
        self.n_ref = len(self.mount)

    @property
    def n_visible(self) -> int:
        return int(self.visible.sum())

    def residuals(self, R, t, f, mount_R, principal_point=None) -> np.ndarray:
        """Batched residuals (for scans and finite differences).

        Args:
            R: (B, 3, 3) rack -> camera; t: (B, 3); f: (B,) pixels;
            mount_R: (B, 3, 3) mount -> camera rotation (R @ Rz(-theta));
            principal_point: (B, 2) pixels, default the projector's fixed one.
        Returns:
            (B, 2 * n_visible) weighted pixel residuals.
        """
        Xc_ref = np.einsum("bij,nj->bni", mount_R, self.mount) + t[:, None, :]
        Xc_cub = np.einsum("bij,nj->bni", R, self.cuboid) + t[:, None, :]
        Xc = np.concatenate([Xc_ref, Xc_cub], axis=1)
        z = Xc[..., 2]
        front = z > _MIN_DEPTH_M
        c = self.c if principal_point is None else principal_point[:, None, :]
        uv = f[:, None, None] * Xc[..., :2] / np.where(front, z, 1.0)[..., None] + c
        r = (uv - self.obs[None]) * self.sqrt_w[None, :, None]
        r = np.where(front[..., None], r, _BEHIND_CAMERA_PX)
        return r.reshape(len(R), -1)

    def project(self, X: np.ndarray, f: float, jacobian: bool = True):
        """Weighted residuals (2n,) of camera-frame points X (n, 3) (ref first, then
        cuboid, as visible), and d r / d X as (n, 2, 3), and uv - c (n, 2)."""
        z = X[:, 2]
        front = z > _MIN_DEPTH_M
        # the usual case, every point in front, skips the masking (this is the
        # solver's innermost call: ~20 000 a minute of video)
        everywhere = bool(front.all())
        zs = z if everywhere else np.where(front, z, 1.0)
        rel = f * X[:, :2] / zs[:, None]
        r = (rel + self.c - self.obs) * self.sqrt_w[:, None]
        if not everywhere:
            r = np.where(front[:, None], r, _BEHIND_CAMERA_PX)
        r = r.reshape(-1)
        if not jacobian:
            return r, None, rel
        dr = np.zeros((len(X), 2, 3))
        k = (self.sqrt_w * f / zs)[:, None]
        dr[:, 0, 0] = k[:, 0]
        dr[:, 1, 1] = k[:, 0]
        dr[:, :, 2] = -k * X[:, :2] / zs[:, None]
        if not everywhere:
            dr[~front] = 0.0
        return r, dr, rel


def fit_free(
    proj: RackProjector,
    R0: np.ndarray,
    t0: np.ndarray,
    f0: float,
    theta0_deg: float,
    loss: Loss = 3.0,
) -> RackPoseFit:
    """Fit R, t, f and theta from an initial guess (see module docstring)."""
    nr = proj.n_ref
    sw = proj.sqrt_w

    def points(state):
        R, t, _, th = state
        Pm = proj.mount @ _rz(-th).T
        return Pm, np.vstack([Pm, proj.cuboid]) @ R.T + t

    def residual(state):
        return proj.project(points(state)[1], np.exp(state[2]), jacobian=False)[0]

    def evaluate(state):
        R, _, logf, th = state
        Pm, X = points(state)
        r, dr, rel = proj.project(X, np.exp(logf))
        P = np.vstack([Pm, proj.cuboid])
        dX = np.zeros((len(X), 3, 8))
        dX[:, :, 0:3] = -R[None] @ skew(P)  # right perturbation R exp([dw]x)
        dX[:, :, 3:6] = np.eye(3)
        dX[:nr, :, 7] = (R @ (-_drz(-th)) @ proj.mount.T).T
        J = np.einsum("nij,njk->nik", dr, dX)
        J[:, :, 6] = rel * sw[:, None]  # d(f X/Z)/d log f
        return r, J.reshape(-1, 8)

    def plus(state, dx):
        R, t, logf, th = state
        return (R @ rodrigues(dx[:3]), t + dx[3:6], logf + dx[6], th + dx[7])

    state0 = (
        np.asarray(R0, float),
        np.asarray(t0, float),
        float(np.log(f0)),
        np.deg2rad(theta0_deg),
    )
    lsq = levenberg_marquardt(evaluate, residual, plus, state0, max_iter=15, loss=loss)
    R, t, logf, th = lsq.state
    cov = _covariance(lsq.jtj)
    f = float(np.exp(logf))
    return RackPoseFit(
        R=R,
        t=t.copy(),
        focal_px=f,
        rack_angle_deg=float(np.rad2deg(th)),
        rms_px=_rms(lsq, proj),
        angle_std_deg=float(np.rad2deg(np.sqrt(max(cov[7, 7], 0.0)))),
        focal_std_px=float(f * np.sqrt(max(cov[6, 6], 0.0))),
        lsq=lsq,
    )


def _covariance(jtj: np.ndarray) -> np.ndarray:
    try:
        return np.linalg.inv(jtj)
    except np.linalg.LinAlgError:
        return np.full(jtj.shape, np.inf)


def _rms(lsq: LeastSquaresResult, proj: RackProjector) -> float:
    n = max(proj.n_visible, 1)
    return float(np.sqrt(np.sum(lsq.residuals**2) / n))
