"""``vibrack evaluate-detector``: keypoint AP / AR / pixel error / size / latency of a model
on a data set's validation split (YOLO-pose labels), through the ONNX Runtime detector.

Weights: an ``.onnx`` file is used as it is; a ``.pt`` is exported to ONNX first (needs
Ultralytics).  Latency is the mean wall time of one ``detect`` call (letterbox,
inference, decoding, refinement) with the detector's thread count, after two warm-up
frames.  With a refiner, whole-frame scoring refines the detections scoring at least
``REFINE_MIN_SCORE`` (at most ``REFINE_MAX``; the rest, which barely move the AP, keep
the pose model's points: refining hundreds of near-zero candidates would only cost time).
"""

from __future__ import annotations

import time
from pathlib import Path

import cv2
import numpy as np
import yaml
from rich.progress import Progress

from vibrack.datasets.yolo import parse_label_line, sequence_of
from vibrack.detect.metrics import ImageResult, score_keypoints
from vibrack.detect.onnx_detector import DetectorError, OnnxRackDetector
from vibrack.detect.onnx_export import to_onnx
from vibrack.detect.refine import ITERATIONS, RefinedRackDetector
from vibrack.detect.runtime import load_refiner, refiner_name
from vibrack.detect.tracker import TrackedRackDetector

REFINE_MIN_SCORE = 0.1
REFINE_MAX = 5


def count_parameters(onnx_path: Path) -> int:
    """Parameters of an ONNX model: the elements of its weight initialisers."""
    import onnx

    model = onnx.load(str(onnx_path))
    return int(sum(np.prod(t.dims) for t in model.graph.initializer if len(t.dims) > 0))


def evaluate_detector(
    data_root: Path,
    weights: Path,
    imgsz: int = 640,
    threads: int = 2,
    quiet: bool = False,
    track: bool = False,
    refiner=None,
    refine_passes: int = ITERATIONS,
) -> dict:
    """Scores of ``weights`` on the validation split of the data set at ``data_root``.

    With ``track`` the images are taken as sequences (file names ``<sequence>_<frame>``
    in order) and run through the track-and-crop detector, which keeps one rack a frame.
    ``refiner``: keypoint refiner stage file(s) run after the pose model (``runtime.
    RefinerFiles``), each ``refine_passes`` times.
    """
    data_root = Path(data_root)
    spec_path = data_root / "data.yaml" if data_root.is_dir() else data_root
    if not spec_path.is_file():
        raise DetectorError(
            "invalid_input", f"{spec_path}: no data.yaml (make a data set with vibrack simulate)"
        )
    spec = yaml.safe_load(spec_path.read_text())
    root = Path(spec.get("path") or spec_path.parent)
    images = sorted((root / spec["val"]).glob("*.jpg"))
    if not images:
        raise DetectorError("invalid_input", f"{root / spec['val']}: no validation images")
    onnx_path = to_onnx(weights, imgsz)
    det = OnnxRackDetector(onnx_path, conf=0.001 if not track else 0.25, threads=threads)
    refine = load_refiner(refiner, iterations=refine_passes)
    tracker = TrackedRackDetector(det) if track else None
    if tracker is not None and refine is not None:
        tracker = RefinedRackDetector(tracker, refine)
    sequence = None
    results, latencies = [], []
    with Progress(disable=quiet) as progress:
        task = progress.add_task("evaluating", total=len(images))
        for k, img_path in enumerate(images):
            image = cv2.imread(str(img_path))
            if image is None:
                raise DetectorError("invalid_input", f"{img_path}: unreadable image")
            H, W = image.shape[:2]
            label = Path(str(img_path).replace("/images/", "/labels/")).with_suffix(".txt")
            gts = [
                parse_label_line(line, W, H)
                for line in label.read_text().splitlines()
                if line.strip()
            ]
            t0 = time.perf_counter()
            if tracker is None:
                raw = det.raw(image)
                if refine is not None:
                    top = np.argsort(-raw[:, 4])[:REFINE_MAX]
                    for i in top[raw[top, 4] >= REFINE_MIN_SCORE]:
                        kp = raw[i, 5:].reshape(10, 3)
                        raw[i, 5:] = refine.refine(image, kp, raw[i, :4]).ravel()
            else:
                seq = sequence_of(img_path.stem)
                if seq != sequence:
                    tracker.reset()
                    sequence = seq
                d = tracker.detect(image)
                raw = (
                    np.zeros((0, 35))
                    if d is None
                    else np.concatenate([d.box_xyxy, [d.score], d.keypoints.ravel()])[None]
                )
            if k >= 2:
                latencies.append(time.perf_counter() - t0)
            gt_kp = np.array([g[1] for g in gts]).reshape(-1, 10, 3)
            gt_area = np.array([(g[0][2] - g[0][0]) * (g[0][3] - g[0][1]) for g in gts])
            results.append(ImageResult(gt_kp, gt_area, raw[:, 5:].reshape(-1, 10, 3), raw[:, 4]))
            progress.advance(task)
    s = score_keypoints(results)
    return {
        "ap50": s.ap50,
        "ap50_95": s.ap50_95,
        "ar": s.ar,
        "kpt_err_px": s.kpt_err_px,
        "params_m": count_parameters(onnx_path) / 1e6,
        "size_mb": onnx_path.stat().st_size / 1e6,
        "latency_ms": 1e3 * float(np.mean(latencies)) if latencies else float("nan"),
        "images": len(images),
        "racks": s.ground_truth,
        "imgsz": det.size,
        "threads": threads,
        "mode": "track-and-crop" if track else "whole frame",
        "weights": str(weights),
        "refiner": None if refine is None else refiner_name(refiner),
        "refine_passes": refine_passes if refine is not None else 0,
    }


