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
Gauss-Newton information of the window; the estimator adds its priors.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vibrack.geometry.least_squares import rodrigues_batch
from vibrack.rack import RackDimensions

N_SHARED = 7
N_LOCAL = 3
_MIN_DEPTH_M = 1e-3
#: the cost of a seen point behind the camera (whitened squared residual units)
BEHIND_COST = 1e6


def right_jacobian_so3(w: np.ndarray) -> np.ndarray:
    """J_r(w) (3, 3): exp([w + dw]x) = exp([w]x) exp([J_r dw]x) to first order."""
    th = float(np.linalg.norm(w))
    W = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    if th < 1e-8:
        return np.eye(3) - 0.5 * W
    return np.eye(3) - (1 - np.cos(th)) / th**2 * W + (th - np.sin(th)) / th**3 * (W @ W)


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
    return R_b0 @ rodrigues_batch(s[None, 3:6])[0]


def _points(data: WindowData, s: np.ndarray, x: np.ndarray):
    """(Y (N, 10, 3) mount frame, rotated cuboid Rz P (N, 8, 3), dRz/dtheta P)."""
    c, sn = np.cos(x[:, 0]), np.sin(x[:, 0])
    P = data.cuboid
    rot = np.stack([c[:, None] * P[:, 0] - sn[:, None] * P[:, 1],
                    sn[:, None] * P[:, 0] + c[:, None] * P[:, 1],
                    np.broadcast_to(P[:, 2], (len(x), len(P)))], axis=-1)  # fmt: skip
    drot = np.stack([-sn[:, None] * P[:, 0] - c[:, None] * P[:, 1],
                     c[:, None] * P[:, 0] - sn[:, None] * P[:, 1],
                     np.zeros((len(x), len(P)))], axis=-1)  # fmt: skip
    o = np.column_stack([np.full(len(x), s[6]), x[:, 1], x[:, 2]])[:, None, :]
    Y = np.concatenate([np.broadcast_to(data.mount, (len(x), 2, 3)), rot], axis=1) + o
    return Y, drot


def residuals(data: WindowData, R_b0, s, x, sigma_px: float):
    """Whitened residuals e (N, 10, 2) and which points lie in front of the camera
    (N, 10) bool."""
    Y, _ = _points(data, s, x)
    X = Y @ mount_rotation(R_b0, s).T
    z = np.maximum(X[..., 2], _MIN_DEPTH_M)
    u = np.exp(s[0]) * X[..., :2] / z[..., None] + s[1:3]
    e = (u - data.xy) * (np.sqrt(data.conf) / sigma_px)[..., None]
    return e, X[..., 2] > _MIN_DEPTH_M


def cauchy(e2: np.ndarray, k: float) -> tuple[np.ndarray, np.ndarray]:
    """(rho, IRLS weight) of squared whitened residual norms e2 under a Cauchy kernel
    of scale k: rho = k^2 log(1 + e2 / k^2) (~ e2 for small e2)."""
    k2 = k * k
    return k2 * np.log1p(e2 / k2), 1.0 / (1.0 + e2 / k2)


def reprojection_cost(data, R_b0, s, x, sigma_px: float, k: float) -> float:
    """0.5 * sum of rho over the window's seen points (BEHIND_COST for each seen point
    behind the camera: never a good fit)."""
    e, front = residuals(data, R_b0, s, x, sigma_px)
    rho, _ = cauchy(np.sum(e * e, axis=-1), k)
    seen = data.conf > 0
    per_frame = np.sum(rho * (seen & front), axis=1) + BEHIND_COST * np.sum(seen & ~front, axis=1)
    return 0.5 * float(per_frame @ data.weights())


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


def normal_equations(data: WindowData, R_b0, s, x, sigma_px: float, k: float) -> NormalEquations:
    """The window's reprojection term linearised at (s, x) (module docstring)."""
    Y, drot = _points(data, s, x)
    Rb = mount_rotation(R_b0, s)
    X = Y @ Rb.T
    front = X[..., 2] > _MIN_DEPTH_M
    z = np.maximum(X[..., 2], _MIN_DEPTH_M)
    f = np.exp(s[0])
    rel = f * X[..., :2] / z[..., None]
    sw = np.sqrt(data.conf) * front / sigma_px  # (N, 10)
    r_px = rel + s[1:3] - data.xy
    e = r_px * sw[..., None]
    rho, w = cauchy(np.sum(e * e, axis=-1), k)
    seen = (data.conf > 0) & front
    w = w * seen
    # d u / d X (N, 10, 2, 3), then d u / d Y = A R_b
    A = np.zeros(X.shape[:2] + (2, 3))
    A[..., 0, 0] = A[..., 1, 1] = f / z
    A[..., :, 2] = -rel / z[..., None]
    AR = A @ Rb
    N, n = X.shape[:2]
    Js = np.zeros((N, n, 2, N_SHARED))
    Js[..., 0] = rel
    Js[..., 0, 1] = 1.0
    Js[..., 1, 2] = 1.0
    Yx = np.zeros((N, n, 3, 3))  # -[Y]x
    Yx[..., 0, 1], Yx[..., 0, 2] = Y[..., 2], -Y[..., 1]
    Yx[..., 1, 0], Yx[..., 1, 2] = -Y[..., 2], Y[..., 0]
    Yx[..., 2, 0], Yx[..., 2, 1] = Y[..., 1], -Y[..., 0]
    Js[..., 3:6] = AR @ Yx @ right_jacobian_so3(s[3:6])
    Js[..., 6] = AR[..., 0]
    Jl = np.zeros((N, n, 2, N_LOCAL))
    Jl[:, 2:, :, 0] = np.einsum("bnij,bnj->bni", AR[:, 2:], drot)
    Jl[..., 1:] = AR[..., 1:]
    # per point: conf * kernel weight * frame weight / sigma^2
    scale = (sw * sw * w * data.weights()[:, None])[..., None]
    Js2, Jl2 = Js * scale[..., None], Jl * scale[..., None]
    H_ss = np.einsum("bnik,bnil->kl", Js2, Js)
    H_sl = np.einsum("bnik,bnil->bkl", Js2, Jl)
    H_ll = np.einsum("bnik,bnil->bkl", Jl2, Jl)
    g_s = np.einsum("bnik,bni->k", Js2, r_px)
    g_l = np.einsum("bnik,bni->bk", Jl2, r_px)
    per_frame = np.sum(rho * seen, axis=1) + BEHIND_COST * np.sum((data.conf > 0) & ~front, axis=1)
    cost = 0.5 * float(per_frame @ data.weights())
    return NormalEquations(H_ss, H_sl, H_ll, g_s, g_l, cost, w, r_px * seen[..., None])
