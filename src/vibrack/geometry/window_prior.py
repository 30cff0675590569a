"""The sequence estimator's prior and motion terms, and its window solve.

``WindowPrior`` is term (3) of ``geometry.estimator``: a Gaussian on z = (s, x_first)
in information form, F = 1/2 (z - z0)' L (z - z0) + g'(z - z0).  Marginalising the
window's first frame forms the joint quadratic of (s, x_0, x_1) from the prior, frame
0's reprojection term and the motion term between frames 0 and 1, and takes the Schur
complement of x_0 (Triggs et al., "Bundle adjustment: a modern synthesis", 2000,
sec. 6.1); the camera's random walk is then added to the covariance of s.

``solve_window`` is Levenberg-Marquardt on all three terms (Madsen, Nielsen &
Tingleff, 2004, sec. 3.2), the Cauchy kernels by iterative re-weighting.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vibrack.geometry.least_squares import minimise_damped
from vibrack.geometry.motion_prior import MotionPrior
from vibrack.geometry.solver_config import SolverConfig
from vibrack.geometry.window_kernel import local_kernel, window_posterior
from vibrack.geometry.window_linear import (
    arrow_solve,
    first_frame_marginalised,
    theta_variances,
)
from vibrack.geometry.window_terms import (
    BEHIND_COST,
    MIN_DEPTH_M,
    N_LOCAL,
    N_SHARED,
    WindowData,
    keypoint_sigmas,
    mount_rotation,
    normal_equations,
)
from vibrack.keypoints import RackObservation

_NZ = N_SHARED + N_LOCAL
#: the local problem's stand-ins when a frame has no previous one (its motion term off)
_NO_STEP = np.zeros(N_LOCAL)
_NO_MOTION = MotionPrior(np.ones(N_LOCAL), np.ones(N_LOCAL), 0.0, np.zeros(N_LOCAL))


@dataclass(frozen=True)
class WindowPrior:
    """F(z) = 1/2 (z - z0)' L (z - z0) + g'(z - z0), z = (s (7), x_first (3))."""

    L: np.ndarray  # (10, 10)
    g: np.ndarray  # (10,)
    z0: np.ndarray  # (10,)

    @classmethod
    def gaussian(cls, mean_s: np.ndarray, sigma_s: np.ndarray) -> WindowPrior:
        """Independent Gaussians on s (nothing on x_first yet)."""
        L = np.zeros((_NZ, _NZ))
        L[:N_SHARED, :N_SHARED] = np.diag(1.0 / np.asarray(sigma_s, float) ** 2)
        return cls(L, np.zeros(_NZ), np.concatenate([mean_s, np.zeros(N_LOCAL)]))

    def cost(self, z: np.ndarray) -> float:
        d = z - self.z0
        return float(0.5 * d @ self.L @ d + self.g @ d)

    def marginalise_first(self, state, data: WindowData, sigma_px: float, config: SolverConfig,
                          k: int = 0):  # fmt: skip
        """The prior on (s, x_1) once frame 0 leaves the window (module docstring);
        ``data``'s frame k is the window's frame 0."""
        s, x0, x1 = state.s, state.frames[0].x, state.frames[1].x
        first = WindowData(data.xy[k : k + 1], data.conf[k : k + 1], data.mount, data.cuboid,
                           data.weights()[k : k + 1])  # fmt: skip
        ne = normal_equations(first, state.R_b0, s, x0[None], sigma_px, config.outlier_scale)
        n = N_SHARED + 2 * N_LOCAL  # (s, x0, x1)
        H, b = np.zeros((n, n)), np.zeros(n)
        S, A = slice(0, N_SHARED), slice(N_SHARED, _NZ)
        # the prior, re-expressed at the current point
        zc = np.concatenate([s, x0])
        H[:_NZ, :_NZ] += self.L
        b[:_NZ] += self.g + self.L @ (zc - self.z0)
        H[S, S] += ne.H_ss
        H[S, A] += ne.H_sl[0]
        H[A, S] += ne.H_sl[0].T
        H[A, A] += ne.H_ll[0]
        b[S] += ne.g_s
        b[A] += ne.g_l[0]
        first_step = window_motion(state.frames[:2], config)
        hm, gm = motion_terms(x0, x1, first_step)
        H[N_SHARED:, N_SHARED:] += hm
        b[N_SHARED:] += gm
        drift = np.asarray(config.camera_drift_sigma, float)
        q = np.array([drift[0], drift[1], drift[2], drift[3], drift[3], drift[3], drift[4]])
        q[1:3] *= state.width_px  # the principal point's drift is a fraction of the width
        L, mean = first_frame_marginalised(H, b, np.concatenate([s, x1]), q**2)
        return WindowPrior(L, np.zeros(_NZ), mean)


def _arm_reading(obs: RackObservation) -> np.ndarray:
    """A frame's arm reading (2,) m, NaN where it has none."""
    return np.full(2, np.nan) if obs.arm_m is None else obs.arm_m


