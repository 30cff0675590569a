"""One camera's sequence as a sliding-window robust MAP estimate (bundle adjustment).

**Model.** A cab camera is fixed to the machine's upper structure, so over a sequence
its focal length f, principal point c and the mount's rotation R_b in its frame are
constant, and the rack's origin stays in the arm plane at offset d: shared state
s = (log f, cx, cy, omega, d), R_b = R_b0 exp([omega]x).  Each frame i has its own
x_i = (theta_i, a_i, b_i): the rack angle and the origin's two in-plane coordinates.
Keypoint j of frame i is observed as u_ij = pi(s, x_i; P_j) + n_ij (``window_terms``).

**Posterior** over the window's frames W (the latest ``window_frames``; a camera's
first ``first_window_frames`` before any is marginalised, where that is longer):

    -log p = sum_{i in W, j} 1/2 rho(sqrt(c_ij) |u_ij - pi| / sigma)      (1) data
           + sum_{i in W} sum_k -log p_k(x_ik - x_(i-1)k)                  (2) motion
           + 1/2 |z - z0|^2_Lambda + g.(z - z0)                             (3) prior

(1) one noise model: isotropic Gaussian of scale sigma (pixels) estimated per camera
from its recent residuals (median of the 2-D norms, a prior ``noise_prior_px`` worth
``noise_prior_weight`` points), c_ij the detector's confidences (the visibility stage
has already set hidden points to 0), and one outlier model: the Cauchy kernel rho of
scale ``outlier_scale`` sigmas.  (2) the motion prior (``motion_prior``): each step of
theta and of the mount is Cauchy-distributed with scale gamma = rate * dt, a hold's
small rates mixed with a move's at the machine's joint speeds (``move_share``).  (3) a Gaussian prior on z = (s, x_first): at the
start the principal point near the image centre, log f around a mid field of view, an
installed ``CameraPlacement`` on d when given; afterwards each frame leaving the window
is marginalised into it by the Schur complement, with a small random walk on s
(``camera_drift_sigma``) so an early, poorly linearised camera is forgotten.

**Solving.** Each new frame's x is started from the previous answer and from its own
vanishing points (a bracket of theta when both fit poorly), then Levenberg-Marquardt
runs on the whole window.  During the camera's start-up (the first ``start_up_frames``;
then, until the window first marginalises, every frame that can start a camera alone)
the camera is also restarted from the new frame's single-frame fit and its mirror pose
(the near-planar cuboid's depth reversal), each scored by the same cost.

**Answer and refusal** (``answer_sigma``).  theta_new with sigma_theta from the posterior
covariance (inverse Gauss-Newton information, the motion prior entering by its Fisher
information), widened by the other hypotheses weighted by their posterior mass, scaled
by the frame's misfit, plus the prior pulls the curvature does not see (the profile's
excess, with the camera re-solved at each theta until it is known; the moving-machine
shift).  Refused as ``uncertain_angle`` (sigma_theta above
``max_angle_std_deg``; still fused) or ``inconsistent_keypoints`` (too few inliers; not
fused).  ``SolverConfig`` holds every constant.
"""

from __future__ import annotations

import contextlib
from dataclasses import replace

import numpy as np

from vibrack.errors import GeometryDegenerate
from vibrack.geometry.answer_sigma import (
    FrameAnswer,
    check_inliers,
    frame_answer,
    moving_model_var,
    spread_deg,
    uncertain,
)
from vibrack.geometry.camera import CameraPlacement, Intrinsics, image_centre
from vibrack.geometry.frame_modes import distinct_solutions, frame_modes
from vibrack.geometry.noise_model import (
    birge_ratio,
    noise_scales,
    point_weights,
    same_view,
    view_correlation,
    view_weight,
)
from vibrack.geometry.robust_method import solve_single_frame
from vibrack.geometry.solver_config import DEFAULT_SOLVER_CONFIG, SolverConfig
from vibrack.geometry.theta_profile import camera_free_excess_var, excess_theta_var
from vibrack.geometry.window_prior import (
    LocalProblem,
    WindowFrame,
    WindowPrior,
    WindowState,
    arm_step_m,
    solve_window,
)
from vibrack.geometry.window_terms import N_SHARED, WindowData, mount_rotation
from vibrack.keypoints import RackObservation
from vibrack.rack import DEFAULT_RACK, RackDimensions, rot_z

