"""How well could any estimator know a generated frame's rack angle?  The causal
Cramér–Rao bound of a ``geometry.sequences`` sequence, from its ground truth.

A frame's keypoints carry Gaussian noise of 1-sigma ``noise_px`` (the generator's), so
the Fisher information of a sequence's unknowns is J^T J / sigma^2 (J: the pixels'
Jacobian at the truth), plus the estimator's own Gaussian priors on the camera
(``SolverConfig``: principal point, log f, mount rotation, arm-plane offset).  The
bound on frame i uses frames 0..i only (a terminal's answer; no later frame helps) and
drops the points the generator made outliers or hid (an estimator that found every
outlier).  Two amounts of motion knowledge, both more than an estimator has:

* ``"holds"``: which consecutive frames share the rack's angle and which share the
  mount's position is known (the hold and the stops are given), the size of every turn
  and move is not: one angle per distinct angle, one (reach, height) per distinct
  position.  The estimator's motion prior only approximates this.
* ``"motion"``: every step of the angle and the mount is known exactly; the unknowns
  are the camera and one offset of the angle and of the mount.  No estimator has more,
  so a stated posterior 1-sigma below this bound is over-confident by construction.

The unknowns: the camera c = (log f, cx, cy, a small rotation of the camera (3), its
offset from the arm plane), and per group an angle theta (deg) and a mount position
(reach, height) m.  Derivatives are central differences of the generator's own
projection (``calibration.project_distorted``), independent of the estimator's code.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from vibrack.calibration import project_distorted
from vibrack.geometry.sequences import GenericRig
from vibrack.geometry.solver_config import DEFAULT_SOLVER_CONFIG, SolverConfig
from vibrack.geometry.synthetic import SyntheticFrame
from vibrack.rack import DEFAULT_RACK, RackDimensions, rot_z

KNOWLEDGE = ("holds", "motion")
_N_CAMERA = 7
#: central-difference steps: log f, px, px, rad (3), m; theta deg; m (2)
_CAMERA_STEP = np.array([1e-5, 1e-3, 1e-3, 1e-6, 1e-6, 1e-6, 1e-5])
_THETA_STEP_DEG, _MOUNT_STEP_M = 1e-4, 1e-5


def mount_position_m(rig: GenericRig, frame: SyntheticFrame, dims: RackDimensions) -> np.ndarray:
    """(reach, height) m of a frame's mount pin in the arm plane, from its true pose."""
    origin = rig.R_wc @ frame.t + rig.position
    return np.array([origin[0], origin[2] + dims.ref_height_m])


def keypoints_px(
    rig: GenericRig,
    camera: np.ndarray,
    theta_deg: float,
    mount_m: np.ndarray,
    dims: RackDimensions = DEFAULT_RACK,
) -> np.ndarray:
    """(10, 2) pixels of the rack at ``theta_deg`` with its mount at (reach, height)
    ``mount_m``, seen by the rig's camera perturbed by ``camera`` (7,): (log f change,
    cx, cy change px, rotation vector rad, offset from the arm plane m)."""
    f = rig.camera.focal_px * np.exp(camera[0])
    K = np.array([[f, 0.0, rig.camera.cx + camera[1]], [0.0, f, rig.camera.cy + camera[2]],
                  [0.0, 0.0, 1.0]])  # fmt: skip
    R_wc = rig.R_wc @ Rotation.from_rotvec(camera[3:6]).as_matrix()
    position = rig.position + np.array([0.0, camera[6], 0.0])
    R = R_wc.T @ rot_z(-np.pi / 2 + np.deg2rad(theta_deg))
    t = R_wc.T @ (np.array([mount_m[0], 0.0, mount_m[1] - dims.ref_height_m]) - position)
    X = dims.keypoints_rack(theta_deg) @ R.T + t
    return project_distorted(X, K, rig.spec.lens)[0]


def _groups(values: list[np.ndarray]) -> np.ndarray:
    """Group index of each frame: a new group wherever the value changes."""
    ids = [0]
    for earlier, v in zip(values[:-1], values[1:], strict=True):
        changed = not np.allclose(v, earlier, rtol=0.0, atol=1e-9)
        ids.append(ids[-1] + int(changed))
    return np.array(ids[: len(values)], dtype=int)