def arm_step_m(earlier: RackObservation, later: RackObservation) -> np.ndarray | None:
    """The mount's measured step (2,) m between two frames' arm readings, NaN where one
    is missing; None when neither frame has one."""
    if earlier.arm_m is None and later.arm_m is None:
        return None
    return _arm_reading(later) - _arm_reading(earlier)


def window_motion(frames, config: SolverConfig) -> MotionPrior:
    """The motion prior of the N - 1 steps between a window's N frames (their dt and,
    where the frames carry them, the arm's measured steps)."""
    dts = np.array([fr.dt_s for fr in frames[1:]])
    arm = None
    if any(fr.obs.arm_m is not None for fr in frames):
        arm = np.diff([_arm_reading(fr.obs) for fr in frames], axis=0)
    return MotionPrior.of(dts, config, arm)


def motion_terms(x_prev: np.ndarray, x: np.ndarray, motion: MotionPrior):
    """(H (6, 6), gradient (6,)) over (x_prev, x) of the motion prior's step
    (``geometry.motion_prior``; ``motion`` of that one step), by IRLS."""
    d = (x - x_prev)[None]
    _, w, _ = motion.terms(d)
    grad = (w * motion.residual(d))[0]
    H = np.zeros((2 * N_LOCAL, 2 * N_LOCAL))
    k = np.arange(N_LOCAL)
    H[k, k] = H[k + N_LOCAL, k + N_LOCAL] = w[0]
    H[k, k + N_LOCAL] = H[k + N_LOCAL, k] = -w[0]
    return H, np.concatenate([-grad, grad])


@dataclass
class WindowSolution:
    """s (7,), x (N, 3), total cost, the data term's IRLS weights (N, 10), pixel
    residuals (N, 10, 2) and their norms (N, 10), each frame's posterior variance of
    theta (N,) rad^2, and the solve's information matrix (P = 7 + 3N)."""

    s: np.ndarray
    x: np.ndarray
    cost: float
    weights: np.ndarray
    residual_vec_px: np.ndarray
    theta_var: np.ndarray
    information: np.ndarray  # (P, P) the solve's Gauss-Newton H at (s, x)

    @property
    def residual_px(self) -> np.ndarray:
        return np.linalg.norm(self.residual_vec_px, axis=-1)


def solve_window(state, data: WindowData, sigma_px, config: SolverConfig, iterations=None,
                 pin_theta: tuple[float, float] | None = None, pin_frame: int = -1):  # fmt: skip
    """Levenberg-Marquardt on the window's posterior from the state's (s, x); the
    posterior variance of each frame's theta from the inverse information.
    ``pin_theta`` (theta rad, stiffness rad^-2) adds 1/2 k (theta_k - theta)^2 to the
    cost for window frame k = ``pin_frame`` (``theta_profile``'s conditional posterior;
    the solution's cost includes it)."""
    x0 = np.stack([fr.x for fr in state.frames])
    motion = window_motion(state.frames, config)
    n = len(x0)
    last: dict = {}
    pin_at, pin_k = pin_theta if pin_theta is not None else (0.0, 0.0)
    pin_index = N_SHARED + N_LOCAL * (pin_frame % n)

    def split(z):
        return z[:N_SHARED], z[N_SHARED:].reshape(n, N_LOCAL)

    motion_args = tuple(
        np.ascontiguousarray(np.broadcast_to(a, (max(n - 1, 0), N_LOCAL)), dtype=float)
        for a in (motion.hold, motion.move, motion.centre)
    )
    p = state.prior
    xy, conf, weights = (np.ascontiguousarray(a, dtype=float)
                         for a in (data.xy, data.conf, data.weights()))  # fmt: skip
    sigma = keypoint_sigmas(sigma_px)

    def cost(z):
        """The posterior's cost at z; its H and gradient are kept for ``system`` at the
        step taken."""
        s, x = split(z)
        out = window_posterior(
            xy, conf, data.mount, data.cuboid, weights, mount_rotation(state.R_b0, s), s,
            np.ascontiguousarray(x), sigma, float(config.outlier_scale**2), BEHIND_COST,
            MIN_DEPTH_M, *motion_args, float(motion.move_share), p.L, p.g, p.z0, pin_index,
            float(pin_at), float(pin_k),
        )  # fmt: skip
        last["z"], last["out"] = z, out
        return out[0]

    def system(z):
        if last.get("z") is not z:
            cost(z)
        return last["out"][1], last["out"][2]

    z0 = np.concatenate([state.s, x0.reshape(-1)])
    iterations = config.iterations if iterations is None else iterations
    z, c, H = minimise_damped(z0, system, cost, iterations, linear_solve=arrow_solve)
    s, x = split(z)
    if last["z"] is not z:  # the last trial step was not taken
        cost(z)
    try:
        var = theta_variances(H + _motion_fisher_correction(x, motion))
    except np.linalg.LinAlgError:
        var = np.full(n, np.inf)
    _, _, _, weights, residual_vec_px = last["out"]
    return WindowSolution(s.copy(), x.copy(), c, weights, residual_vec_px, var, H)