#: the mirror of a pose: the cuboid's top face seen with its depth reversed
_MIRROR = np.diag([1.0, 1.0, -1.0])


class SequenceEstimator:
    """Causal estimator of one camera's frames (module docstring): ``step`` each frame
    in time order."""

    def __init__(
        self,
        dims: RackDimensions = DEFAULT_RACK,
        placement: CameraPlacement | None = None,
        config: SolverConfig = DEFAULT_SOLVER_CONFIG,
    ):
        self.dims, self.placement, self.config = dims, placement, config
        self.mount_pts, self.cuboid_pts = WindowData.model_points(dims)
        self._hypotheses: list[WindowState] = []  # the best first
        self.frames_fused = 0
        self.last_t: float | None = None
        self.noise_px = np.full(10, config.noise_prior_px)  # each keypoint's sigma
        self._start_up: list[RackObservation] = []
        self._views = np.empty((0, 3))  # the latest view_memory_frames answers' x, oldest first
        self.view_correlation = config.view_error_correlation
        self._revised_ready = False

    # ----------------------------------------------------------------- state
    @property
    def state(self) -> WindowState | None:
        """The best hypothesis of the camera and the window."""
        return self._hypotheses[0] if self._hypotheses else None

    @property
    def camera(self) -> Intrinsics:
        s = self.state.s
        return Intrinsics(float(np.exp(s[0])), float(s[1]), float(s[2]))

    @property
    def mount_rotation(self) -> np.ndarray:
        return mount_rotation(self.state.R_b0, self.state.s)

    @property
    def camera_known(self) -> bool:
        """True once ``known_after_frames`` frames are fused: start-up answers are then
        revised."""
        return self.frames_fused >= self.config.known_after_frames

    def _initial_prior(self, obs: RackObservation, d0: float) -> WindowPrior:
        """Term (3) before any frame is marginalised: the Gaussian priors on s."""
        c = self.config
        W, H = obs.image_size
        centre = image_centre(W, H)
        f0 = (H / 2) / np.tan(np.deg2rad(c.fovy_prior_deg) / 2)
        mean = np.array([np.log(f0), *centre, 0.0, 0.0, 0.0, d0])
        sig = np.array([c.log_focal_sigma] + [c.principal_point_sigma * W] * 2
                       + [c.mount_rotation_sigma_rad] * 3 + [c.arm_plane_sigma_m])  # fmt: skip
        if self.placement is not None:
            mean[6], sig[6] = self.placement.left_of_arm_m, self.placement.tolerance_m
        return WindowPrior.gaussian(mean, sig)

    # ------------------------------------------------------------------ step
    def step(self, obs: RackObservation) -> FrameAnswer:
        """Fuse this frame and answer its theta (module docstring).

        Raises:
            GeometryDegenerate: ``missing_keypoints``, ``inconsistent_keypoints`` (the
                state unchanged) or ``uncertain_angle`` (the frame fused).
        """
        c = self.config
        vis = obs.visible
        if vis.sum() < c.min_inlier_points or vis[2:].sum() < 2:
            raise GeometryDegenerate(
                "missing_keypoints",
                f"need at least {c.min_inlier_points} keypoints, 2 on the cuboid; got {int(vis.sum())}",
            )
        dt = c.default_dt_s
        if self.last_t is not None and obs.t is not None:
            dt = max(float(obs.t) - self.last_t, 1e-3)
        cands: list[tuple[WindowState, list]] = []  # (a hypothesis with the frame, its modes)
        if self.state is None or self.frames_fused < c.start_up_frames:
            cands += self._restarts(obs, dt)  # a frame that cannot start a camera: refused
        elif self.frames_fused < c.restart_frames and len(self.state.frames) < c.window_frames:
            with contextlib.suppress(GeometryDegenerate):  # restarts where the frame can
                cands += self._restarts(obs, dt)
        cands += [self._extended(h, obs, dt) for h in self._hypotheses]
        datas = [self._data(st) for st, _ in cands]
        solved = [
            solve_window(st, d, self.noise_px, c) for (st, _), d in zip(cands, datas, strict=True)
        ]
        for (st, _), r in zip(cands, solved, strict=True):
            st.s = r.s
            for fr, x in zip(st.frames, r.x, strict=True):
                fr.x = x
        order = [int(k) for k in np.argsort([r.cost for r in solved])]
        best = order[0]
        result, (new_state, modes) = solved[best], cands[best]
        check_inliers(result, obs, self.noise_px, c)
        others = [(solved[k].cost, solved[k].x[-1, 0]) for k in order[1:]]
        kept = self._kept_hypotheses(cands, solved, order)
        excess = self._profile_excess(new_state, result)
        excess += moving_model_var(result, new_state.frames, c)[-1]
        answer_std = spread_deg(result, others + modes[1:], excess, self._misfit(result))
        was_known = self.camera_known
        self._commit(new_state, result, datas[best])
        self._hypotheses += kept  # none once the window marginalises
        answer = self._answer(new_state, result, answer_std)
        if not was_known:
            self._start_up.append(obs)
        if self.camera_known and self._start_up:
            self._revised_ready = True
        if answer.angle_std_deg > c.max_angle_std_deg:
            raise uncertain(answer.angle_std_deg, c)
        return answer

    def _kept_hypotheses(self, cands, solved, order) -> list[WindowState]:
        """The runners-up kept beside the best while the camera starts up: up to
        ``start_up_hypotheses`` - 1 whose posterior mass exp(-(F - F_best)) is above
        ``min_hypothesis_mass`` and whose camera or answer differs from those kept
        (they are dropped once the window marginalises, when their costs would no
        longer compare)."""
        c = self.config
        if self.frames_fused + 1 >= c.window_frames:
            return []
        best = solved[order[0]]
        kept: list[int] = [order[0]]
        for k in order[1:]:
            if len(kept) >= c.start_up_hypotheses:
                break
            if np.exp(-(solved[k].cost - best.cost)) < c.min_hypothesis_mass:
                break
            if all(distinct_solutions(solved[k], solved[j], c) for j in kept):
                kept.append(k)
        return [cands[k][0] for k in kept[1:]]

    def _data(self, state: WindowState) -> WindowData:
        obs = [fr.obs for fr in state.frames]
        conf = point_weights(obs, self.noise_px, self.config)
        weights = np.array([fr.weight for fr in state.frames])
        return WindowData(
            np.stack([o.xy for o in obs]), conf, self.mount_pts, self.cuboid_pts, weights
        )

    def _point_weights(self, obs: RackObservation) -> np.ndarray:
        return point_weights([obs], self.noise_px, self.config)[0]

    def _view_weight(self, x: np.ndarray, earlier) -> float:
        return view_weight(x, earlier, self.view_correlation, self.config)

    def _misfit(self, result, k: int = -1) -> float:
        return birge_ratio(result.weights[k], result.residual_px[k], self.noise_px, self.config)

    def _profile_excess(self, state: WindowState, result) -> float:
        """rad^2 the newest theta's conditional posterior is wider than its curvature
        says (``theta_profile``: a weak frame between the motion prior's peak and its
        own data; while the camera starts up, with the camera free)."""
        if not self.camera_known:
            data = self._data(state)
            return camera_free_excess_var(state, data, self.noise_px, self.config, result)
        fr = state.frames[-1]
        local = LocalProblem(state, self._single(fr.obs), self.noise_px, self.config)
        if len(state.frames) < 2:
            return excess_theta_var(local, fr.x, None, fr.dt_s, self.config)
        prev = state.frames[-2]
        arm = arm_step_m(prev.obs, fr.obs)
        return excess_theta_var(local, fr.x, prev.x, fr.dt_s, self.config, arm)

    # ------------------------------------------------------------ hypotheses
    def _restarts(self, obs: RackObservation, dt: float) -> list[tuple[WindowState, list]]:
        """Cameras started from the new frame's single-frame fit and its mirror (for a
        camera's first frame also with the mount's heading turned), the window's earlier
        frames re-solved at each (start-up only: nothing has been marginalised yet, so
        the prior is the initial one)."""
        # while the camera starts up every frame must be one it could start from; one
        # that cannot is refused, and the pipeline looks again with hidden points guessed
        hint = self.camera.focal_px if self.state is not None else None
        weighted = replace(obs, confidence=self._point_weights(obs))
        free, _ = solve_single_frame(weighted, self.dims, focal_hint_px=hint)
        out = []
        mount = free.R @ rot_z(-np.deg2rad(free.rack_angle_deg))
        starts = [mount, _MIRROR @ mount @ _MIRROR]
        if self.state is None:
            # one frame fixes the mount's heading only weakly (line 1-2 turns mostly in
            # depth): the camera's first frame also starts from that heading turned
            starts += [
                mount @ rot_z(np.deg2rad(d)) for d in self.config.first_frame_heading_turns_deg
            ]
        for R_b0 in starts:
            W, H = obs.image_size
            s = np.r_[np.log(free.focal_px), image_centre(W, H), 0.0, 0.0, 0.0, R_b0[:, 0] @ free.t]
            state = WindowState(R_b0, s, self._initial_prior(obs, s[6]), W)
            earlier = self.state.frames if self.state is not None else []
            steps = [(fr.obs, fr.dt_s, None) for fr in earlier]  # then the new frame's
            for o, step, hint in [*steps, (obs, dt, np.deg2rad(free.rack_angle_deg))]:
                modes = self._modes(state, o, step, hint)
                x = modes[0][1].copy()
                w = self._view_weight(x, [f.x for f in state.frames])
                state.frames.append(WindowFrame(o, x, step, w))
            out.append((state, [(m[0], m[1][0]) for m in modes]))
        return out

    def _extended(
        self, state: WindowState, obs: RackObservation, dt: float
    ) -> tuple[WindowState, list]:
        """The current state with the new frame appended at its best mode."""
        modes = self._modes(state, obs, dt)
        frames = [WindowFrame(fr.obs, fr.x.copy(), fr.dt_s, fr.weight) for fr in state.frames]
        new = WindowState(state.R_b0, state.s.copy(), state.prior, state.width_px, frames)
        x = modes[0][1].copy()
        new.frames.append(WindowFrame(obs, x, dt, self._view_weight(x, self._views)))
        return new, [(m[0], m[1][0]) for m in modes]

    def _modes(self, state: WindowState, obs, dt: float, theta_hint=None) -> list:
        """The new frame's modes at the state's camera, best first (``frame_modes``)."""
        s = state.s
        cam = Intrinsics(float(np.exp(s[0])), float(s[1]), float(s[2]))
        x_prev = state.frames[-1].x if state.frames else None
        arm = arm_step_m(state.frames[-1].obs, obs) if state.frames else None
        local = LocalProblem(state, self._single(obs), self.noise_px, self.config)
        Rb = mount_rotation(state.R_b0, s)
        return frame_modes(local, obs, cam, Rb, x_prev, dt, self.dims, self.config, theta_hint, arm)

    def _single(self, obs: RackObservation) -> WindowData:
        return WindowData(obs.xy[None], self._point_weights(obs)[None], self.mount_pts,
                          self.cuboid_pts)  # fmt: skip

    def fit_at_camera(self, obs: RackObservation) -> tuple[float, float]:
        """(theta deg, RMS of its kept points in noise sigmas) of a frame's best mode at
        the camera as it stands, without fusing it (a diagnostic of refused frames)."""
        if self.state is None:
            raise GeometryDegenerate("missing_keypoints", "no camera yet")
        x = self._modes(self.state, obs, self.config.default_dt_s)[0][1]
        local = LocalProblem(self.state, self._single(obs), self.noise_px, self.config)
        return float(np.rad2deg(x[0])), local.whitened_rms(x)

    # ---------------------------------------------------------------- commit
    def _commit(self, state: WindowState, result, data: WindowData) -> None:
        """Keep the solved window (observations ``data``); marginalise frames beyond
        ``window_frames`` (``first_window_frames`` at first, up to ``hold_window_frames``
        while the rack holds); update the noise scale from the new frame's residuals."""
        c, fr = self.config, state.frames
        first = max(c.window_frames, c.first_window_frames)
        limit = c.window_frames if self.frames_fused + 1 > first else first
        if len(fr) > 1 and same_view(fr[-1].x, fr[-2].x, c):
            limit = max(limit, min(len(fr), c.hold_window_frames))
        gone = max(len(fr) - limit, 0)
        for k in range(gone):  # frame k of data is now the window's first
            state.prior = state.prior.marginalise_first(state, data, self.noise_px, c, k)
            fr.pop(0)
        self._hypotheses = [state]
        self.frames_fused += 1
        views = np.vstack([self._views, state.frames[-1].x])
        self._views = views[-self.config.view_memory_frames :]
        obs = state.frames[-1].obs
        self.last_t = None if obs.t is None else float(obs.t)
        seen = data.conf[gone:] > 0
        self.noise_px = noise_scales(seen, result.residual_px[gone:], self.noise_px, c)
        self.view_correlation = view_correlation(fr, result.residual_vec_px[gone:], c)

    def _answer(self, state: WindowState, result, std_deg: float) -> FrameAnswer:
        x = state.frames[-1].x
        return self._frame_answer(state, x, result.residual_px[-1], result.weights[-1], std_deg)

    def _frame_answer(self, state, x, residual_px, weights, std_deg) -> FrameAnswer:
        Rb = mount_rotation(state.R_b0, state.s)
        return frame_answer(
            Rb, state.s[6], x, residual_px, weights, std_deg, self.noise_px, self.config
        )

    # ----------------------------------------------------- start-up revisions
    @property
    def start_up_pending(self) -> bool:
        """True while frames answered before the camera was known wait to be revised."""
        return bool(self._start_up)

    def start_up_revisions(self) -> list[tuple[RackObservation, FrameAnswer | GeometryDegenerate]]:
        """Once the camera is known: the start-up frames still in the window answered
        from it (their smoothed thetas, sigma as ``step``'s with each one's profile
        taken with the camera free; ``uncertain_angle`` where still too uncertain), each
        once; else an empty list."""
        if not (self._revised_ready and self._start_up and self.state is not None):
            return []
        state = self.state
        data = self._data(state)
        result = solve_window(state, data, self.noise_px, self.config, iterations=0)
        # the other cameras still kept widen each revised answer as they widen a new one
        rivals = []
        for h in self._hypotheses[1:]:
            cost = solve_window(h, self._data(h), self.noise_px, self.config, iterations=0).cost
            rivals.append((cost, {id(fr.obs): fr.x[0] for fr in h.frames}))
        model_var = moving_model_var(result, state.frames, self.config)
        out = []
        by_id = {id(fr.obs): k for k, fr in enumerate(state.frames)}
        for obs in self._start_up:
            k = by_id.get(id(obs))
            if k is None:
                continue
            others = [(cost, thetas[id(obs)]) for cost, thetas in rivals if id(obs) in thetas]
            excess = model_var[k] + camera_free_excess_var(
                state, data, self.noise_px, self.config, result, k
            )
            std = spread_deg(result, others, excess, self._misfit(result, k), k=k)
            x, r, w = state.frames[k].x, result.residual_px[k], result.weights[k]
            answer = self._frame_answer(state, x, r, w, std)
            if std > self.config.max_angle_std_deg:
                answer = uncertain(std, self.config)
            out.append((obs, answer))
        self._start_up = []
        return out

    def drop_start_up(self) -> None:
        """Let the start-up frames keep their first answers."""
        self._start_up = []


__all__ = ["FrameAnswer", "SequenceEstimator", "N_SHARED"]