def _prior_information(rig: GenericRig, config: SolverConfig) -> np.ndarray:
    """(7,) the estimator's initial Gaussian priors on the camera, as information."""
    pp = config.principal_point_sigma * rig.W
    sig = [config.log_focal_sigma, pp, pp] + [config.mount_rotation_sigma_rad] * 3
    return 1.0 / np.square(sig + [config.arm_plane_sigma_m])


def causal_theta_bound_deg(
    rig: GenericRig,
    frames: list[SyntheticFrame],
    noise_px: float,
    knowledge: str = "holds",
    config: SolverConfig = DEFAULT_SOLVER_CONFIG,
    dims: RackDimensions = DEFAULT_RACK,
) -> np.ndarray:
    """(N,) the 1-sigma bound (deg) on each frame's rack angle from frames 0..i
    (module docstring); ``knowledge`` is ``"holds"`` or ``"motion"``."""
    if knowledge not in KNOWLEDGE:
        raise ValueError(f"knowledge={knowledge!r}: give one of {', '.join(KNOWLEDGE)}")
    if noise_px <= 0:
        raise ValueError(f"noise_px={noise_px}: the bound needs keypoint noise above 0")
    thetas = [np.array([fr.angle_deg]) for fr in frames]
    mounts = [mount_position_m(rig, fr, dims) for fr in frames]
    if knowledge == "holds":
        theta_id, mount_id = _groups(thetas), _groups(mounts)
    else:
        theta_id = mount_id = np.zeros(len(frames), dtype=int)
    n_theta = int(theta_id.max()) + 1
    size = _N_CAMERA + n_theta + 2 * (int(mount_id.max()) + 1)
    info = np.zeros((size, size))
    info[range(_N_CAMERA), range(_N_CAMERA)] = _prior_information(rig, config)
    zero = np.zeros(_N_CAMERA)
    out = np.empty(len(frames))
    for i, fr in enumerate(frames):
        used = fr.obs.confidence > 0
        used &= ~np.asarray(fr.obs.extra.get("outliers", [False] * 10), bool)
        theta, mount = fr.angle_deg, mounts[i]

        def px(camera=zero, d_theta=0.0, d_mount=(0.0, 0.0), theta=theta, mount=mount, used=used):
            uv = keypoints_px(rig, camera, theta + d_theta, mount + np.asarray(d_mount), dims)
            return uv[used].ravel()

        J = np.zeros((2 * int(used.sum()), size))
        for k in range(_N_CAMERA):
            step = np.zeros(_N_CAMERA)
            step[k] = _CAMERA_STEP[k]
            J[:, k] = (px(zero + step) - px(zero - step)) / (2 * step[k])
        h = _THETA_STEP_DEG
        J[:, _N_CAMERA + theta_id[i]] = (px(d_theta=h) - px(d_theta=-h)) / (2 * h)
        m_col = _N_CAMERA + n_theta + 2 * mount_id[i]
        for k in range(2):
            dm = np.zeros(2)
            dm[k] = _MOUNT_STEP_M
            J[:, m_col + k] = (px(d_mount=dm) - px(d_mount=-dm)) / (2 * _MOUNT_STEP_M)
        info += J.T @ J / noise_px**2
        seen_so_far = np.r_[np.arange(_N_CAMERA + theta_id[i] + 1),
                            _N_CAMERA + n_theta + np.arange(2 * mount_id[i] + 2)]  # fmt: skip
        sub = info[np.ix_(seen_so_far, seen_so_far)]
        unit = np.zeros(len(seen_so_far))
        unit[_N_CAMERA + theta_id[i]] = 1.0
        out[i] = float(np.sqrt(np.linalg.solve(sub, unit)[_N_CAMERA + theta_id[i]]))
    return out


#: E|e| of a Gaussian error of 1-sigma s is s * sqrt(2 / pi)
MEAN_ABS_PER_SIGMA = float(np.sqrt(2.0 / np.pi))

__all__ = ["KNOWLEDGE", "MEAN_ABS_PER_SIGMA", "causal_theta_bound_deg", "keypoints_px",
           "mount_position_m"]  # fmt: skip
