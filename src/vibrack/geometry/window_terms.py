"""The sequence estimator's cost terms, batched over the frames of its window.

State: shared s = (log f, cx, cy, omega (3), d) of one camera, and per frame
x_i = (theta_i, a_i, b_i).  The mount -> camera rotation is R_b = R_b0 exp([omega]x);
with o_i = (d, a_i, b_i) the rack origin in the mount frame (d: the arm-plane offset),
a keypoint's camera-frame position is X = R_b Y with

    Y = Rz(theta_i) P + o_i   (cuboid points P, rack frame, RACK_GEOMETRY.md)
    Y = M + o_i               (mount points M, mount frame)

and its pixel u = f X_xy / X_z + c.  Residuals are whitened, sqrt(conf) (u - obs) /
sigma_j (each keypoint's noise scale, a scalar or (10,)), and each point's 2-D
residual e goes through a Cauchy kernel rho(e) = k^2 log(1 + |e|^2 / k^2) (Hartley & Zisserman, 2nd ed., sec. A6.8): its IRLS weight
1 / (1 + |e|^2 / k^2) is the outlier model.  ``normal_equations`` returns the
Gauss-Newton information of this term alone (a frame's, as it is marginalised); the
window's solve evaluates it with the priors in one compiled call
(``window_kernel.window_posterior``).  The arithmetic, point by point, is compiled
(``window_kernel.window_kernel``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vibrack.geometry.least_squares import rodrigues
from vibrack.geometry.window_kernel import window_kernel
from vibrack.rack import RackDimensions

N_SHARED = 7
N_LOCAL = 3
MIN_DEPTH_M = 1e-3
#: the cost of a seen point behind the camera (whitened squared residual units)
BEHIND_COST = 1e6


@dataclass
class WindowData:
    """The window's observations, stacked: xy (N, 10, 2) pixels, conf (N, 10) (0 for a
    point not seen), the model points: mount (2, 3) mount frame, cuboid (8, 3), and each
    frame's weight (N,) in the data term (its share of a repeated view's evidence)."""

    xy: np.ndarray
    conf: np.ndarray
    mount: np.ndarray
    cuboid: np.ndarray
    frame_weight: np.ndarray | None = None

    def weights(self) -> np.ndarray:
        return np.ones(len(self.xy)) if self.frame_weight is None else self.frame_weight

    @classmethod
    def model_points(cls, dims: RackDimensions) -> tuple[np.ndarray, np.ndarray]:
        s, h = dims.ref_separation_m / 2, dims.ref_height_m
        return np.array([[-s, 0.0, h], [s, 0.0, h]]), dims.cuboid_points_rack()


def mount_rotation(R_b0: np.ndarray, s: np.ndarray) -> np.ndarray:
    """R_b = R_b0 exp([omega]x), (3, 3)."""
    return R_b0 @ rodrigues(s[3:6])


def keypoint_sigmas(sigma_px) -> np.ndarray:
    """Each keypoint's noise scale (10,) px, contiguous, from a scalar or a (10,)."""
    return np.ascontiguousarray(np.broadcast_to(np.asarray(sigma_px, float), (10,)))


@dataclass
class NormalEquations:
    """Gauss-Newton blocks of the reprojection term: H_ss (7, 7), H_sl (N, 7, 3),
    H_ll (N, 3, 3), gradients g_s (7,), g_l (N, 3); cost; the IRLS weights (N, 10) and
    raw pixel residuals (N, 10, 2), 0 where a point is not seen."""

    H_ss: np.ndarray
    H_sl: np.ndarray
    H_ll: np.ndarray
    g_s: np.ndarray
    g_l: np.ndarray
    cost: float
    weights: np.ndarray
    residual_vec_px: np.ndarray

    @property
    def residual_px(self) -> np.ndarray:
        """(N, 10) residual norms, pixels."""
        return np.linalg.norm(self.residual_vec_px, axis=-1)


def normal_equations(data: WindowData, R_b0, s, x, sigma_px, k: float) -> NormalEquations:
    """The window's reprojection term linearised at (s, x) (module docstring), with its
    cost; sigma_px a scalar or each keypoint's (10,)."""
    s = np.asarray(s, float)
    out = window_kernel(
        np.ascontiguousarray(data.xy, dtype=float), np.ascontiguousarray(data.conf, dtype=float),
        np.ascontiguousarray(data.mount, dtype=float), np.ascontiguousarray(data.cuboid, dtype=float),
        np.ascontiguousarray(data.weights(), dtype=float), mount_rotation(R_b0, s),
        s[3:6].copy(), float(np.exp(s[0])), s[1:3].copy(), float(s[6]),
        np.ascontiguousarray(x, dtype=float), keypoint_sigmas(sigma_px), float(k * k), BEHIND_COST,
        MIN_DEPTH_M,
    )  # fmt: skip
    return NormalEquations(*out)
