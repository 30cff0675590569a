"""2-D keypoint labels with visibility, and the rack's box, from the rendered frame.

Visibility (COCO / Ultralytics convention): 2 = visible, 1 = in the image but
occluded, 0 = outside the image (or behind the camera).  A keypoint is a junction of
the frame and a rod, so the rendered surface in front of it is that rod or tube, up
to a rod radius closer: it counts as visible when any pixel of the 3 x 3 window
around its projection sees a surface no more than ``tolerance_m`` in front of it
(depth from the depth render, metres along the optical axis).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from vibrack.rack import NUM_KEYPOINTS
from vibrack.sim.camera import CameraPose

#: rod radius (0.075 m) plus margin: a surface closer than this in front is an occluder
OCCLUSION_TOLERANCE_M = 0.2


@dataclass
class FrameLabels:
    """Labels of one rack in one frame.

    Attributes:
        keypoints_2d: (10, 3) x, y pixels and visibility v in {0, 1, 2}.
        keypoints_3d_cam: (10, 3) camera frame, metres.
        box_xyxy: (4,) pixels, clipped to the image; None when the rack is not in view.
    """

    keypoints_2d: np.ndarray
    keypoints_3d_cam: np.ndarray
    box_xyxy: np.ndarray | None


def keypoints_world(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """The 10 keypoint sites, index order, world frame, (10, 3) metres."""
    return np.array([data.site_xpos[model.site(f"kp_{i + 1}").id] for i in range(NUM_KEYPOINTS)])


def rod_tips_world(model: mujoco.MjModel, data: mujoco.MjData, n_rods: int) -> np.ndarray:
    return np.array([data.site_xpos[model.site(f"rod_tip_{i}").id] for i in range(n_rods)])


def visibility(
    uv: np.ndarray,
    z: np.ndarray,
    depth: np.ndarray | None,
    width: int,
    height: int,
    tolerance_m: float = OCCLUSION_TOLERANCE_M,
) -> np.ndarray:
    """Visibility (n,) in {0, 1, 2} of points at pixels uv (n, 2) and depths z (n,)."""
    v = np.zeros(len(uv), dtype=int)
    inside = (z > 0) & np.all(np.isfinite(uv), axis=1)
    inside &= (
        (uv[:, 0] >= -0.5)
        & (uv[:, 0] <= width - 0.5)
        & (uv[:, 1] >= -0.5)
        & (uv[:, 1] <= height - 0.5)
    )
    for i in np.flatnonzero(inside):
        if depth is None:
            v[i] = 2
            continue
        c, r = int(round(uv[i, 0])), int(round(uv[i, 1]))
        window = depth[max(r - 1, 0) : r + 2, max(c - 1, 0) : c + 2]
        v[i] = 2 if np.max(window) >= z[i] - tolerance_m else 1
    return v


def label_rack(
    pose: CameraPose, kp_world: np.ndarray, extent_world: np.ndarray, depth: np.ndarray | None
) -> FrameLabels:
    """Keypoints with visibility and the box of the rack's projected extent.

    Args:
        pose: the camera.
        kp_world: (10, 3) keypoints, world frame.
        extent_world: (m, 3) further points of the rack's geometry (rod tips...) that the
            box must enclose.
        depth: (H, W) depth render of the same frame, or None (no occlusion test).
    """
    uv, z = pose.project(kp_world)
    v = visibility(uv, z, depth, pose.width, pose.height)
    kp2d = np.column_stack([np.where(v[:, None] > 0, uv, 0.0), v])
    ext_uv, ext_z = pose.project(np.vstack([kp_world, extent_world]))
    front = ext_z > 0
    box = None
    if front.sum() >= 2 and np.any(v > 0):
        lo = np.clip(ext_uv[front].min(axis=0), 0, [pose.width - 1, pose.height - 1])
        hi = np.clip(ext_uv[front].max(axis=0), 0, [pose.width - 1, pose.height - 1])
        if np.all(hi - lo > 1):
            box = np.concatenate([lo, hi])
    return FrameLabels(kp2d, pose.to_camera(kp_world), box)
