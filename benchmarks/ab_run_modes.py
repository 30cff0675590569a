"""The pipeline's run-time modes compared, their passes alternating: the pose model's
ONNX Runtime threads spin-waiting after a run or not (``onnx_detector.POSE_SPINNING``),
how many of them (``runtime.POSE_THREADS``) and of each refiner stage's
(``refine.REFINER_THREADS``), and each frame detected frame by frame, or
a frame ahead of the solver (``vibrack.pipeline.prefetch``): the whole detection in the worker
(mode 2), or only the pose model, its keypoints refined in the caller's thread beside
the solver (mode 3; the default is mode 5).

    python benchmarks/ab_run_modes.py [--images BENCH] [--frames 300] [--rounds 5] [--weights X.onnx] \
        [--refiner A.onnx,B.onnx,C.onnx] [--also-refiner A8.onnx,B8.onnx,C8.onnx] [--also-weights P.onnx] [--modes 3,5,6] \
        [--stages-in-locate 0,1]

Each round runs one pass of ``vibrack bench``'s own loop (``bench._time_ours``: decode,
track-and-crop, the shipped refiner, the fused solver, the filter; a fresh camera each
pass) per mode, in turn, so that a shared machine's drift (20 % and more within minutes
here) falls on all of them alike.  Prints frames/s: each mode's median, every round, the
median CPU milliseconds a frame (all threads of the process; the machine's two cores
give 2 000 / that frames/s at most), and
in how many rounds each mode beat the first (``--modes``: which of MODES, by index, the
first the baseline; default all, the baseline the old default: spinning, frame by frame).
``--also-refiner``: one more mode, the default with those refiner stages instead
(e.g. their 8-bit forms, ``vibrack quantize-refiner``); ``--also-weights``: one more, the
default with that pose model (e.g. another input size, ``vibrack export-model --imgsz``);
``--stages-in-locate``: each pose-ahead mode once per count of refiner stages run with the
pose model, a frame ahead (``RefinedRackDetector.stages_in_locate``).
BENCH is ``vibrack simulate --out BENCH --scenario benchmarks/scenarios/bench_one_camera.yaml``.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import numpy as np

#: (name, pose threads spin-wait, pose threads, refiner threads per stage, ahead: None
#: frame by frame, "whole" the detection in the worker, "pose" only the pose model)
MODES = (
    ("spinning, 2 pose threads, frame by frame", True, 2, 2, None),
    ("not spinning, 2 pose threads, frame by frame", False, 2, 2, None),
    ("not spinning, 2 pose threads, whole detection ahead", False, 2, 2, "whole"),
    ("not spinning, 2 pose threads, pose model ahead", False, 2, 2, "pose"),
    ("not spinning, 1 pose thread, pose model ahead", False, 1, 2, "pose"),
    ("1 pose thread, 1 refiner thread, pose model ahead (the default)", False, 1, 1, "pose"),
    ("2 pose threads, 1 refiner thread, pose model ahead", False, 2, 1, "pose"),
    ("1 pose thread, 1 refiner thread, frame by frame", False, 1, 1, None),
)


class OneStage:
    """The detector's keypoints as one function: ``run_pipeline`` then runs all of the
    detection a frame ahead (the path of a keypoint function without stages)."""

    def __init__(self, keypoints):
        self.keypoints = keypoints
        self.looks_again = keypoints.looks_again

    def __call__(self, frame):
        return self.keypoints(frame)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--images", type=Path, default=Path("BENCH"))
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--weights", type=Path, default=None, help="a pose ONNX (default: shipped)")
    ap.add_argument(
        "--refiner", default=None, help="stage files, comma-separated (default: shipped)"
    )
    ap.add_argument("--also-refiner", default=None, help="another refiner's stages, one more mode")
    ap.add_argument(
        "--also-weights", type=Path, default=None, help="another pose model, one more mode"
    )
    ap.add_argument(
        "--stages-in-locate",
        default="0",
        help="refiner stages run with the pose model: counts, comma-separated, each a mode "
        "of every pose-ahead mode (e.g. 0,1)",
    )
    ap.add_argument("--modes", default=None, help="indices into MODES, the first the baseline")
    a = ap.parse_args()
    files = sorted(a.images.rglob("*.jpg"))[: a.frames]
    if not files:
        ap.error(f"{a.images}: no .jpg frames (make them with vibrack simulate)")
    from vibrack.apps.bench import _time_ours
    from vibrack.detect.runtime import DEFAULT_REFINER, DEFAULT_WEIGHTS, rack_detector
    from vibrack.pipeline import detector_keypoints

    weights = a.weights or DEFAULT_WEIGHTS
    refiner = tuple(Path(p) for p in a.refiner.split(",")) if a.refiner else DEFAULT_REFINER
    picked = [int(i) for i in a.modes.split(",")] if a.modes else range(len(MODES))
    if any(not 0 <= i < len(MODES) for i in picked):
        ap.error(f"--modes {a.modes}: indices 0-{len(MODES) - 1}")
    modes = [(*MODES[i], refiner, Path(weights)) for i in picked]
    if a.also_refiner:
        other = tuple(Path(p) for p in a.also_refiner.split(","))
        names = " + ".join(p.name for p in other)
        modes.append((f"the default with {names}", False, 1, 1, "pose", other, Path(weights)))
    if a.also_weights:
        name = f"the default with {a.also_weights.name} ({a.also_weights})"
        modes.append((name, False, 1, 1, "pose", refiner, a.also_weights))
    counts = [int(n) for n in a.stages_in_locate.split(",")]
    modes = [
        (
            f"{m[0]}, {n} refiner stage(s) with the pose model" if len(counts) > 1 else m[0],
            *m[1:],
            n,
        )
        for m in modes
        for n in (counts if m[4] == "pose" else [0])
    ]
    for path in {p for m in modes for p in (*m[5], m[6])}:
        if not path.is_file():
            ap.error(f"{path}: no such model file")
    fps: dict[str, list[float]] = {m[0]: [] for m in modes}
    cpu_ms: dict[str, list[float]] = {m[0]: [] for m in modes}
    for _ in range(a.rounds):
        for name, spinning, threads, refiner_threads, ahead, stages, pose, in_locate in modes:
            # a fresh detector per pass: its sessions' thread pools as a new process's
            detector = rack_detector(
                pose,
                stages,
                threads=threads,
                pose_spinning=spinning,
                refiner_threads=refiner_threads,
                stages_in_locate=in_locate,
            )
            keypoints = detector_keypoints(detector)
            if ahead == "whole":
                keypoints = OneStage(keypoints)
            cpu0 = time.process_time()
            seconds, _ = _time_ours(files, detector, keypoints, ahead is not None)
            fps[name].append(len(files) / seconds)
            cpu_ms[name].append(1e3 * (time.process_time() - cpu0) / len(files))
    base = fps[modes[0][0]]
    print(
        f"{len(files)} frames, {Path(weights).name}, refiner "
        f"{' + '.join(p.name for p in refiner)}, {platform.machine()}, {os.cpu_count()} cores\n"
    )
    print(
        "| run-time mode | frames/s, median | each round | rounds ahead of the first "
        "| CPU ms a frame, median |"
    )
    print("|---|---|---|---|---|")
    for name, values in fps.items():
        ahead = sum(v > b for v, b in zip(values, base, strict=True))
        each = " / ".join(f"{v:.1f}" for v in values)
        print(
            f"| {name} | {np.median(values):.1f} | {each} | {ahead} of {a.rounds} "
            f"| {np.median(cpu_ms[name]):.1f} |"
        )


if __name__ == "__main__":
    from results import recorded

    with recorded("ab_run_modes"):
        main()
