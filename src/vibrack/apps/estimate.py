"""``vibrack estimate``: a source through the pipeline, written as JSON lines.

Output, one object per line: ``{"type": "frame", "frame", "t", "status", "angle_deg",
"reason", "focal_px", "principal_point", ..., "filtered_deg", "racks_in_view",
"detector_mode" (with ``@looks`` where the all-looks detector answered), "keypoints", "box_xyxy"}`` for every processed frame, then
``{"type": "second", "second", "angle_deg", "filtered_deg", "frames", "resultant"}`` for
every second (the paper's per-second mean, and the mean of the 1-euro-filtered frames),
then ``{"type": "summary", ...}``.  A failed frame's ``filtered_deg`` is the last
filtered angle carried while the rack was held (at most 2 s, ``track.smoothing``
MAX_CARRY_S), else null.  With ``annotate``, a video of the processed frames
with the keypoints, the edges extended towards their vanishing points and the angle.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import cv2
import numpy as np
from rich.progress import Progress

from vibrack.camera import CameraPlacement
from vibrack.pipeline import (
    AnglePipeline,
    FrameEstimate,
    per_second,
    run_pipeline_frames,
)
from vibrack.pipeline.detector_choice import site_keypoints
from vibrack.pipeline.sources import open_source
from vibrack.rack import EDGE_GROUPS
from vibrack.viz.draw import RackAnnotator

VP_COLOURS = {"B": (60, 60, 255), "A": (60, 200, 60), "C": (255, 120, 40)}


def draw_estimate(image: np.ndarray, est: FrameEstimate) -> np.ndarray:
    """Keypoints, edges extended towards their VPs, and the angle, on a BGR frame."""
    out = image
    kp = est.keypoints
    if kp is not None:
        vis = np.column_stack([kp[:, :2], np.where(kp[:, 2] >= 0.3, 2, 0)])
        vps = est.result.vanishing_points or {}
        for name, edges in EDGE_GROUPS.items():
            v = vps.get(name)
            if v is None:
                continue
            v = np.asarray(v)
            for a, b in edges:
                if vis[a, 2] and vis[b, 2]:
                    p = vis[b, :2]
                    if abs(v[2]) > 1e-9:
                        target = v[:2] / v[2]
                    else:
                        target = p + v[:2] / np.linalg.norm(v[:2]) * 1e4
                    d = target - p
                    d = d / max(np.linalg.norm(d), 1e-9) * min(np.linalg.norm(d), 3000.0)
                    cv2.line(
                        out,
                        tuple(np.round(p).astype(int)),
                        tuple(np.round(p + d).astype(int)),
                        VP_COLOURS[name],
                        1,
                        cv2.LINE_AA,
                    )
        text = (
            f"theta {est.result.angle_deg:+.1f} deg (filtered {est.filtered_deg:+.1f})"
            if est.result.ok and est.filtered_deg is not None
            else f"no angle: {est.result.reason}"
        )
        out = RackAnnotator().annotate(out, vis, est.box_xyxy, f"t={est.t_s:.1f}s  {text}")
    else:
        out = RackAnnotator().annotate(out, np.zeros((10, 3)), None, f"t={est.t_s:.1f}s  no rack")
    return out


def estimate_source(
    source: str,
    weights: Path,
    fps: float | None,
    method: str,
    out: Path | None,
    annotate: Path | None,
    track: bool = True,
    refiner: Path | None = None,
    placement: CameraPlacement | None = None,
    calibration=None,
    config=None,
    looks: Path | None = None,
) -> dict:
    src = open_source(source, fps)
    pipe = AnglePipeline(
        site_keypoints(weights, refiner, looks, track=track),
        method=method,
        sequence=str(source),
        placement=placement,
        calibration=calibration,
        config=config,
    )
    fh = out.open("w") if out else sys.stdout
    writer = None
    estimates: list[FrameEstimate] = []
    t0 = time.perf_counter()
    try:
        with Progress(transient=True, disable=out is None) as progress:
            task = progress.add_task("estimating", total=None)
            for frame_est, frame in run_pipeline_frames(src, pipe, fps):
                estimates.append(frame_est)
                fh.write(json.dumps({"type": "frame", **frame_est.to_record()}) + "\n")
                if annotate is not None:
                    img = draw_estimate(frame.image.copy(), frame_est)
                    if writer is None:
                        h, w = img.shape[:2]
                        writer = cv2.VideoWriter(
                            str(annotate),
                            cv2.VideoWriter_fourcc(*"mp4v"),
                            fps or getattr(src, "fps", 2.0) or 2.0,
                            (w, h),
                        )
                    writer.write(img)
                progress.advance(task)
        seconds = per_second(estimates)
        for s in seconds:
            fh.write(json.dumps({"type": "second", **s.to_record()}) + "\n")
        elapsed = time.perf_counter() - t0
        summary = {
            "frames": len(estimates),
            "ok": sum(e.result.ok for e in estimates),
            "corrupt": src.stats.corrupt,
            "reopened": src.stats.reopened,
            "start_up_revised": pipe.hold.revised,  # a camera's first frames answered again
            "seconds": len(seconds),
            "fps": len(estimates) / elapsed if elapsed > 0 else float("nan"),
        }
        fh.write(json.dumps({"type": "summary", **summary}) + "\n")
        return summary
    finally:
        if writer is not None:
            writer.release()
        if out:
            fh.close()
