"""Every knob of the sequence estimator (``geometry.estimator``) in one frozen object.

Each field is a named term of the estimator's model (its docstring states the model);
units are in the names.  ``SolverConfig.from_mapping`` reads a YAML/JSON mapping and
says in one line which field is wrong.  How the defaults were chosen, and on which
data: docs/experiments/sequence-estimator.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any


@dataclass(frozen=True)
class SolverConfig:
    """The sequence estimator's model and limits.

    Window and marginalisation:
        window_frames: frames optimised jointly; older ones are marginalised into the
            prior (Schur complement).
        first_window_frames: the window a camera's frames fill before the first is
            marginalised (then down to ``window_frames`` at once; a marginalised frame
            is linearised for good).  72, one vibration cycle at 2 fps, cut the
            generated cameras' confident far answers at 3 px from 42 to 18, but widens
            sigma (the moving-model term sees the first cycle's moves) and refuses more
            of an end-on hold on the simulator: not the default (the same as
            ``window_frames``; docs/experiments/information-bound.md).
        hold_window_frames: while the rack holds (the newest frame repeats the view
            of the one before it: ``view_theta_deg``, ``view_shift_m``) the window may
            grow to this many frames instead of marginalising its oldest, so the frames
            of the turn before a hold are not linearised for good at a camera the hold
            cannot correct (docs/experiments/hold-window.md); at most ``window_frames``
            (the default, 24) turns it off.
        start_up_frames: frames during which each new frame's single-frame fits (and
            their mirror poses) are tried as restarts of the camera, scored by the cost.
        restart_frames: after ``start_up_frames``, frames that can start a camera alone
            still restart it until this many are fused (and the window has not yet
            marginalised): a wrong start seen later is still caught.
        first_frame_heading_turns_deg: a camera's first frame is also started with the
            mount's heading turned by these (deg; its single-frame fit fixes it weakly).
        start_up_hypotheses: cameras kept side by side until the window first
            marginalises (the best answers; the others widen its sigma) ...
        min_hypothesis_mass: ... while their posterior mass relative to the best,
            exp(-(F - F_best)), is above this, and they differ from those kept by more
            than ``distinct_hypotheses`` (theta deg, arm-plane offset m, log f).
        camera_drift_sigma: per-frame 1-sigma random walk of (log f, cx/width, cy/width,
            mount rotation rad, arm-plane offset m) added when a frame is marginalised,
            so an early, poorly linearised camera is forgotten.

    Keypoint noise and outliers:
        noise_prior_px: the prior keypoint noise 1-sigma (pixels) ...
        noise_prior_weight: ... worth this many keypoints of evidence; the scale is
            then estimated from the window's residuals (robust, per camera).
        noise_floor_px: the smallest scale estimated (a detector's quantisation).
        keypoint_noise_weight: each keypoint's own scale is shrunk towards the pooled
            one with this many frames' weight (the mount's ends are found less well than
            the rack's junctions).
        guessed_noise_px: the scale of a point taken as a guess (placed by the pose
            model but called hidden by the visibility stage).
        outlier_scale: the Cauchy kernel's scale in units of the noise 1-sigma: a
            keypoint this many sigmas off counts half.
        outlier_weight: a keypoint the kernel weighs below this (three kernel scales
            off at 0.1) is an outlier: reported, and no evidence for its frame.
        view_error_correlation: the prior rho, the correlation of the detector's keypoint
            errors between frames of one view (estimated per camera from consecutive
            frames' residuals, this worth ``view_correlation_weight`` pairs); a frame
            repeating k earlier frames' pose (theta
            within ``view_theta_deg``, the origin within ``view_shift_m``, among the
            last ``view_memory_frames``) adds I(k + 1) - I(k) of the view's evidence,
            I(n) = n / (1 + (n - 1) rho), and never less than ``view_weight_floor``.

    Priors:
        principal_point_sigma: 1-sigma of the principal point around the image centre,
            as a fraction of the width.
        fovy_prior_deg: the vertical field of view the focal-length prior centres on;
        log_focal_sigma: its 1-sigma in log f.
        mount_rotation_sigma_rad, arm_plane_sigma_m: weak regularisers of the mount's
            rotation and offset around the first fit (a given ``CameraPlacement``
            replaces the latter with its own tolerance).
        turn_rate_deg_s: the Cauchy scale of theta's change per second (the rack holds
            or turns; heavy tails let it turn at the rotator's full speed);
        mount_rate_m_s: the same for the mount's two in-plane coordinates.
        move_share, move_turn_rate_deg_s, move_mount_rate_m_s: the motion prior's move
            part (``geometry.motion_prior``): the share of steps taken while the machine
            moves, and the Cauchy scales of theta's and the mount's change per second
            then (the machine's joint speeds); a share of 0 leaves the part out.
        arm_sensor_sigma_m: the Cauchy scale of a measured step of the mount in the
            arm plane, where both frames carry the boom and stick inclinometers' reading
            (``RackObservation.arm_m``; ``geometry.motion_prior``): the sensors' error
            (0.1 deg over a 5.7 m boom is 1 cm) and the time between a frame and its
            reading.
        default_dt_s: the frame interval assumed when frames carry no times.

    Refusal (one rule, two reasons):
        max_angle_std_deg: a frame whose posterior 1-sigma of theta exceeds this is
            refused as ``uncertain_angle`` (its keypoints still inform the camera);
        min_inlier_points: a frame with fewer keypoints that are not outliers is
            refused as ``inconsistent_keypoints`` and not fused (four points give eight
            residuals for its three parameters, so one wrong point shows).
        known_after_frames: frames after which the camera counts as known (start-up
            answers are then revised).
        explained_sigmas: a new frame whose inliers fit within this RMS (noise sigmas)
            from the last answer or its own vanishing points is explained; else it is
            also started from ``bracket_deg`` (thetas, deg).
        iterations: Levenberg-Marquardt iterations per frame.
        theta_profile_sigmas: half-width (in the curvature's sigmas) of the grid on which
            the newest theta's profile posterior is evaluated (``theta_profile``; its
            points half a sigma apart); 0 leaves the profile out.  It makes sigma honest
            at turn onsets (tuning seeds, 3 px: answers beyond 3 sigma 1.8 -> 1.1 %).
        moving_model_mass: sigma^2 gains this times the square of theta's shift when
            the window is solved (one Gauss-Newton step from its answer) with the
            mount's Cauchy at ``move_mount_rate_m_s``
            (a machine moving, which the hold's mount prior pulls back: the camera
            absorbs the pull, and the posterior's curvature does not see that bias;
            docs/experiments/moving-machine-sigma.md); 0 leaves it out.
    """

    window_frames: int = 24
    first_window_frames: int = 24
    hold_window_frames: int = 24
    start_up_frames: int = 6
    restart_frames: int = 24
    start_up_hypotheses: int = 3
    first_frame_heading_turns_deg: tuple[float, ...] = (-45.0, -20.0, 20.0, 45.0)
    min_hypothesis_mass: float = 1e-3
    distinct_hypotheses: tuple[float, float, float] = (2.0, 0.2, 0.05)
    camera_drift_sigma: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)
    noise_prior_px: float = 1.5
    noise_prior_weight: float = 20.0
    noise_floor_px: float = 0.3
    keypoint_noise_weight: float = 8.0
    guessed_noise_px: float = 5.0
    outlier_scale: float = 3.0
    outlier_weight: float = 0.1
    view_error_correlation: float = 0.2
    view_correlation_weight: float = 4.0
    view_theta_deg: float = 1.0
    view_shift_m: float = 0.05
    view_memory_frames: int = 200
    view_weight_floor: float = 0.02
    principal_point_sigma: float = 0.03
    fovy_prior_deg: float = 65.0
    log_focal_sigma: float = 0.5
    mount_rotation_sigma_rad: float = 1.0
    arm_plane_sigma_m: float = 5.0
    turn_rate_deg_s: float = 2.0
    mount_rate_m_s: float = 0.1
    move_share: float = 0.0
    move_turn_rate_deg_s: float = 20.0
    move_mount_rate_m_s: float = 1.0
    arm_sensor_sigma_m: float = 0.03
    default_dt_s: float = 0.5
    max_angle_std_deg: float = 10.0
    min_inlier_points: int = 4
    known_after_frames: int = 8
    explained_sigmas: float = 2.5
    bracket_deg: tuple[float, ...] = (-60.0, 0.0, 60.0)
    iterations: int = 6
    theta_profile_sigmas: float = 20.0
    moving_model_mass: float = 1.0

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            values = v if isinstance(v, tuple) else (v,)
            for x in values:
                if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
                    raise ValueError(f"solver config {f.name}={v!r}: give a finite number")
                if f.name in _SIGNED:
                    continue
                if x < 0 or (x == 0 and f.name not in _MAY_BE_ZERO):
                    raise ValueError(f"solver config {f.name}={v!r}: give a positive number")
            if f.type == "int":  # a count of frames, points or steps: 24.0 is 24, 24.5 is wrong
                if v != int(v):
                    raise ValueError(f"solver config {f.name}={v!r}: give a whole number")
                object.__setattr__(self, f.name, int(v))
        if not self.move_share < 1:
            raise ValueError(f"solver config move_share={self.move_share!r}: give a share below 1")
        if not self.moving_model_mass <= 1:
            raise ValueError(
                f"solver config moving_model_mass={self.moving_model_mass!r}: give a mass of at most 1"
            )
        if not 0 < self.outlier_weight < 1:
            raise ValueError(f"solver config outlier_weight={self.outlier_weight}: give 0 < w < 1")
        if len(self.camera_drift_sigma) != 5:
            raise ValueError(
                "solver config camera_drift_sigma: give 5 numbers "
                "(log f, cx/width, cy/width, rotation rad, offset m)"
            )
        if self.window_frames < 2 or self.start_up_frames > self.window_frames:
            raise ValueError(
                f"solver config window_frames={self.window_frames}: give at least 2 and "
                f"no fewer than start_up_frames ({self.start_up_frames})"
            )
        if self.known_after_frames > self.window_frames:
            raise ValueError(
                f"solver config known_after_frames={self.known_after_frames}: at most "
                f"window_frames ({self.window_frames}), so start-up frames can be revised"
            )

    @classmethod
    def from_mapping(cls, values: dict[str, Any] | None) -> SolverConfig:
        """A config from a mapping (a YAML file's ``solver:`` section); an unknown key
        is a one-line error naming it and the known ones."""
        values = dict(values or {})
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(
                f"unknown solver config key {unknown[0]!r}: known keys are {', '.join(sorted(known))}"
            )
        for key in (
            "camera_drift_sigma",
            "distinct_hypotheses",
            "bracket_deg",
            "first_frame_heading_turns_deg",
        ):
            if isinstance(values.get(key), list):
                values[key] = tuple(values[key])
        return cls(**values)


def config_from_assignments(items) -> SolverConfig:
    """A config from ``FIELD=NUMBER`` strings (a benchmark's ``--set``), the defaults
    elsewhere; a malformed item or an unknown field is a one-line ``ValueError``."""
    values = {}
    for item in items:
        key, _, value = item.partition("=")
        try:
            values[key.strip()] = float(value)
        except ValueError:
            raise ValueError(f"{item!r}: give FIELD=NUMBER, e.g. window_frames=36") from None
    return SolverConfig.from_mapping(values)


def load_solver_config(path) -> SolverConfig:
    """A YAML file's solver config: its ``solver:`` section, or the whole file when it
    has none; a file that cannot be read or a wrong key is a one-line ``ValueError``."""
    import yaml

    try:
        with open(path, encoding="utf-8") as fh:
            data = yaml.safe_load(fh) or {}
    except (OSError, yaml.YAMLError) as err:
        raise ValueError(f"{path}: cannot read the solver config ({err})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: give a mapping of solver config keys")
    data = data.get("solver", data)
    try:
        return SolverConfig.from_mapping(data)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{path}: {err}") from None


_MAY_BE_ZERO = frozenset(
    {"camera_drift_sigma", "start_up_frames", "noise_floor_px", "view_error_correlation",
     "theta_profile_sigmas", "move_share", "moving_model_mass"}
)  # fmt: skip
#: fields whose numbers may be negative (angles)
_SIGNED = frozenset({"bracket_deg", "first_frame_heading_turns_deg"})

DEFAULT_SOLVER_CONFIG = SolverConfig()
