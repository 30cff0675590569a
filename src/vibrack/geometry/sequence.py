"""Causal fusion of a fixed camera over a sequence of frames.

A cab camera is fixed to the upper structure, so over a sequence
* its intrinsics (f, cx, cy) are constant;
* the mount frame's rotation in the camera frame, R_b = [m, u x m, u], is constant:
  the rack hangs plumb (``u`` fixed) and boom and stick pitch about axes parallel to
  the mount axis ``m`` (line 1-2);
* the rack's origin stays in the arm plane m . t = d (the mount only moves in the
  plane of boom and stick, which the rotation axis lies in).

Only theta and the origin's two in-plane coordinates change from frame to frame.  The
solver is an incremental bundle adjustment in information form: the shared state
s = (log f, cx, cy, rotation of R_b, d) carries a quadratic model (information
matrix, linear term) of the cost of all frames seen so far.  For each new frame:

1. solve its local parameters (theta, a, b) with the current s
   (:func:`~vibrack.geometry.rack_pose.fit_level`, 3 parameters);
2. linearise its reprojection residuals in (s, theta, a, b), eliminate the local
   ones by the Schur complement, add the frame's information;
3. move s to the minimiser of the updated model and re-solve the local parameters:
   that theta is the frame's answer.  Only frames up to the current one are used.

Frames linearised while s was still poor would bias it, so on a doubling schedule
(2, 4, ..., 128 frames) every buffered frame is re-fitted and re-linearised (Triggs
et al., "Bundle adjustment: a modern synthesis", 2000, sec. 6.1 and 10).  The first
frame is initialised by the free single-frame fit; a weak prior holds the principal
point near the image centre.  Nothing here uses a vanishing point as a finite point,
so a frame whose VP is at infinity is an ordinary frame.  The frames it refuses rather
than answer wrong, and why, are ``frame_gates``'s.
"""

from __future__ import annotations

from collections import deque
from dataclasses import replace

import numpy as np

from vibrack.errors import GeometryDegenerate
from vibrack.geometry.camera import CameraPlacement, Intrinsics, image_centre
from vibrack.geometry.frame_gates import RECENT_RMS_FRAMES, FrameGates
from vibrack.geometry.least_squares import CauchyLoss, rodrigues_batch
from vibrack.geometry.outliers import (
    MIN_CUBOID_INLIERS,
    fit_level_without_one,
    fit_level_without_outliers,
    without_points,
)
from vibrack.geometry.rack_pose import RackPoseFit, RackProjector, fit_level
from vibrack.geometry.relinearise import Relinearisation
from vibrack.geometry.restart import RESTART_WINDOW, RestartCandidates
from vibrack.geometry.robust_method import (
    fit_rack_vanishing_points,
    oriented_axes,
    solve_single_frame,
    translation_given_rotation,
)
from vibrack.geometry.start_up import StartUpRevisions
from vibrack.geometry.views import ViewFusion
from vibrack.keypoints import RackObservation
from vibrack.rack import DEFAULT_RACK, RackDimensions, rot_z

