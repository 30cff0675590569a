"""The run-time detector as every caller builds it: pose model (ONNX Runtime), optional
track-and-crop, optional keypoint refiner.  One place, so the CLI, the demo, the
evaluation, the benchmark and the vehicle terminal all run the same detector.

The shipped defaults are ``weights/rack_pose_int8.onnx`` (the pose model's 8-bit form,
``vibrack.detect.quantize``; the float one ``weights/rack_pose.onnx``: docs/detector.md)
and the two refiner stages
``weights/rack_refine.onnx`` (coarse) then ``weights/rack_refine_fine.onnx`` (fine;
``vibrack.detect.refine``, Stages), then the visibility stage
``weights/rack_visibility.onnx`` (``vibrack.detect.visibility``: which points are seen).  A refiner is given as one file, a sequence of files
run in order, or None: refinement off (the ablation, or a user's own pose model whose
keypoints the shipped refiner was not trained on).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from vibrack.detect.onnx_detector import POSE_SPINNING, OnnxRackDetector
from vibrack.detect.refine import (
    ITERATIONS,
    REFINER_THREADS,
    RefinedRackDetector,
    RefinerCascade,
)
from vibrack.detect.tracker import TrackedRackDetector

WEIGHTS_DIR = Path(__file__).resolve().parents[3] / "weights"
#: the pose model as ``vibrack export-model`` writes it (float)
FLOAT_WEIGHTS = WEIGHTS_DIR / "rack_pose.onnx"
#: the same trained model in 8 bits (quantize.py): about a third faster alone, the
#: pipeline 8-22 % faster on 2 cores, its held-out keypoint error within 0.02 px of the
#: float model's; over 20 fresh seeds one frame over 8 deg with each model
#: (docs/experiments/pose-model-8bit.md)
INT8_WEIGHTS = WEIGHTS_DIR / "rack_pose_int8.onnx"
#: the pose model the pipeline runs by default
DEFAULT_WEIGHTS = INT8_WEIGHTS
DEFAULT_REFINER: tuple[Path, ...] = (
    WEIGHTS_DIR / "rack_refine.onnx",
    WEIGHTS_DIR / "rack_refine_fine.onnx",
    WEIGHTS_DIR / "rack_visibility.onnx",
)

#: the all-looks detector run beside the default one and chosen per camera where its
#: keypoints fit the rack better (``vibrack.pipeline.detector_choice``; its README says
#: what it was trained on)
LOOKS_DIR = WEIGHTS_DIR / "looks"

#: the pose model's ONNX Runtime threads.  The pipeline runs the pose model a frame
#: ahead in a worker thread while the caller's thread refines the frame before and
#: solves it (``vibrack.pipeline.prefetch``): a core for each.  A second pose thread took 28 % off
#: the model's wall time alone for 13 % more CPU, which the other stage then lacks
#: (``benchmarks/bench_models.py --threads 1,2``); one thread for each model ran the
#: pipeline faster than two in 5 of 5 alternating rounds
#: (docs/experiments/run-time-modes.md; ``refine.REFINER_THREADS``).
POSE_THREADS = 1

#: how many refiner stages run with the pose model, a frame ahead of the rest and the
#: solver (``RefinedRackDetector.stages_in_locate``): none, as one gave no measured gain
#: (docs/experiments/run-time-modes.md)
REFINER_STAGES_IN_LOCATE = 0

#: a refiner as callers give it: one ONNX file, stage files in order, or None (off)
RefinerFiles = str | Path | Sequence[str | Path] | None


def refiner_stages(refiner: RefinerFiles) -> tuple[Path, ...]:
    """The stage files of a refiner given as one file, a sequence, or None (none)."""
    if refiner is None:
        return ()
    if isinstance(refiner, (str, Path)):
        return (Path(refiner),)
    return tuple(Path(p) for p in refiner)


def refiner_name(refiner: RefinerFiles) -> str:
    """``rack_refine.onnx + rack_refine_fine.onnx + ...``, or ``none`` (for reports)."""
    return " + ".join(p.name for p in refiner_stages(refiner)) or "none"


def load_refiner(
    refiner: RefinerFiles,
    mirror: bool = True,
    iterations: int = ITERATIONS,
    threads: int = REFINER_THREADS,
) -> RefinerCascade | None:
    """The refiner's stages loaded in order (``threads`` ONNX Runtime threads each), or
    None without any.

    Raises:
        DetectorError: a stage file that is missing or not a refiner.
    """
    stages = refiner_stages(refiner)
    if not stages:
        return None
    return RefinerCascade(stages, mirror=mirror, iterations=iterations, threads=threads)


def rack_detector(
    weights: str | Path = DEFAULT_WEIGHTS,
    refiner: RefinerFiles = DEFAULT_REFINER,
    track: bool = True,
    threads: int = POSE_THREADS,
    conf: float = 0.25,
    mirror: bool = True,
    pose_spinning: bool = POSE_SPINNING,
    refiner_threads: int = REFINER_THREADS,
    stages_in_locate: int = REFINER_STAGES_IN_LOCATE,
):
    """A detector with ``detect(image_bgr) -> RackDetection | None`` and ``last_mode``.

    Raises:
        DetectorError: a model file that is missing or unusable (one line saying which).

    ``mirror``: the refiner's mirror averaging (``KeypointRefiner``); off is the ablation.
    ``threads``: the pose model's ONNX Runtime threads (POSE_THREADS);
    ``refiner_threads`` each refiner stage's (``refine.REFINER_THREADS``).
    ``stages_in_locate``: the refiner stages run with the pose model
    (REFINER_STAGES_IN_LOCATE).
    ``pose_spinning``: the pose model's threads spin-wait after a run (POSE_SPINNING).
    """
    det = OnnxRackDetector(weights, conf=conf, threads=threads, spinning=pose_spinning)
    out = TrackedRackDetector(det) if track else det
    cascade = load_refiner(refiner, mirror=mirror, threads=refiner_threads)
    if cascade is not None:
        out = RefinedRackDetector(out, cascade, min(stages_in_locate, len(cascade.stages)))
    return out