#: the fixed end-on frames: (insertion angle range, degrees; scenario seed), at 0.5 fps
#: so most frames are holds (seeds no training data set uses: weights/MODEL_CARD.md)
END_ON_SETS = (((75.0, 85.0), 4343), ((-85.0, -75.0), 4344))
#: a frame with a visible point farther off than this (pixels) counts as misplaced
FAR_OFF_PX = 15.0


def end_on_keypoint_errors(detector, frames_per_set: int = 30, mirrored: bool = False) -> dict:
    """A detector (``detect(image) -> RackDetection | None``) on simulated frames of the
    rack held end-on (|theta| 75-85 deg, where the near and far rods overlap).

    Returns {"frames", "mean_err_px" (mean over frames of the mean error of the visible,
    v = 2, points), "far_off_frames" (frames with no rack found or a visible point more
    than FAR_OFF_PX off)}.  With ``mirrored`` the detector's ``detect_mirrored`` second
    look at each frame is scored too ("mirrored_mean_err_px", "mirrored_far_off_frames")
    and "rescued_frames" counts the frames far off at the first look but not the second.
    Renders with MuJoCo (``vibrack.sim``).
    """
    from vibrack.pipeline.sources import SimulatorSource
    from vibrack.sim.scenario import Scenario

    looks = ("", "mirrored_") if mirrored else ("",)
    per_frame: dict[str, list[float]] = {k: [] for k in looks}
    far: dict[str, list[bool]] = {k: [] for k in looks}
    frames = 0
    for angle_range, seed in END_ON_SETS:
        sc = Scenario(
            seed=seed,
            frames=frames_per_set,
            fps=0.5,
            vibration={"random_angle_range_deg": angle_range},
        )
        for frame in SimulatorSource(sc):
            labels = frame.meta["sim"].labels
            if labels.box_xyxy is None:
                continue
            frames += 1
            gt = labels.keypoints_2d
            vis = gt[:, 2] == 2
            for look in looks:  # the first look before the second: it sets the crop
                det = (detector.detect_mirrored if look else detector.detect)(frame.image)
                if det is None:
                    far[look].append(True)
                    continue
                err = np.linalg.norm(det.keypoints[vis, :2] - gt[vis, :2], axis=1)
                per_frame[look].append(float(err.mean()))
                far[look].append(bool(err.max() > FAR_OFF_PX))
    out: dict = {"frames": frames}
    for look in looks:
        mean = float(np.mean(per_frame[look])) if per_frame[look] else float("nan")
        out[f"{look}mean_err_px"], out[f"{look}far_off_frames"] = mean, sum(far[look])
    if mirrored:
        out["rescued_frames"] = sum(a and not b for a, b in zip(*far.values(), strict=True))
    return out