#: a frame whose fit has an RMS above this (pixels) is not fused (a bad detection)
MAX_FUSE_RMS_PX = 8.0
#: prior 1-sigma of the principal point around the image centre, fraction of the width
PRINCIPAL_POINT_PRIOR_SIGMA = 0.03
#: prior 1-sigmas around the first frame's fit: log f, mount rotation (rad), d (m)
LOG_FOCAL_PRIOR_SIGMA = 0.5
ROTATION_PRIOR_SIGMA_RAD = 0.3
ARM_PLANE_PRIOR_SIGMA_M = 2.0
#: robust loss of the fused fits, per keypoint.  The shipped detector's errors are
#: heavy-tailed: median 0.8-1.0 px on visible keypoints, 3-4 px (p90 9-15) on the ~18 %
#: hidden behind the rack's own rods or a passer-by, with no lower confidence to tell
#: them apart.  Huber's influence stays constant beyond its threshold, so four hidden
#: points 4-6 px off still pull a held rack degrees; Cauchy at the same scale gives them
#: less say the further off they are (docs/experiments/solver-rules.md: Cauchy loss).
FIT_LOSS = CauchyLoss(1.5)
#: buffer sizes at which all buffered frames are relinearised: every frame up to 8
#: (the first frames decide f; at the home pose f and theta are coupled and one frame
#: alone can be far off: tests/geometry/test_sequence_gates.py), then doubling
RELINEARISE_AT = frozenset({2, 3, 4, 5, 6, 7, 8, 16, 32, 64, 128})
#: buffer sizes at which relinearisation also tries restarting from the
#: best-conditioned frames' own fits (single-frame fits are kept until the last one)
RESTART_AT = frozenset({2, 3, 4, 5, 6, 7, 8, 16, 32, 64, 128})
#: buffered frames after which a doubtful frame (``frame_gates.CHECK_RMS_PX``) is first
#: refitted without its outlying keypoints (``geometry.outliers``): by then the camera
#: is good enough to tell which points are wrong
OUTLIER_CHECK_AFTER = 8
#: a warm start from the previous frame with an RMS below this is not second-guessed
GOOD_RMS_PX = 4.0
#: starting thetas (deg) when neither the frame's VPs nor the last answer give a good fit
BRACKET_DEG = (-60.0, 0.0, 60.0)
N_SHARED = 7


