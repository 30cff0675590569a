"""Detector benchmarks: the paper's Table 3 (YOLOv8-Pose vs LSKA-YOLOv8-Pose, and today's
YOLO11-Pose, at the same scale, data and budget) and CPU latency of the ONNX Runtime detector.

    # Table 3: train YOLOv8-Pose, LSKA-YOLOv8-Pose and YOLO11-Pose for the same epochs on
    # the same data, score on held-out data (and the look benchmark: --looks-frames 30)
    python benchmarks/bench_detector.py table3 --train data/sim/data.yaml --val data/sim_val \
        --scale n --epochs 16 --imgsz 320
    # latency of one model: full frame vs track-and-crop, 2 threads
    python benchmarks/bench_detector.py latency --weights weights/rack_pose.onnx --images data/sim_val
    # keypoint error on fixed frames of the rack end-on (tests/detect/test_end_on.py's)
    python benchmarks/bench_detector.py end-on --weights weights/rack_pose.onnx OTHER.onnx [--mirrored]

Prints markdown tables (the README carries the latest, with the machine).
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np


def looks_scores(weights: Path, imgsz: int, frames: int) -> dict:
    """The pose model alone (no refiner) on the look benchmark's test seeds, every
    condition but the Cycles render (a process of its own): mean and worst AP50, median
    keypoint px over the conditions."""
    from vibrack.detect.onnx_export import to_onnx
    from vibrack.detect.runtime import rack_detector
    from vibrack.evaluate.looks import CONDITIONS, evaluate_looks
    from vibrack.pipeline import detector_keypoints

    names = [n for n in CONDITIONS if n != "cycles"]
    kp = detector_keypoints(rack_detector(to_onnx(weights, imgsz), None))
    rows = evaluate_looks(kp, names, "test", frames, 1)
    ap50 = np.array([r["ap50"] or 0.0 for r in rows.values()])
    px = [r["kpt_err_px"] for r in rows.values() if r["kpt_err_px"] is not None]
    return {
        "looks_ap50_mean": float(ap50.mean()),
        "looks_ap50_min": float(ap50.min()),
        "looks_ap50_min_condition": names[int(ap50.argmin())],
        "looks_px_median": float(np.median(px)) if px else float("nan"),
    }


def table3(args) -> None:
    """Each model trained from its YAML on the same crops, seed and epochs, then scored
    whole-frame without the refiner on ``--val`` and (``--looks-frames``) the look benchmark."""
    from vibrack.detect.evaluate import evaluate_detector

    rows = []
    for model in args.models.replace("{scale}", args.scale).split(","):
        name = f"table3_{model}"
        best = Path(args.project) / name / "weights" / "best.pt"
        cmd = [sys.executable, "-m", "vibrack.cli", "train", "--data", str(args.train),
               "--model", model, "--epochs", str(args.epochs), "--imgsz", str(args.imgsz),
               "--seed", str(args.seed), "--project", str(args.project), "--name", name,
               "--device", args.device]  # fmt: skip
        hours = None  # a model reused, not trained here
        if not (args.reuse and best.is_file()):
            t0 = time.perf_counter()
            # its own process: see tests/conftest.py on torch and EGL
            subprocess.run(cmd, check=True)
            hours = (time.perf_counter() - t0) / 3600
        s = evaluate_detector(args.val, best, imgsz=args.imgsz, quiet=True)
        if args.looks_frames:
            s.update(looks_scores(best, args.imgsz, args.looks_frames))
        rows.append((model, s, hours))
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, device {args.device}; "
        f"{args.epochs} epochs at {args.imgsz} px, seed {args.seed}\n"
    )
    looks = " looks AP50 mean | looks AP50 worst | looks px median |" if args.looks_frames else ""
    print(
        "| model | AP50 | AP50-95 | AR | kpt err px | params M | ONNX MB | latency ms (2 threads) "
        f"| train h |{looks}"
    )
    print("|---|---|---|---|---|---|---|---|---|" + "---|" * (3 if args.looks_frames else 0))
    for model, s, hours in rows:
        extra = (
            f" {s['looks_ap50_mean']:.3f} | {s['looks_ap50_min']:.3f} ({s['looks_ap50_min_condition']})"
            f" | {s['looks_px_median']:.2f} |"
            if args.looks_frames
            else ""
        )
        print(
            f"| {model} | {s['ap50']:.3f} | {s['ap50_95']:.3f} | {s['ar']:.3f} | {s['kpt_err_px']:.2f} | "
            f"{s['params_m']:.2f} | {s['size_mb']:.1f} | {s['latency_ms']:.1f} | "
            f"{'–' if hours is None else f'{hours:.2f}'} |{extra}"
        )


def latency(args) -> None:
    from vibrack.detect.onnx_detector import OnnxRackDetector
    from vibrack.detect.tracker import TrackedRackDetector

    det = OnnxRackDetector(args.weights, threads=args.threads)
    images = [cv2.imread(str(p)) for p in sorted(Path(args.images).rglob("*.jpg"))[: args.n]]
    if not images:
        sys.exit(f"error: no .jpg images under {args.images}")
    for im in images[:3]:
        det.detect(im)
    t0 = time.perf_counter()
    for im in images:
        det.detect(im)
    full = (time.perf_counter() - t0) / len(images)
    tracked = TrackedRackDetector(det)
    t0 = time.perf_counter()
    for im in images:
        tracked.detect(im)
    crop = (time.perf_counter() - t0) / len(images)
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores; ONNX Runtime, {args.threads} threads; "
        f"model input {det.size} px; {len(images)} frames {images[0].shape[1]}x{images[0].shape[0]}\n"
    )
    print("| mode | ms per frame | frames/s |")
    print("|---|---|---|")
    print(f"| whole frame, letterboxed | {1e3 * full:.1f} | {1 / full:.1f} |")
    print(f"| track and crop | {1e3 * crop:.1f} | {1 / crop:.1f} |")


def end_on(args) -> None:
    """Keypoint error on the fixed end-on frames (``detect.evaluate.END_ON_SETS``); with
    ``--mirrored`` also of the detector's mirrored second look at the same frames."""
    from vibrack.detect.evaluate import FAR_OFF_PX, end_on_keypoint_errors
    from vibrack.detect.runtime import DEFAULT_REFINER, rack_detector, refiner_name

    print(
        f"| weights | refiner | look | frames | mean keypoint error px | frames > {FAR_OFF_PX:g} px off |"
    )
    print("|---|---|---|---|---|---|")
    refiner = DEFAULT_REFINER
    if args.refiner == "none":
        refiner = None
    elif args.refiner:
        refiner = [Path(p) for p in args.refiner.split(",")]
    for w in args.weights:
        s = end_on_keypoint_errors(rack_detector(w, refiner), mirrored=args.mirrored)
        for look in ("", "mirrored_") if args.mirrored else ("",):
            print(
                f"| {w} | {refiner_name(refiner)} | {look.rstrip('_') or 'first'} | "
                f"{s['frames']} | {s[look + 'mean_err_px']:.2f} | {s[look + 'far_off_frames']} |"
            )
        if args.mirrored:
            print(f"\n{s['rescued_frames']} frames far off at the first look but not the second")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    t = sub.add_parser("table3")
    t.add_argument("--train", type=Path, required=True)
    t.add_argument("--val", type=Path, required=True)
    t.add_argument("--scale", default="n", choices=list("nsm"))
    t.add_argument("--epochs", type=int, default=16)
    t.add_argument("--imgsz", type=int, default=320)
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--device", default="cpu")
    t.add_argument("--project", type=Path, default=Path("runs/table3"))
    t.add_argument(
        "--models",
        default="yolov8{scale}-pose,yolov8{scale}-pose-lska,yolo11{scale}-pose",
        help="comma-separated model names ({scale} is --scale)",
    )
    t.add_argument(
        "--looks-frames", type=int, default=0,
        help="also score each on the look benchmark's test seeds, this many frames a condition",
    )  # fmt: skip
    t.add_argument("--reuse", action="store_true", help="score a model already trained, not again")
    t.set_defaults(fn=table3)
    lat = sub.add_parser("latency")
    lat.add_argument("--weights", type=Path, required=True)
    lat.add_argument("--images", type=Path, required=True)
    lat.add_argument("--threads", type=int, default=2)
    lat.add_argument("--n", type=int, default=200)
    lat.set_defaults(fn=latency)
    eo = sub.add_parser("end-on", help="keypoint error on fixed frames of the rack end-on")
    eo.add_argument("--weights", type=Path, nargs="+", default=[Path("weights/rack_pose.onnx")])
    eo.add_argument(
        "--refiner",
        default=None,
        help="refiner ONNX stages, comma-separated, or none (default: shipped)",
    )
    eo.add_argument("--mirrored", action="store_true", help="also score the mirrored second look")
    eo.set_defaults(fn=end_on)
    args = ap.parse_args()
    np.random.seed(0)
    args.fn(args)


if __name__ == "__main__":
    from results import recorded

    with recorded("bench_detector" + (f"_{sys.argv[1]}" if len(sys.argv) > 1 else "")):
        main()
