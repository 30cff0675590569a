"""Patches around keypoints: what every patch network (refiner stages, visibility stage)
sees, and the ONNX Runtime session it runs in.

A patch is a square of side S = fraction x the rack box's larger side (image pixels),
centred on a keypoint estimate and resampled to PATCH_PX x PATCH_PX.  Pixel
coordinates as in RACK_GEOMETRY.md (origin at the centre of the top-left pixel).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from vibrack.detect.onnx_detector import DetectorError, open_session

#: side of the refiner's input (pixels)
PATCH_PX = 64
#: patch side in the image as a fraction of the rack box's larger side
PATCH_FRACTION = 0.32
#: points with a lower pose-model confidence are left where they are
MIN_CONFIDENCE = 0.05
#: the ONNX metadata key of a stage's patch fraction
PATCH_FRACTION_KEY = "patch_fraction"


def patch_side_px(box_xyxy: np.ndarray, fraction: float = PATCH_FRACTION) -> float:
    """Patch side in image pixels for a rack box (4,) xyxy: ``fraction`` of its larger
    side (a stage's own, ``KeypointRefiner.patch_fraction``), at least 16 px."""
    x0, y0, x1, y1 = box_xyxy
    return max(fraction * max(x1 - x0, y1 - y0), 16.0)


def cut_patches(image: np.ndarray, centres_xy: np.ndarray, side_px: float) -> np.ndarray:
    """Square patches (n, PATCH_PX, PATCH_PX, 3) uint8 centred on ``centres_xy`` (n, 2).

    One affine warp per patch mapping pixel centres onto pixel centres, so that patch
    pixel (PATCH_PX - 1) / 2 is exactly the centre; outside the image is grey (114).
    """
    s = PATCH_PX / side_px
    out = np.empty((len(centres_xy), PATCH_PX, PATCH_PX, 3), np.uint8)
    for i, (cx, cy) in enumerate(centres_xy):
        # u = (x - cx) * s + (PATCH_PX - 1) / 2
        M = np.array([[s, 0, (PATCH_PX - 1) / 2 - cx * s], [0, s, (PATCH_PX - 1) / 2 - cy * s]])
        out[i] = cv2.warpAffine(
            image, M, (PATCH_PX, PATCH_PX), flags=cv2.INTER_LINEAR, borderValue=(114, 114, 114)
        )
    return out


def to_blob(patches_bgr: np.ndarray) -> np.ndarray:
    """(n, P, P, 3) uint8 BGR -> (n, 3, P, P) float32 RGB in [0, 1] (the model's input)."""
    return (
        np.ascontiguousarray(patches_bgr[..., ::-1].transpose(0, 3, 1, 2), dtype=np.float32) / 255.0
    )


#: each refiner stage's ONNX Runtime intra-op threads.  One: a stage's run is 20 patches
#: of 64 px (10 for the visibility stage); on 2 cores a second thread took 0.4-2.2 ms off
#: a stage's wall time for 0.3-1.6 ms more CPU (``benchmarks/bench_models.py --threads
#: 1,2``), and the pipeline runs the refiner on one core while the pose model runs on the
#: other (docs/experiments/run-time-modes.md)
REFINER_THREADS = 1


def open_refiner_session(path: Path, threads: int = REFINER_THREADS):
    """An ONNX Runtime session on a stage file, its threads sleeping between runs.

    Raises:
        DetectorError: the file is missing.
    """
    if not Path(path).is_file():
        raise DetectorError(
            "invalid_input",
            f"{path}: no such refiner model (train one with vibrack train-refiner)",
        )
    # a refiner whose pool spin-waits after a run fights the pose model's threads and
    # the Python code for the cores (a frame took about twice as long with 2 spinning
    # refiner threads as with one, 2-core machine), so its threads sleep between runs,
    # as the pose model's do (onnx_detector.POSE_SPINNING)
    return open_session(path, threads, spinning=False)
