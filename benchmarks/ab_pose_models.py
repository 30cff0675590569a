"""Pose models compared through the whole pipeline, their passes alternating.

    python benchmarks/ab_pose_models.py weights/rack_pose.onnx weights/rack_pose_int8.onnx \
        [--images BENCH] [--frames 400] [--rounds 4]

``vibrack bench`` puts one pose model beside Ultralytics' predict; this puts several of
ours side by side: each round runs one pass of ``vibrack bench``'s own loop
(``bench._time_ours``: decode, track-and-crop, the shipped refiner, the fused solver,
the filter; a fresh camera each pass) per model, in turn, so that a shared machine's
drift (20 % and more within minutes here) falls on all of them alike.  Prints a table of
frames/s: each model's median and every round.  BENCH is ``vibrack simulate --out BENCH
--scenario benchmarks/scenarios/bench_one_camera.yaml``.
"""

from __future__ import annotations

import argparse
import os
import platform
from pathlib import Path

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("models", type=Path, nargs="+")
    ap.add_argument("--images", type=Path, default=Path("BENCH"))
    ap.add_argument("--frames", type=int, default=400)
    ap.add_argument("--rounds", type=int, default=4)
    a = ap.parse_args()
    files = sorted(a.images.rglob("*.jpg"))[: a.frames]
    if not files:
        ap.error(f"{a.images}: no .jpg frames (make them with vibrack simulate)")
    for path in a.models:
        if not path.is_file():
            ap.error(f"{path}: no such model file")
    from vibrack.apps.bench import _time_ours
    from vibrack.detect.runtime import DEFAULT_REFINER, rack_detector
    from vibrack.pipeline import detector_keypoints

    detectors = {path: rack_detector(path, DEFAULT_REFINER) for path in a.models}
    fps: dict[Path, list[float]] = {path: [] for path in a.models}
    for _ in range(a.rounds):
        for path, detector in detectors.items():
            seconds, _ = _time_ours(files, detector, detector_keypoints(detector))
            fps[path].append(len(files) / seconds)
    print(
        f"| pose model | frames/s, median | each round |  ({len(files)} frames, "
        f"{platform.machine()}, {os.cpu_count()} cores)"
    )
    print("|---|---|---|")
    for path, values in fps.items():
        print(f"| {path} | {np.median(values):.1f} | {' / '.join(f'{v:.1f}' for v in values)} |")


if __name__ == "__main__":
    from results import recorded

    with recorded("ab_pose_models"):
        main()
