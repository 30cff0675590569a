"""The run-time detector as every caller builds it: pose model (ONNX Runtime), optional
track-and-crop, optional keypoint refiner.  One place, so the CLI, the demo, the
evaluation, the benchmark and the vehicle terminal all run the same detector.

The shipped defaults are ``weights/rack_pose.onnx`` and ``weights/rack_refine.onnx``;
``refiner=None`` turns refinement off (the ablation, or a user's own pose model whose
keypoints the shipped refiner was not trained on).
"""

from __future__ import annotations

from pathlib import Path

from vibrack.detect.onnx_detector import OnnxRackDetector
from vibrack.detect.refine import KeypointRefiner, RefinedRackDetector
from vibrack.detect.tracker import TrackedRackDetector

WEIGHTS_DIR = Path(__file__).resolve().parents[3] / "weights"
DEFAULT_WEIGHTS = WEIGHTS_DIR / "rack_pose.onnx"
DEFAULT_REFINER = WEIGHTS_DIR / "rack_refine.onnx"


def rack_detector(
    weights: str | Path = DEFAULT_WEIGHTS,
    refiner: str | Path | None = DEFAULT_REFINER,
    track: bool = True,
    threads: int = 2,
    conf: float = 0.25,
    mirror: bool = True,
):
    """A detector with ``detect(image_bgr) -> RackDetection | None`` and ``last_mode``.

    Raises:
        DetectorError: a model file that is missing or unusable (one line saying which).

    ``mirror``: the refiner's mirror averaging (``KeypointRefiner``); off is the ablation.
    """
    det = OnnxRackDetector(weights, conf=conf, threads=threads)
    out = TrackedRackDetector(det) if track else det
    if refiner is not None:
        out = RefinedRackDetector(out, KeypointRefiner(refiner, mirror=mirror))
    return out
