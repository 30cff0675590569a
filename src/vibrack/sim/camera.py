"""Cameras of the MuJoCo scene in the project's convention (RACK_GEOMETRY.md).

MuJoCo's camera frame has x right, y up and looks along -z; ours (OpenCV) has x
right, y down, z forward: R_ours = R_mujoco @ diag(1, -1, -1).  Intrinsics from the
vertical field of view: f = (H / 2) / tan(fovy / 2), c = (W / 2 - 0.5, H / 2 - 0.5)
(checked against the renderer by a test on a small sphere's centroid).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from vibrack.calibration import Lens, project_distorted
from vibrack.camera import Intrinsics

_FLIP = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class CameraPose:
    """A camera at one instant: intrinsics, R_wc (camera -> world, (3, 3)), centre (3,),
    and its lens (``sim.lens.Lens``; None: a pinhole)."""

    name: str
    width: int
    height: int
    intrinsics: Intrinsics
    R_wc: np.ndarray
    centre: np.ndarray
    lens: Lens | None = None

    def to_camera(self, X_world: np.ndarray) -> np.ndarray:
        """World points (n, 3) -> camera frame (n, 3), metres (z = depth along the axis)."""
        return (np.asarray(X_world) - self.centre) @ self.R_wc

    def project(self, X_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(pixels (n, 2), depth (n,)) of world points."""
        Xc = self.to_camera(X_world)
        if self.lens is not None and not self.lens.is_pinhole:
            return project_distorted(Xc, self.intrinsics.K, self.lens)
        z = Xc[:, 2]
        K = self.intrinsics.K
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = (Xc @ K.T)[:, :2] / z[:, None]
        return uv, z


def camera_pose(
    model: mujoco.MjModel, data: mujoco.MjData, name: str, width: int, height: int
) -> CameraPose:
    """The named camera's pose after ``mj_forward`` / ``mj_step``."""
    cid = model.camera(name).id
    R = data.cam_xmat[cid].reshape(3, 3) @ _FLIP
    return CameraPose(
        name=name,
        width=width,
        height=height,
        intrinsics=Intrinsics.from_fovy(width, height, float(model.cam_fovy[cid])),
        R_wc=R,
        centre=data.cam_xpos[cid].copy(),
    )