def theta_shift_under(solution: WindowSolution, frames, config: SolverConfig,
                      other: SolverConfig) -> np.ndarray:  # fmt: skip
    """(N,) rad: how far each frame's theta moves when the window's motion prior is
    ``other``'s instead of ``config``'s: one Gauss-Newton step of the other posterior
    from this one's optimum (the data term's H is shared; only the motion term's IRLS
    curvature and gradient change), its sensitivity to the motion model."""
    x = solution.x
    n = len(x)
    if n < 2:
        return np.zeros(n)
    d = np.diff(x, axis=0)
    here, there = window_motion(frames, config), window_motion(frames, other)
    dw = there.terms(d)[1] - here.terms(d)[1]
    g = np.zeros(len(solution.information))
    step = (dw * here.residual(d)).reshape(-1)
    g[N_SHARED + N_LOCAL :] += step
    g[N_SHARED:-N_LOCAL] -= step
    try:
        dz = -arrow_solve(solution.information + _step_blocks(dw, n), g)
    except np.linalg.LinAlgError:
        return np.full(n, np.inf)
    return dz[N_SHARED::N_LOCAL]


def _motion_fisher_correction(x: np.ndarray, motion: MotionPrior) -> np.ndarray:
    """(P, P) to add to the solve's H so that its inverse is the posterior covariance
    with the motion prior's Fisher information per step in place of the IRLS curvature
    that steers the solve (``geometry.motion_prior``; for the hold's Cauchy alone
    1/(2 gamma^2) in place of 2/(gamma^2 + d^2)).

    The IRLS curvature of the Cauchy step at d = 0 is its peak, four times the expected
    information: it made a held answer as sure as if the rack could not have moved, so
    the stated sigma_theta was too small when the rack began to turn (on generated
    sequences 36.5 % of answers beyond 1 sigma at 2 px, where 31.7 % is Gaussian;
    docs/experiments/sequence-estimator.md)."""
    n = len(x)
    if n < 2:
        return np.zeros((N_SHARED + N_LOCAL * n,) * 2)
    _, curv, fisher = motion.terms(np.diff(x, axis=0))
    return _step_blocks(fisher - curv, n)


def _step_blocks(per_step: np.ndarray, n: int) -> np.ndarray:
    """(P, P) of a curvature per step and component (n - 1, 3) on the steps between
    consecutive frames' x: + on both frames' diagonals, - between them."""
    P = N_SHARED + N_LOCAL * n
    out = np.zeros((P, P))
    delta = np.asarray(per_step, float).reshape(-1)
    a = N_SHARED + np.arange(N_LOCAL * (n - 1))  # (frame i, component k), frames 0..n-2
    b = a + N_LOCAL  # the same component of frame i + 1
    out[a, a] += delta  # each index once per line, so no np.add.at is needed
    out[b, b] += delta
    out[a, b] -= delta
    out[b, a] -= delta
    return out


@dataclass
class WindowFrame:
    """One frame of a window: its observation, x, the time since the frame before, and
    its weight in the data term."""

    obs: RackObservation
    x: np.ndarray  # (3,) theta rad, a, b metres
    dt_s: float  # since the window's previous frame
    weight: float = 1.0  # its share of its view's evidence (term (1))


