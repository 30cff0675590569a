"""Reprojection fits of the rack model to its 10 keypoints.

Two models share one projection:

* **free** (one frame, unknown camera): rack rotation R (3), translation t (3),
  log focal length (1) and rack angle theta (1); principal point fixed (the image
  centre, or a fused value).  8 parameters against up to 20 residuals.
* **level** (a camera whose up direction ``u`` and mount axis ``m`` are known in its
  own frame, e.g. fused over a sequence): rack heading psi about ``u`` measured from
  ``m`` (which *is* theta) and t.  4 parameters.

Residuals are sqrt(confidence) * (projected - observed) pixels of the visible
keypoints, so the fit is the maximum-likelihood pose under isotropic pixel noise with
known rack dimensions (Hartley & Zisserman sec. 7.2, PnP by reprojection error).
Convention: R maps rack-frame vectors to the camera frame, X_cam = R X_rack + t.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vibrack.geometry.least_squares import LeastSquaresResult, levenberg_marquardt, rodrigues_batch
from vibrack.rack import RackDimensions

#: residual assigned to a point that projects behind the camera (pixels)
_BEHIND_CAMERA_PX = 1e4


@dataclass(frozen=True)
class RackPoseFit:
    """Result of a rack pose fit.

    Attributes:
        R: (3, 3) rack -> camera rotation.
        t: (3,) rack origin in the camera frame, metres.
        focal_px: focal length used or fitted.
        rack_angle_deg: theta, wrapped into (-90, 90].
        rms_px: RMS reprojection error of the visible keypoints.
        angle_std_deg: 1-sigma of theta at 1 px keypoint noise (from J^T J).
        focal_std_px: 1-sigma of f at 1 px noise (free model only, else 0).
        lsq: the underlying solver result.
    """

    R: np.ndarray
    t: np.ndarray
    focal_px: float
    rack_angle_deg: float
    rms_px: float
    angle_std_deg: float
    focal_std_px: float
    lsq: LeastSquaresResult


class RackProjector:
    """Projects the rack model for batches of parameters.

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
        cub = dims.cuboid_points_rack()
        s, h = dims.ref_separation_m / 2, dims.ref_height_m
        self.mount_pts = np.array([[-s, 0.0, h], [s, 0.0, h]])  # in the mount frame
        self.cuboid = cub
        self.vis_ref = self.visible[:2]
        self.vis_cub = self.visible[2:]

    @property
    def n_visible(self) -> int:
        return int(self.visible.sum())

    def residuals(self, R, t, f, mount_R, principal_point=None):
        """Batched residuals.

        Args:
            R: (B, 3, 3) rack -> camera; t: (B, 3); f: (B,) pixels;
            mount_R: (B, 3, 3) mount -> camera rotation (R @ Rz(-theta));
            principal_point: (B, 2) pixels, default the projector's fixed one.
        Returns:
            (B, 2 * n_visible) weighted pixel residuals.
        """
        Xc_cub = np.einsum("bij,nj->bni", R, self.cuboid[self.vis_cub]) + t[:, None, :]
        Xc_ref = np.einsum("bij,nj->bni", mount_R, self.mount_pts[self.vis_ref]) + t[:, None, :]
        Xc = np.concatenate([Xc_ref, Xc_cub], axis=1)
        z = Xc[..., 2]
        safe_z = np.where(z > 1e-6, z, 1.0)
        c = self.c if principal_point is None else principal_point[:, None, :]
        uv = f[:, None, None] * Xc[..., :2] / safe_z[..., None] + c
        r = (uv - self.obs[None]) * self.sqrt_w[None, :, None]
        r = np.where((z > 1e-6)[..., None], r, _BEHIND_CAMERA_PX)
        return r.reshape(len(R), -1)


