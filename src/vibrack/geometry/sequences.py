"""A generic generator of cab-camera keypoint sequences, independent of the simulator,
for the solver's tests and benchmark: what a site's detector hands the geometry.

Beyond ``synthetic.cab_sequence`` (the rig and the vibration cycles it drives): the
camera left or right of the arm, a vertical field of view of 40-95 deg on a 4:3 or 16:9
sensor, a lens (OpenCV radial-tangential, ``vibrack.calibration.Lens``), Gaussian
keypoint noise, gross outliers (a point 20-80 px off, as a detector's wrong rod), and
occlusion (a frame loses up to two points to a person or the boom), and, where asked,
the arm's inclinometer reading of the mount's reach and height (``RackObservation.arm_m``,
Gaussian error, drawn from a stream of its own so the keypoints are those of the same
seed without it). The rack holds while vibrating and turns between insertions. Ground
truth per frame: the exact angle,
pose, camera and pixels (``SyntheticFrame``); ``outliers`` marks the corrupted points.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vibrack.calibration import Lens, project_distorted
from vibrack.geometry.camera import Intrinsics
from vibrack.geometry.synthetic import CabRig, SyntheticFrame, cab_sequence, look_at
from vibrack.keypoints import RackObservation
from vibrack.rack import DEFAULT_RACK, RackDimensions, rot_z

SENSORS = ((640, 480), (1280, 720))


@dataclass(frozen=True)
class SequenceSpec:
    """How a generated sequence is corrupted (units in the names)."""

    noise_px: float = 1.0
    outlier_rate: float = 0.0  # share of points displaced 20-80 px
    occlusion_rate: float = 0.1  # share of frames losing 1-2 points
    lens: Lens = field(default_factory=Lens)
    fovy_deg: tuple[float, float] = (40.0, 95.0)
    side: str | None = None  # "left", "right" of the arm, or None: either
    arm_sigma_m: float | None = None  # the arm sensors' error of reach and height; None: none
    arm_gain: float = 1.0  # the readings' scale (a machine geometry fitted a few % wrong)
    arm_lag_s: float = 0.0  # how long before its frame a reading was taken (at most 1/fps)


@dataclass(frozen=True)
class GenericRig(CabRig):
    """A cab rig with a lens and a side; ``spec`` corrupts its observations."""

    spec: SequenceSpec = SequenceSpec()

    @classmethod
    def draw(
        cls, rng: np.random.Generator, spec: SequenceSpec, dims: RackDimensions = DEFAULT_RACK
    ) -> GenericRig:
        """A rig that sees the whole working envelope (as ``CabRig.random``)."""
        side = spec.side or ("left" if rng.random() < 0.5 else "right")
        sign = 1.0 if side == "left" else -1.0
        for _ in range(1000):
            W, H = SENSORS[int(rng.integers(len(SENSORS)))]
            cam = Intrinsics.from_fovy(W, H, float(rng.uniform(*spec.fovy_deg)))
            cam = Intrinsics(
                cam.focal_px, cam.cx + rng.normal(0, 0.01 * W), cam.cy + rng.normal(0, 0.01 * W)
            )
            position = np.array(
                [rng.uniform(0.0, 1.0), sign * rng.uniform(0.8, 1.6), rng.uniform(2.4, 3.4)]
            )
            target = np.array(
                [rng.uniform(5.0, 7.5), rng.uniform(-0.3, 0.3), rng.uniform(0.3, 1.2)]
            )
            rig = cls(W, H, cam, look_at(position, target, rng.normal(0.0, 2.0)), position, spec)
            if rig.sees_envelope(dims):
                return rig
        raise ValueError("no rig of this field of view sees the working envelope")


def _frame(
    rng, rig: GenericRig, theta, reach, mount_height, noise_px, dims, sequence, t_s
) -> SyntheticFrame:
    spec = rig.spec
    R_cr = rig.R_wc.T @ rot_z(-np.pi / 2 + np.deg2rad(theta))
    t = rig.R_wc.T @ (np.array([reach, 0.0, mount_height - dims.ref_height_m]) - rig.position)
    X = dims.keypoints_rack(theta) @ R_cr.T + t
    xy, _ = project_distorted(X, rig.camera.K, spec.lens)
    noisy = xy + rng.normal(0.0, noise_px, xy.shape)
    outliers = rng.random(len(xy)) < spec.outlier_rate
    angle = rng.uniform(0, 2 * np.pi, len(xy))
    jump = rng.uniform(20, 80, len(xy))[:, None] * np.column_stack([np.cos(angle), np.sin(angle)])
    noisy = np.where(outliers[:, None], noisy + jump, noisy)
    seen = (X[:, 2] > 0) & np.all(
        (noisy >= -0.5) & (noisy <= np.array([rig.W, rig.H]) - 0.5), axis=1
    )
    if rng.random() < spec.occlusion_rate:
        seen[rng.choice(len(xy), size=int(rng.integers(1, 3)), replace=False)] = False
    obs = RackObservation(np.where(seen[:, None], noisy, 0.0), seen.astype(float), (rig.W, rig.H),
                          sequence=sequence, t=round(t_s, 6), extra={"outliers": (outliers & seen).tolist()})  # fmt: skip
    return SyntheticFrame(obs, xy, rig.camera, float(theta), R_cr, t)


def generic_sequence(
    rng: np.random.Generator,
    n_frames: int,
    spec: SequenceSpec,
    sequence: str = "cam",
    fps: float = 2.0,
) -> tuple[GenericRig, list[SyntheticFrame]]:
    """(the rig, its frames): a camera of ``spec`` watching vibration cycles."""
    rig = GenericRig.draw(rng, spec)
    arm_rng = rng.spawn(1)[0]  # does not advance rng: the same keypoints with or without
    last = {}  # the previous frame's (reach, height)

    def frame(rng, rig, theta, reach, mount_height, *rest):
        out = _frame(rng, rig, theta, reach, mount_height, *rest)
        now = np.array([reach, mount_height])
        if spec.arm_sigma_m is not None:
            # a late reading: where the mount was arm_lag_s earlier, between the frames
            w = min(spec.arm_lag_s * fps, 1.0)
            truth = spec.arm_gain * ((1.0 - w) * now + w * last.get("pin", now))
            out.obs.arm_m = truth + arm_rng.normal(0.0, spec.arm_sigma_m, 2)
        last["pin"] = now
        return out

    frames = cab_sequence(
        rng, n_frames, spec.noise_px, fps=fps, rig=rig, sequence=sequence, frame_fn=frame
    )
    return rig, frames