class SequenceSolver(FrameGates, RestartCandidates, Relinearisation, StartUpRevisions, ViewFusion):
    """Causal per-camera solver: feed one camera's frames in time order.

    Args:
        dims: rack dimensions.
        principal_point: prior principal point; default the image centre.
        placement: the camera's measured offset from the arm plane, a prior on d
            (``CameraPlacement``); without it d comes from the images alone and a
            camera's first frames can be several degrees off.
    """

    #: the local fits' robust loss (``restart`` fits its candidates with it)
    fit_loss = FIT_LOSS

    def __init__(
        self,
        dims: RackDimensions = DEFAULT_RACK,
        principal_point=None,
        placement: CameraPlacement | None = None,
    ):
        self.dims = dims
        self.principal_point_prior = principal_point
        self.placement = placement  # a prior on d = s[6]; None: d from the images alone
        self.R_b0: np.ndarray | None = None
        # s = log f, cx, cy, omega (R_b = R_b0 @ exp(omega)), d
        self.s = np.zeros(N_SHARED)
        self.info = np.zeros((N_SHARED, N_SHARED))
        self.lin = np.zeros(N_SHARED)
        self.prior_info = np.zeros((N_SHARED, N_SHARED))
        self.prior_mean = np.zeros(N_SHARED)
        self.frames_fused = 0
        self.last: RackPoseFit | None = None
        self.last_t: float | None = None  # the last answer's time (s), if frames have times
        #: the answer before the last: (theta deg, time s), for the rack's rate
        self.before_last: tuple[float, float] | None = None
        self.buffer: list[tuple[RackObservation, RackPoseFit, RackPoseFit | None]] = []
        self._pp_prior: tuple[float, float] = (0.0, 0.0)
        self.settled = False  # True once the last relinearisation is done
        self._width = 1
        self._recent_rms: deque[float] = deque(maxlen=RECENT_RMS_FRAMES)  # answers' RMS
        self._start_up: list[RackObservation] = []  # answered before camera_known
        self._mount_rotation_key: bytes | None = None  # what mount_rotation was made from
        self._mount_rotation = np.eye(3)
        self._view: RackPoseFit | None = None  # views.ViewFusion: the current view's first
        self._view_frames = 0  # answer, and the answers since within the same view

    # ----------------------------------------------------------------- state
    @property
    def camera(self) -> Intrinsics:
        return Intrinsics(float(np.exp(self.s[0])), float(self.s[1]), float(self.s[2]))

    @property
    def mount_rotation(self) -> np.ndarray:
        """R_b: mount -> camera rotation (columns m, u x m, u); (3, 3), not to be
        modified (it is kept for the next call while R_b0 and s[3:6] stay the same:
        every local fit asks for it)."""
        key = self.R_b0.tobytes() + self.s[3:6].tobytes()
        if self._mount_rotation_key != key:
            self._mount_rotation = self.R_b0 @ rodrigues_batch(self.s[None, 3:6])[0]
            self._mount_rotation.flags.writeable = False  # shared by the callers
            self._mount_rotation_key = key
        return self._mount_rotation

    @property
    def camera_known(self) -> bool:
        """True once OUTLIER_CHECK_AFTER frames have shaped the camera (or it settled):
        from then on a bad frame is told apart from a poor camera."""
        return self.settled or len(self.buffer) >= OUTLIER_CHECK_AFTER

    @property
    def arm_plane_offset_m(self) -> float:
        return float(self.s[6])

    def _initialise(self, obs: RackObservation) -> None:
        W, H = obs.image_size
        pp = self.principal_point_prior or image_centre(W, H)
        self._pp_prior = pp
        self._width = W
        free, _ = solve_single_frame(obs, self.dims, pp)
        self._set_state(free)

    def _set_state(self, free: RackPoseFit) -> None:
        """Restart the shared state from one frame's free fit (prior recentred on it)."""
        pp = self._pp_prior
        self.R_b0 = free.R @ rot_z(-np.deg2rad(free.rack_angle_deg))
        d0 = float(self.R_b0[:, 0] @ free.t)
        s0 = np.array([np.log(free.focal_px), pp[0], pp[1], 0.0, 0.0, 0.0, d0])
        sig = np.array(
            [LOG_FOCAL_PRIOR_SIGMA]
            + [PRINCIPAL_POINT_PRIOR_SIGMA * self._width] * 2
            + [ROTATION_PRIOR_SIGMA_RAD] * 3
            + [ARM_PLANE_PRIOR_SIGMA_M]
        )
        prior_mean = s0.copy()
        if self.placement is not None:
            sig[6] = self.placement.tolerance_m
            prior_mean[6] = self.placement.left_of_arm_m
        self.prior_info = np.diag(1.0 / sig**2)
        self.prior_mean = prior_mean
        self.info = self.prior_info.copy()
        self.lin = -self.info @ prior_mean
        self.s = s0

    # ------------------------------------------------------------------ step
    def step(
        self, obs: RackObservation, answer_clean_jumps: bool = False, further_look: bool = False
    ) -> RackPoseFit:
        """Fuse this frame and solve its theta with the updated camera.

        ``answer_clean_jumps``: answer a frame whose fit, once its far-off points are left
        out, is as good as usual even if it jumps (by default refused as
        ``implausible_jump`` with ``clean_after_outliers`` set on the error: the caller
        may look again first, see ``vibrack.pipeline.solve_with_second_look``).
        ``further_look``: the keypoints are the detector's further look at a frame whose
        first look was refused; once the camera is known its answer must follow the
        rack's motion (``FrameGates._refuse_look_off_motion``).

        Raises:
            GeometryDegenerate: too few keypoints, or the first frame cannot be fitted.
        """
        self._refuse_too_few(obs, further_look)
        if self.R_b0 is None:
            self._initialise(obs)  # raises GeometryDegenerate if the frame is unusable
        was_known = self.camera_known
        fit = self._solve_local(obs)
        dropped: tuple[int, ...] = ()
        if fit.rms_px > self.check_rms_px:  # the checks cost 10-40 ms: only when in doubt
            if self.camera_known:
                # the rest of the frame is fitted and fused without the bad points
                obs, fit, dropped = self._without_outliers(obs, fit)
                if not dropped:
                    self._refuse_unchecked(obs, fit)
            if not dropped:
                self._refuse_inconsistent(obs, fit)
            if self.camera_known:
                self._refuse_unexplained(obs, fit)
                # not while the camera is still being found: then theta itself moves
                clean = bool(dropped) and fit.rms_px <= self.check_rms_px
                if not (clean and answer_clean_jumps):
                    self._refuse_jump(obs, fit, clean_after_outliers=clean)
        else:
            self._refuse_few_seen_jump(obs, fit)
        if further_look and self.camera_known:
            self._refuse_look_off_motion(obs, fit)
        if self._seen_before(fit):
            pass  # the view fused enough: it would add its own detection error again
        elif not self.settled and self._buffer(obs, fit):
            fit = self._solve_local(obs, fit)  # the state was just re-solved
        elif fit.rms_px <= self._gate_px([fit.rms_px for _, fit, _ in self.buffer]):
            fit = self._fuse(obs, fit)
        std = self.angle_std_with_camera_deg(obs, fit)
        if self.last is not None and self.last_t is not None:
            self.before_last = (self.last.rack_angle_deg, self.last_t)
        self.last = replace(fit, outliers=dropped, angle_std_deg=std)
        self.last_t = obs.t
        self._recent_rms.append(fit.rms_px)
        if not was_known:
            self._keep_start_up(obs)  # answered again once the camera is known (start_up)
        return self.last

    def _without_outliers(self, obs: RackObservation, fit: RackPoseFit):
        """(obs, fit, dropped): the frame refitted without its outlying keypoints at the
        known camera (``geometry.outliers``) if the rest fit within MAX_FUSE_RMS_PX."""
        trimmed, dropped = fit_level_without_outliers(
            obs, self.dims, self.camera, self.mount_rotation,
            self.arm_plane_offset_m, fit, FIT_LOSS,
        )  # fmt: skip
        if not dropped and obs.visible[2:].sum() <= MIN_CUBOID_INLIERS:
            # too few cuboid points for the faces: one point alone may be off
            trimmed, dropped = fit_level_without_one(
                obs, self.dims, self.camera, self.mount_rotation,
                self.arm_plane_offset_m, fit, self.check_rms_px, FIT_LOSS,
            )  # fmt: skip
        if not dropped or trimmed.rms_px > MAX_FUSE_RMS_PX:
            return obs, fit, ()
        return without_points(obs, dropped), trimmed, dropped

    def angle_std_with_camera_deg(self, obs: RackObservation, fit: RackPoseFit) -> float:
        """1-sigma of theta at 1 px keypoint noise including the camera's own
        uncertainty: var = var(theta | camera) + G_theta Sigma_s G_theta^T, with Sigma_s
        the inverse of the fused information (priors included) and G_theta how theta
        follows the shared state (degrees)."""
        _, _, gain = self._marginal(obs, fit, with_gain=True)
        sigma_s = np.linalg.inv(self.info)
        g = gain[0]
        var = np.deg2rad(fit.angle_std_deg) ** 2 + float(g @ sigma_s @ g)
        return float(np.rad2deg(np.sqrt(max(var, 0.0))))

    def _solve_local(self, obs: RackObservation, warm: RackPoseFit | None = None) -> RackPoseFit:
        """Best (theta, a, b) fit for this frame at the current shared state."""
        cam = self.camera
        Rb = self.mount_rotation
        proj = RackProjector(self.dims, obs.xy, obs.confidence, cam.principal_point)
        if warm is not None:
            return self._best_of(obs, proj, cam, Rb, [(warm.rack_angle_deg, warm.t)])
        first = None
        if self.last is not None:
            # consecutive frames: start from the previous answer, and look further only
            # if that does not explain this frame (the rack turned fast, a bad frame)
            first = self._best_of(obs, proj, cam, Rb, [(self.last.rack_angle_deg, self.last.t)])
            if first.rms_px < GOOD_RMS_PX:
                return first
        starts = [(th, None) for th in self._initial_angles(obs, cam, Rb)]
        best = self._best_of(obs, proj, cam, Rb, starts, first)
        if best.rms_px >= GOOD_RMS_PX:
            # neither the previous answer nor the frame's own VPs explain it: a rack with
            # too few seen points for VPs, far from the last answer, can sit in a wrong
            # minimum (tests/geometry/test_start_up.py: three points seen, started from an
            # answer 31 deg away, it fitted 41 deg off at 19 px RMS; from the bracket
            # 0.1 deg off at 0.3 px).  Only frames fitted this poorly pay for it.
            bracket = [(th, None) for th in BRACKET_DEG if (th, None) not in starts]
            best = self._best_of(obs, proj, cam, Rb, bracket, best)
        return best

    def _best_of(self, obs, proj, cam, Rb, starts, best: RackPoseFit | None = None) -> RackPoseFit:
        """The lowest-cost level fit over the starts (theta deg, t or None)."""
        for theta0, t_hint in starts:
            t0 = t_hint
            if t0 is None:
                t0 = translation_given_rotation(obs, Rb @ rot_z(np.deg2rad(theta0)), cam, self.dims)
            fit = fit_level(
                proj, Rb, t0, cam.focal_px, theta0, self.arm_plane_offset_m, loss=FIT_LOSS
            )
            if best is None or fit.lsq.cost < best.lsq.cost:
                best = fit
        assert best is not None
        return best

    def _initial_angles(self, obs, cam, Rb, vps=None) -> list[float]:
        """Starting thetas: this frame's VPs (``vps``: its ``fit_rack_vanishing_points``
        when the caller has them), the previous frame, else a bracket."""
        u, m = Rb[:, 2], Rb[:, 0]
        starts: list[float] = []
        vps = fit_rack_vanishing_points(obs) if vps is None else vps
        R = oriented_axes(obs, vps, cam.K_inv) if len(vps) >= 2 else None
        if R is not None:
            x = R[:, 0] - u * (u @ R[:, 0])
            starts.append(float(np.rad2deg(np.arctan2(np.cross(m, x) @ u, m @ x))))
        if self.last is not None:
            starts.append(self.last.rack_angle_deg)
        return starts or list(BRACKET_DEG)

    # ---------------------------------------------------------------- fusion
    @staticmethod
    def _gate_px(recent_rms: list[float]) -> float:
        """RMS above which a frame is not fused: a fixed bound, loosened while the
        state is still poor (then every frame fits badly, and all are needed)."""
        if not recent_rms:
            return MAX_FUSE_RMS_PX
        return max(MAX_FUSE_RMS_PX, 3.0 * float(np.median(recent_rms)))

    def _buffer(self, obs: RackObservation, fit: RackPoseFit) -> bool:
        """Keep the frame for relinearisation; on the schedule relinearise (and on the
        restart schedule, restart).  Returns True if the state was re-solved."""
        free = None
        if len(self.buffer) < RESTART_WINDOW:
            try:
                free, _ = solve_single_frame(obs, self.dims, self._pp_prior, self.camera.focal_px)
            except GeometryDegenerate:
                free = None
        self.buffer.append((obs, fit, free))
        n = len(self.buffer)
        # with an installed arm-plane offset the first frame alone fixes the heading:
        # solve it jointly with that prior at once
        first_with_prior = n == 1 and self.placement is not None
        if n not in RELINEARISE_AT and not first_with_prior:
            return False
        if n in RESTART_AT or first_with_prior:
            self._restart_from_best()
        else:
            self._relinearise(iterations=2 if n <= RESTART_WINDOW else 1)
        if n >= max(RELINEARISE_AT):
            self.buffer.clear()  # the estimate has settled: keep memory bounded
            self.settled = True
        return True

    def _fuse(self, obs: RackObservation, fit: RackPoseFit) -> RackPoseFit:
        """Add the frame's marginalised information, move s to the new optimum, and
        return the frame's fit moved with it."""
        H, g, local_gain = self._marginal(obs, fit, with_gain=True)
        s_old = self.s
        self.info = self.info + H
        self.lin = self.lin + g - H @ self.s
        self.s = np.linalg.solve(self.info, -self.lin)
        self.frames_fused += 1
        # The frame's own (theta, a, b) follow s to first order: d_local = -G d_s
        # (G = Hll^-1 Hls).  s moves little per frame, so this replaces a re-fit.
        d_local = -local_gain @ (self.s - s_old)
        return self._moved(fit, d_local)

    def _moved(self, fit: RackPoseFit, d_local: np.ndarray) -> RackPoseFit:
        """The fit with its local parameters shifted, expressed at the current s."""
        Rb_old = fit.R @ rot_z(-np.deg2rad(fit.rack_angle_deg))
        a, b = fit.t @ Rb_old[:, 1] + d_local[1], fit.t @ Rb_old[:, 2] + d_local[2]
        theta = fit.rack_angle_deg + np.rad2deg(d_local[0])
        Rb = self.mount_rotation
        t = self.arm_plane_offset_m * Rb[:, 0] + a * Rb[:, 1] + b * Rb[:, 2]
        return replace(fit, R=Rb @ rot_z(np.deg2rad(theta)), t=t, rack_angle_deg=float(theta))
