"""Pseudo-labels from a site's own video: the frames the solver is sure of, as labels.

A site has hours of its camera's video and no labels.  The fused solver knows when it
is sure: once its camera is known, a frame answered with a small σ_θ and a small
reprojection error is one where a rigid rack of the known size, seen by that camera,
explains the detected keypoints.  The label of such a frame is **the solver's
reprojection of the fitted rack** (``AngleResult.fitted_keypoints_px``), not the
detector's raw points: the fit averages the ten points' errors away and puts a
misdetected point where the rack's shape says it is, which is what a retrained detector
should learn.

Each kept frame gives: the image, the detector's box, the ten reprojected points with
v = 2 where the detector saw the junction (its confidence after the visibility stage at
least ``seen_conf`` and not an outlier of the fit), v = 1 (labelled, hidden) where not,
and v = 0 for points outside the frame.  Kept frames are at least ``min_gap_s`` apart
(neighbouring frames of a video are near copies).  Written as a COCO keypoints file,
so ``vibrack adapt --coco`` takes it as it takes hand labels.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from vibrack.rack import NUM_KEYPOINTS


@dataclass(frozen=True)
class PseudoLabelConfig:
    """When a frame's answer is trusted as a label.

    ``max_angle_std_deg``: the answer's 1-σ at most this; ``max_rms_px``: the fitted
    rack's reprojection RMS over the points it kept at most this (pixels);
    ``min_fused_frames``: the camera estimated from at least this many frames;
    ``min_gap_s``: kept frames at least this far apart (seconds of video);
    ``seen_conf``: a point's confidence (after the visibility stage) from which it
    counts as seen; ``fps``: frames a second of video read (the site rate)."""

    max_angle_std_deg: float = 1.0
    max_rms_px: float = 2.0
    min_fused_frames: int = 12
    min_gap_s: float = 1.0
    seen_conf: float = 0.5
    fps: float = 2.0

    def __post_init__(self) -> None:
        for name in ("max_angle_std_deg", "max_rms_px", "fps"):
            if not getattr(self, name) > 0:
                raise ValueError(
                    f"pseudo-labels {name}={getattr(self, name)}: give a positive number"
                )


def why_not(est, cfg: PseudoLabelConfig) -> str | None:
    """None when the estimate ``est`` (a ``FrameEstimate``) makes a label, else the
    reason it does not (a short code)."""
    r = est.result
    if not r.ok:
        return f"refused:{r.reason}"
    if est.box_xyxy is None or r.fitted_keypoints_px is None:
        return "no_fit"
    if (r.fused_frames or 0) < cfg.min_fused_frames:
        return "camera_not_yet_known"
    if r.angle_std_deg is None or r.angle_std_deg > cfg.max_angle_std_deg:
        return "angle_too_uncertain"
    if r.rms_px is None or r.rms_px > cfg.max_rms_px:
        return "reprojection_too_large"
    return None


def label_of(est, width: int, height: int, cfg: PseudoLabelConfig) -> np.ndarray:
    """(10, 3) keypoints (x, y, v) of a trusted estimate (see the module docstring)."""
    xy = np.asarray(est.result.fitted_keypoints_px, float)
    conf = est.keypoints[:, 2] if est.keypoints is not None else np.zeros(NUM_KEYPOINTS)
    outliers = {k - 1 for k in (est.result.outlier_keypoints or [])}
    seen = np.array([conf[j] >= cfg.seen_conf and j not in outliers for j in range(NUM_KEYPOINTS)])
    inside = np.all(np.isfinite(xy), axis=1) & (xy[:, 0] >= 0) & (xy[:, 1] >= 0)
    inside &= (xy[:, 0] <= width - 1) & (xy[:, 1] <= height - 1)
    v = np.where(inside, np.where(seen, 2, 1), 0)
    return np.column_stack([np.where(inside[:, None], xy, 0.0), v])


def pseudo_label_video(
    source: str,
    out: Path,
    weights: Path,
    refiner,
    cfg: PseudoLabelConfig = PseudoLabelConfig(),
    placement=None,
    calibration=None,
    progress: Callable[[int], None] | None = None,
    looks: Path | None = None,
) -> dict:
    """Run the deployed pipeline over ``source`` (video, image folder, stream) and write
    the trusted frames to ``out/images/*.jpg`` with ``out/annotations.json`` (COCO).

    Returns {"frames" (read at the site rate), "labelled", "skipped": {reason: n}}.
    ``progress(frames so far)`` is called after each frame.  ``looks``: the all-looks
    detector's folder, chosen beside ``weights`` per camera as every command does
    (``pipeline.detector_choice``); the labels are the solver's reprojections either
    way."""
    from vibrack.datasets.coco import CocoWriter
    from vibrack.pipeline import AnglePipeline, run_pipeline_frames
    from vibrack.pipeline.detector_choice import site_keypoints
    from vibrack.pipeline.sources import open_source

    out = Path(out)
    (out / "images").mkdir(parents=True, exist_ok=True)
    src = open_source(str(source), cfg.fps)
    pipe = AnglePipeline(
        site_keypoints(weights, refiner, looks),
        sequence=str(source),
        placement=placement,
        calibration=calibration,
    )
    coco, skipped = CocoWriter(), Counter()
    frames, last_t = 0, -np.inf
    stem = Path(str(source)).stem or "video"
    for est, frame in run_pipeline_frames(src, pipe, cfg.fps):
        frames += 1
        reason = why_not(est, cfg)
        if reason is None and est.t_s - last_t < cfg.min_gap_s:
            reason = "too_close_to_the_last_label"
        if reason is None:
            H, W = frame.image.shape[:2]
            name = f"{stem}_{est.index:06d}.jpg"
            cv2.imwrite(str(out / "images" / name), frame.image, [cv2.IMWRITE_JPEG_QUALITY, 95])
            coco.add(f"images/{name}", W, H, est.box_xyxy, label_of(est, W, H, cfg))
            last_t = est.t_s
        else:
            skipped[reason] += 1
        if progress is not None:
            progress(frames)
    coco.write(out / "annotations.json")
    return {"frames": frames, "labelled": len(coco.images), "skipped": dict(skipped)}
