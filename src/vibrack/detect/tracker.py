"""Track-and-crop detection: the pose model runs on a square crop around the rack's
last box, so the rack fills the model's input (more pixels per keypoint for the same
input size, hence the same speed).  Without a track (first frame, lost rack) it runs on
the whole frame.  Crops follow ``vibrack.datasets.crops`` (the training data's recipe).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from vibrack.datasets.crops import CROP_SCALE, cut, from_crop, square_crop
from vibrack.detect.onnx_detector import OnnxRackDetector, RackDetection

#: lose the track after this many frames without a rack
MAX_MISSES = 2


class TrackState(NamedTuple):
    """What a further look at a frame needs of the track as that frame's ``detect`` left
    it: the rack's box (4,) xyxy pixels or None, the frames missed since, and the crop
    (4,) the rack came from (None: the whole frame).  Kept per frame, so that a frame is
    looked at again as it was seen even after the next frames were detected
    (``vibrack.pipeline``: detection runs a frame ahead of the solver)."""

    box: np.ndarray | None
    misses: int
    region: np.ndarray | None


class TrackedRackDetector:
    """Wraps an :class:`OnnxRackDetector`; call :meth:`detect` on consecutive frames."""

    def __init__(self, detector: OnnxRackDetector, crop_scale: float = float(np.mean(CROP_SCALE))):
        self.detector = detector
        self.crop_scale = crop_scale
        self.box: np.ndarray | None = None
        self.misses = 0
        self.last_mode = "full"
        self.last_region: np.ndarray | None = None  # the crop the last rack came from

    @property
    def size(self) -> int:
        """The pose model's input side (pixels)."""
        return self.detector.size

    def reset(self) -> None:
        self.box, self.misses = None, 0

    def detect(self, image_bgr: np.ndarray) -> RackDetection | None:
        """The rack of this frame (keypoints in full-image pixels), or None."""
        det = None
        if self.box is not None:
            region = square_crop(self.box, self.crop_scale)
            det = self._in_region(self.detector.detect, image_bgr, region)
            if det is not None:
                self.last_mode, self.last_region = "crop", region
        if det is None:
            det = self.detector.detect(image_bgr)
            self.last_mode, self.last_region = "full", None
        if det is None:
            self.misses += 1
            if self.misses > MAX_MISSES:
                self.reset()
            return None
        self.box, self.misses = det.box_xyxy.copy(), 0
        return det

    def track_state(self) -> TrackState:
        """The track as the last :meth:`detect` left it (copies)."""
        box = None if self.box is None else self.box.copy()
        region = None if self.last_region is None else self.last_region.copy()
        return TrackState(box, self.misses, region)

    def detect_recropped(
        self,
        image_bgr: np.ndarray,
        crop_scale: float,
        mirrored: bool = False,
        state: TrackState | None = None,
    ) -> RackDetection | None:
        """A frame looked at again through a square crop ``crop_scale`` times the side of
        the rack's box as that frame's detect left it (``state``, default the last
        frame's), mirrored or not; the track is left as it is.  None without a box (no
        rack seen in that frame)."""
        state = state or self.track_state()
        if state.box is None or state.misses:
            return None
        look = self.detector.detect_mirrored if mirrored else self.detector.detect
        return self._in_region(look, image_bgr, square_crop(state.box, crop_scale))

    def detect_mirrored(
        self, image_bgr: np.ndarray, state: TrackState | None = None
    ) -> RackDetection | None:
        """A frame's input looked at again mirrored (the same crop as that frame's
        detect, ``state``, default the last frame's; or the whole frame); the track is
        left as it is."""
        region = (state or self.track_state()).region
        if region is None:
            return self.detector.detect_mirrored(image_bgr)
        return self._in_region(self.detector.detect_mirrored, image_bgr, region)

    def _in_region(self, look, image_bgr: np.ndarray, region: np.ndarray) -> RackDetection | None:
        """``look`` (the model's detect or detect_mirrored) on the square ``region`` of the
        image resampled to the model's input, its box and keypoints mapped back to image
        pixels."""
        size = self.detector.size
        det = look(cut(image_bgr, region, size))
        if det is not None:
            det.box_xyxy = from_crop(det.box_xyxy.reshape(2, 2), region, size).reshape(-1)
            det.keypoints[:, :2] = from_crop(det.keypoints[:, :2], region, size)
        return det
