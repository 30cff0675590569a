"""A real lens on the simulated camera: OpenCV's radial-tangential or fisheye distortion
(``vibrack.calibration``'s two lens models).

The renderer is a pinhole. A frame from a distorted camera (intrinsics ``K``,
coefficients ``(k1, k2, p1, p2, k3)`` in normalised coordinates, OpenCV's order and
model) is made from a pinhole render of a wider field of view (``K_render``, same
image size): each output pixel is undistorted to its normalised ray and read from the
render there (``cv2.remap``). Labels are not warped: each keypoint is projected from
its 3-D position through ``K`` and the distortion (:func:`project_distorted`, the
model ``cv2.projectPoints`` implements), so they are exact whatever the image
interpolation does.

Barrel distortion (k1 < 0) pulls the frame's corners in: their rays lie farther out
than a pinhole of the same ``K`` would see, so the render's field of view is widened
until every output pixel's ray falls inside it (:func:`render_focal_px`).
"""

from __future__ import annotations

import cv2
import numpy as np

from vibrack.calibration import AnyLens
from vibrack.camera import Intrinsics


def _border_pixels(width: int, height: int, n: int = 64) -> np.ndarray:
    u = np.linspace(-0.5, width - 0.5, n)
    v = np.linspace(-0.5, height - 0.5, n)
    return np.vstack(
        [np.column_stack([u, np.full(n, -0.5)]), np.column_stack([u, np.full(n, height - 0.5)]),
         np.column_stack([np.full(n, -0.5), v]), np.column_stack([np.full(n, width - 0.5), v])]
    )  # fmt: skip


def render_focal_px(intr: Intrinsics, lens: AnyLens, width: int, height: int) -> float:
    """The pinhole render's focal length (px) that sees every ray of the distorted
    frame: ``intr``'s own for a pinhole or pincushion lens, shorter for barrel."""
    if lens.is_pinhole:
        return intr.focal_px
    border = _border_pixels(width, height)
    xd = (border - [intr.cx, intr.cy]) / intr.focal_px
    xu = lens.undistort(xd)
    # the render (same centre) must reach |xu| along each axis at the border
    half = np.array(
        [max(intr.cx + 0.5, width - 0.5 - intr.cx), max(intr.cy + 0.5, height - 0.5 - intr.cy)]
    )
    reach = np.max(np.abs(xu), axis=0)
    scale = np.min(half / np.maximum(reach * intr.focal_px, 1e-9))
    return float(intr.focal_px * min(1.0, scale * 0.995))


class LensWarp:
    """The remap of one camera: pinhole render (``K_render``) -> distorted frame (``K``).

    Built once per camera (the map is the costly part: one undistortion per pixel)."""

    def __init__(self, intr: Intrinsics, lens: AnyLens, width: int, height: int):
        self.intr, self.lens, self.width, self.height = intr, lens, width, height
        f_r = render_focal_px(intr, lens, width, height)
        self.render_intrinsics = Intrinsics(f_r, intr.cx, intr.cy)
        self._maps = None

    @property
    def render_fovy_deg(self) -> float:
        """The vertical field of view to render the pinhole at (the MuJoCo camera's)."""
        return float(np.rad2deg(2 * np.arctan((self.height / 2) / self.render_intrinsics.focal_px)))

    def maps(self) -> tuple[np.ndarray, np.ndarray]:
        if self._maps is None:
            u, v = np.meshgrid(
                np.arange(self.width, dtype=float), np.arange(self.height, dtype=float)
            )
            xd = (
                np.column_stack([u.ravel(), v.ravel()]) - [self.intr.cx, self.intr.cy]
            ) / self.intr.focal_px
            xu = self.lens.undistort(xd)
            r = self.render_intrinsics
            src = xu * r.focal_px + [r.cx, r.cy]
            self._maps = (
                src[:, 0].reshape(self.height, self.width).astype(np.float32),
                src[:, 1].reshape(self.height, self.width).astype(np.float32),
            )
        return self._maps

    def apply(self, image: np.ndarray) -> np.ndarray:
        """The distorted frame (H, W, C) from the pinhole render (H, W, C)."""
        if self.lens.is_pinhole:
            return image
        mx, my = self.maps()
        return cv2.remap(image, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
