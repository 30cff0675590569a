"""Seeded synthetic rack observations: exact keypoints from a pinhole camera.

Used by the geometry benchmark, the tests and the geometry-only demo.  Two regimes:

* :func:`random_view`: one frame from an arbitrary viewpoint (distance 4-12 m,
  elevation 10-60 deg, any azimuth, random camera).
* :func:`cab_sequence`: a camera fixed on the cab watching vibration cycles: the mount
  moves in the arm plane (its axis stays fixed in the camera frame), the rack turns
  to a target angle, is lowered, held while vibrating, and raised (2 fps default).

World frame: x forward along the boom, y left, z up (metres).  The mount axis x_m is
-y (left to right seen from the cab), so the rack's near side (-y_r) faces the cab.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vibrack.geometry.camera import Intrinsics, project
from vibrack.keypoints import RackObservation
from vibrack.rack import DEFAULT_RACK, RackDimensions, rot_z

IMAGE_SIZES = ((640, 640), (1280, 720))


@dataclass
class SyntheticFrame:
    """One synthetic observation with its exact ground truth.

    Attributes:
        obs: the noisy observation handed to a solver.
        xy_true: (10, 2) exact keypoints, pixels.
        camera: exact intrinsics.
        angle_deg: exact rack angle in (-90, 90].
        R, t: exact rack -> camera pose (X_cam = R X_rack + t).
    """

    obs: RackObservation
    xy_true: np.ndarray
    camera: Intrinsics
    angle_deg: float
    R: np.ndarray
    t: np.ndarray


def random_camera(rng: np.random.Generator, pp_jitter: float = 0.01):
    """A random camera: (W, H, Intrinsics) with fovy 40-75 deg and the principal point
    off the image centre by N(0, pp_jitter * W) pixels per axis."""
    W, H = IMAGE_SIZES[rng.integers(len(IMAGE_SIZES))]
    cam = Intrinsics.from_fovy(W, H, float(rng.uniform(40.0, 75.0)))
    dx, dy = rng.normal(0.0, pp_jitter * W, size=2)
    return W, H, Intrinsics(cam.focal_px, cam.cx + dx, cam.cy + dy)


def look_at(position: np.ndarray, target: np.ndarray, roll_deg: float = 0.0) -> np.ndarray:
    """Camera -> world rotation (columns: camera x right, y down, z forward)."""
    fwd = target - position
    fwd = fwd / np.linalg.norm(fwd)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    down = np.cross(fwd, right)
    r = np.deg2rad(roll_deg)
    right, down = np.cos(r) * right + np.sin(r) * down, -np.sin(r) * right + np.cos(r) * down
    return np.column_stack([right, down, fwd])


def observe(
    rng: np.random.Generator,
    W: int,
    H: int,
    cam: Intrinsics,
    R_cr: np.ndarray,
    t_cr: np.ndarray,
    angle_deg: float,
    noise_px: float,
    dims: RackDimensions = DEFAULT_RACK,
    **meta,
) -> SyntheticFrame:
    """Project the rack, add N(0, noise_px) pixel noise; points outside the image or
    behind the camera get confidence 0."""
    X = dims.keypoints_rack(angle_deg) @ R_cr.T + t_cr
    xy = project(X, cam.K)
    noisy = xy + rng.normal(0.0, noise_px, size=xy.shape)
    inside = (X[:, 2] > 0) & np.all((noisy >= -0.5) & (noisy <= np.array([W, H]) - 0.5), axis=1)
    obs = RackObservation(
        xy=np.where(inside[:, None], noisy, 0.0),
        confidence=inside.astype(float),
        image_size=(W, H),
        **meta,
    )
    return SyntheticFrame(obs, xy, cam, float(angle_deg), R_cr, t_cr)


def random_view(
    rng: np.random.Generator, noise_px: float, dims: RackDimensions = DEFAULT_RACK, **meta
) -> SyntheticFrame:
    """One frame of the rack from an arbitrary viewpoint, all 10 points in the image."""
    while True:
        W, H, cam = random_camera(rng)
        theta = float(rng.uniform(-90.0, 90.0))
        mount_heading = rng.uniform(-np.pi, np.pi)
        R_wr = rot_z(mount_heading + np.deg2rad(theta))
        dist, elev, az = (
            rng.uniform(4, 12),
            np.deg2rad(rng.uniform(10, 60)),
            rng.uniform(-np.pi, np.pi),
        )
        centre = np.array([0.0, 0.0, -dims.height_m / 2])
        pos = centre + dist * np.array(
            [np.cos(elev) * np.cos(az), np.cos(elev) * np.sin(az), np.sin(elev)]
        )
        target = centre + rng.normal(0.0, 0.15 * dist * np.tan(np.deg2rad(20)), size=3)
        R_wc = look_at(pos, target, rng.normal(0.0, 3.0))
        frame = observe(
            rng,
            W,
            H,
            cam,
            R_wc.T @ R_wr,
            R_wc.T @ (np.zeros(3) - pos),
            theta,
            noise_px,
            dims,
            **meta,
        )
        if frame.obs.visible.all():
            return frame


@dataclass(frozen=True)
class CabRig:
    """A cab camera: its pose in the machine frame and its intrinsics."""

    W: int
    H: int
    camera: Intrinsics
    R_wc: np.ndarray
    position: np.ndarray

    @classmethod
    def random(cls, rng: np.random.Generator, dims: RackDimensions = DEFAULT_RACK) -> CabRig:
        """A random rig installed so that it sees the whole working envelope (the rack
        and mount at the nearest and farthest reach, raised and inserted)."""
        while True:
            W, H, cam = random_camera(rng)
            position = np.array(
                [rng.uniform(0.0, 1.0), -rng.uniform(0.8, 1.6), rng.uniform(2.4, 3.4)]
            )
            target = np.array(
                [rng.uniform(5.0, 7.5), rng.uniform(-0.3, 0.3), rng.uniform(0.3, 1.2)]
            )
            rig = cls(W, H, cam, look_at(position, target, rng.normal(0.0, 2.0)), position)
            if rig.sees_envelope(dims):
                return rig

    def sees_envelope(self, dims: RackDimensions = DEFAULT_RACK) -> bool:
        """True if all 10 keypoints are in the image at the corners of the envelope."""
        for reach in (4.5, 8.5):
            for height in (0.4, 2.5):
                for theta in (-85.0, 0.0, 85.0):
                    R_cr = self.R_wc.T @ rot_z(-np.pi / 2 + np.deg2rad(theta))
                    origin = np.array([reach, 0.0, height - dims.ref_height_m])
                    X = dims.keypoints_rack(theta) @ R_cr.T + self.R_wc.T @ (origin - self.position)
                    if np.any(X[:, 2] <= 0):
                        return False
                    xy = project(X, self.camera.K)
                    if np.any(xy < 0) or np.any(xy > np.array([self.W, self.H]) - 1):
                        return False
        return True


def cab_sequence(
    rng: np.random.Generator,
    n_frames: int,
    noise_px: float,
    fps: float = 2.0,
    dims: RackDimensions = DEFAULT_RACK,
    rig: CabRig | None = None,
    sequence: str = "cab",
    frame_fn=None,
) -> list[SyntheticFrame]:
    """Frames of a cab camera watching vibration cycles (see module docstring).

    Each cycle: move 4 s (mount travels in the arm plane at 2.5 m, the rack turns to
    a new target angle), lower 2 s, insert 2 s, vibrate 12-25 s (hold), pull out 2 s.
    ``frame_fn(rng, rig, theta, reach, height, noise_px, dims, sequence, t_s)`` makes each
    frame (default: the pinhole rig's; ``geometry.sequences`` passes its own).
    """
    frame_fn = frame_fn or _cab_frame
    rig = rig or CabRig.random(rng, dims)
    dt = 1.0 / fps
    frames: list[SyntheticFrame] = []
    theta, reach, height = 0.0, 6.0, 2.5
    t_now = 0.0
    while len(frames) < n_frames:
        theta_next = float(rng.uniform(-85.0, 85.0))
        reach_next = float(rng.uniform(4.5, 8.5))
        surface = float(rng.uniform(1.3, 1.7))  # mount height with the rods on the surface
        hold = float(rng.uniform(12.0, 25.0))
        plan = [(4.0, "move"), (2.0, "stop"), (2.0, "insert"), (hold, "vibrate"), (2.0, "pull_out")]
        start = (theta, reach, height)
        for duration, phase in plan:
            for k in range(max(int(round(duration * fps)), 1)):
                s = (k + 1) / max(duration * fps, 1)
                if phase == "move":
                    w = 0.5 - 0.5 * np.cos(np.pi * s)  # smooth start and stop
                    theta = start[0] + w * (theta_next - start[0])
                    reach = start[1] + w * (reach_next - start[1])
                    height = 2.5
                elif phase == "insert":
                    height = surface - 0.9 * s
                elif phase == "pull_out":
                    height = surface - 0.9 + (2.5 - surface + 0.9) * s
                else:
                    height = height if phase == "vibrate" else surface
                frames.append(
                    frame_fn(rng, rig, theta, reach, height, noise_px, dims, sequence, t_now)
                )
                t_now += dt
                if len(frames) >= n_frames:
                    return frames
        theta = theta_next
    return frames


def _cab_frame(rng, rig: CabRig, theta, reach, mount_height, noise_px, dims, sequence, t_s):
    mount_heading = -np.pi / 2  # x_m = -y_world
    R_wr = rot_z(mount_heading + np.deg2rad(theta))
    origin = np.array([reach, 0.0, mount_height - dims.ref_height_m])
    R_cr = rig.R_wc.T @ R_wr
    t = rig.R_wc.T @ (origin - rig.position)
    return observe(
        rng,
        rig.W,
        rig.H,
        rig.camera,
        R_cr,
        t,
        theta,
        noise_px,
        dims,
        sequence=sequence,
        t=round(t_s, 6),
    )