@dataclass
class WindowState:
    """One camera hypothesis: R_b0 (3, 3), s (7,), the prior on (s, x_first), the image
    width (px) and the window's frames, oldest first."""

    R_b0: np.ndarray
    s: np.ndarray
    prior: WindowPrior
    width_px: int
    frames: list[WindowFrame] = field(default_factory=list)


class LocalProblem:
    """One frame's x = (theta, a, b) at a fixed camera (the state's s): its data term,
    and optionally the motion term from the previous frame's x (its conditional
    posterior given the rest of the window).  With the camera fixed, a cuboid point is
    X = cos(theta) A + sin(theta) B + C + R_b (d, a, b) for constants A, B, C, so the
    several starts of a new frame cost little."""

    def __init__(self, state, data: WindowData, sigma_px, config: SolverConfig):
        s = state.s
        Rb = mount_rotation(state.R_b0, s)
        self.f, self.c = float(np.exp(s[0])), s[1:3].copy()
        seen = data.conf[0] > 0
        P = np.zeros((10, 3))  # rack-frame cuboid points; the mount points do not turn
        P[2:] = data.cuboid
        P = P[seen]
        zeros = np.zeros(len(P))
        # X = cos(theta) A + sin(theta) B + C + R_b (0, a, b), all (n, 3), seen points only
        self.A = np.column_stack([P[:, 0], P[:, 1], zeros]) @ Rb.T
        self.B = np.column_stack([-P[:, 1], P[:, 0], zeros]) @ Rb.T
        C = np.zeros((10, 3))
        C[:2] = data.mount
        C[2:, 2] = data.cuboid[:, 2]
        self.C = (C[seen] + np.array([s[6], 0.0, 0.0])) @ Rb.T
        self.obs = np.ascontiguousarray(data.xy[0][seen], dtype=float)
        self.sw = np.sqrt(data.conf[0][seen]) / np.broadcast_to(sigma_px, seen.shape)[seen]
        self.k2 = config.outlier_scale**2
        self.config = config
        self._Da, self._Db = Rb[:, 1].copy(), Rb[:, 2].copy()

    def _points(self, x):
        """Camera-frame points (n, 3) of the seen keypoints."""
        c, s = np.cos(x[0]), np.sin(x[0])
        return c * self.A + s * self.B + self.C + (x[1] * self._Da + x[2] * self._Db)

    def _total(self, x, prev, motion: MotionPrior | None):
        """(cost, H, g) of the data term and, from ``prev`` (3,) under ``motion``, the
        motion term."""
        has_prev = prev is not None
        if not has_prev:
            prev, motion = _NO_STEP, _NO_MOTION
        return local_kernel(
            self.A, self.B, self.C, self._Da, self._Db, self.f, self.c, self.obs, self.sw,
            self.k2, np.asarray(x, float), MIN_DEPTH_M, BEHIND_COST, prev, has_prev,
            motion.hold, motion.move, motion.centre, motion.move_share,
        )  # fmt: skip

    def solve(self, x0, x_prev=None, dt_s: float = 0.5, iterations: int = 10, arm_step_m=None):
        """(x (3,), cost) from x0 by Levenberg-Marquardt; ``arm_step_m`` (2,) the
        mount's measured step since ``x_prev``'s frame, or None."""
        prev = None if x_prev is None else np.asarray(x_prev, float)
        motion = MotionPrior.of(dt_s, self.config, arm_step_m)

        last: dict = {}

        def cost(x):  # with its H and g, kept for ``system`` at the step taken
            last["x"], last["out"] = x, self._total(x, prev, motion)
            return last["out"][0]

        def system(x):
            if last.get("x") is not x:
                cost(x)
            return last["out"][1:]

        x, c, _ = minimise_damped(
            np.asarray(x0, float), system, cost, iterations, min_decrease=1e-4
        )
        return x, c

    def whitened_rms(self, x) -> float:
        """RMS of the whitened residuals (noise sigmas) of the points the kernel weighs
        above one half."""
        X = self._points(x)
        z = np.maximum(X[:, 2], MIN_DEPTH_M)
        r = (self.f * X[:, :2] / z[:, None] + self.c - self.obs) * self.sw[:, None]
        e2 = np.sum(r * r, axis=1)
        inl = e2 < self.k2
        return float(np.sqrt(np.mean(e2[inl]))) if inl.any() else np.inf