def _rot_z_batch(angle_rad: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    out = np.zeros((len(angle_rad), 3, 3))
    out[:, 0, 0], out[:, 0, 1], out[:, 1, 0], out[:, 1, 1] = c, -s, s, c
    out[:, 2, 2] = 1.0
    return out


def fit_free(
    proj: RackProjector,
    R0: np.ndarray,
    t0: np.ndarray,
    f0: float,
    theta0_deg: float,
    huber_px: float | None = 3.0,
) -> RackPoseFit:
    """Fit R, t, f and theta from an initial guess (see module docstring)."""

    def fun(p: np.ndarray) -> np.ndarray:
        R = R0[None] @ rodrigues_batch(p[:, :3])
        mount_R = R @ _rot_z_batch(-p[:, 7])
        return proj.residuals(R, p[:, 3:6], np.exp(p[:, 6]), mount_R)

    depth = max(float(t0[2]), 1e-3)
    x0 = np.concatenate([np.zeros(3), t0, [np.log(f0), np.deg2rad(theta0_deg)]])
    steps = np.array([1e-6] * 3 + [1e-6 * depth] * 3 + [1e-6, 1e-6])
    lsq = levenberg_marquardt(fun, x0, steps, huber=huber_px)
    R = R0 @ rodrigues_batch(lsq.x[None, :3])[0]
    f = float(np.exp(lsq.x[6]))
    cov = _covariance(lsq.jtj)
    theta_std = np.rad2deg(np.sqrt(max(cov[7, 7], 0.0)))
    f_std = f * np.sqrt(max(cov[6, 6], 0.0))
    return RackPoseFit(
        R=R,
        t=lsq.x[3:6].copy(),
        focal_px=f,
        rack_angle_deg=float(np.rad2deg(lsq.x[7])),
        rms_px=_rms(lsq, proj),
        angle_std_deg=float(theta_std),
        focal_std_px=float(f_std),
        lsq=lsq,
    )


def fit_level(
    proj: RackProjector,
    mount_R: np.ndarray,
    t0: np.ndarray,
    f: float,
    theta0_deg: float,
    arm_plane_offset_m: float | None = None,
    huber_px: float | None = 3.0,
) -> RackPoseFit:
    """Fit theta and t with a known mount rotation (camera frame).

    Args:
        mount_R: (3, 3) mount -> camera rotation, columns (m, u x m, u).
        t0: (3,) initial rack origin, camera frame, metres.
        f: focal length, pixels.
        theta0_deg: initial theta.
        arm_plane_offset_m: if given, the rack origin is held in the arm plane
            m . t = offset (the mount moves only in that plane), leaving 3 parameters.
    """
    basis = np.asarray(mount_R, float)
    m = basis[:, 0]
    if arm_plane_offset_m is None:
        x0 = np.concatenate([[np.deg2rad(theta0_deg)], t0])

        def origin(p: np.ndarray) -> np.ndarray:
            return p[:, 1:4]
    else:
        x0 = np.array([np.deg2rad(theta0_deg), t0 @ basis[:, 1], t0 @ basis[:, 2]])

        def origin(p: np.ndarray) -> np.ndarray:
            return arm_plane_offset_m * m + p[:, 1:2] * basis[:, 1] + p[:, 2:3] * basis[:, 2]

    def fun(p: np.ndarray) -> np.ndarray:
        R = basis[None] @ _rot_z_batch(p[:, 0])
        return proj.residuals(R, origin(p), np.full(len(p), f), np.broadcast_to(basis, R.shape))

    depth = max(float(t0[2]), 1e-3)
    steps = np.array([1e-6] + [1e-6 * depth] * (len(x0) - 1))
    lsq = levenberg_marquardt(fun, x0, steps, huber=huber_px)
    R = basis @ _rot_z_batch(lsq.x[:1])[0]
    cov = _covariance(lsq.jtj)
    return RackPoseFit(
        R=R,
        t=origin(lsq.x[None])[0].copy(),
        focal_px=f,
        rack_angle_deg=float(np.rad2deg(lsq.x[0])),
        rms_px=_rms(lsq, proj),
        angle_std_deg=float(np.rad2deg(np.sqrt(max(cov[0, 0], 0.0)))),
        focal_std_px=0.0,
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
