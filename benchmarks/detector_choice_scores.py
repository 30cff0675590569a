"""The evidence the detector choice runs on, per look: both detectors on every frame.

For each look-benchmark condition (validation seeds, episode 0), every frame goes through
the shipped detector and the all-looks one; per detector the median keypoint error (px,
against the simulator's truth) and the median rigid-fit score
(``pipeline.detector_choice.rigid_fit_px``), and the ratio of the two detectors' scores
over each window of the last 9 frames (shipped over all-looks: above ``switch_ratio`` the
all-looks detector answers).  docs/experiments/detector-choice.md chose the switch ratio
from it (the float all-looks model: ``--looks-pose weights/looks/rack_pose.onnx`` after
``vibrack export-model weights/looks/rack_pose.pt --imgsz 256``).

    python benchmarks/detector_choice_scores.py [--frames 20] [--conditions a,b] [--looks-pose P]
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")


def condition_scores(name: str, frames: int, experts: dict) -> dict:
    """{detector: (median px, scores (N,))} over the condition's frames."""
    from vibrack.evaluate.looks import condition_scenario
    from vibrack.pipeline import keypoint_weights
    from vibrack.pipeline.detector_choice import rigid_fit_px
    from vibrack.pipeline.sources import SimulatorSource

    for e in experts.values():
        e.reset()
    px = {n: [] for n in experts}
    scores = {n: [] for n in experts}
    for frame in SimulatorSource(condition_scenario(name, "val", frames), episode=0):
        gt = frame.meta["sim"].labels.keypoints_2d
        H, W = frame.image.shape[:2]
        for n, e in experts.items():
            kp = e(frame)[0]
            scores[n].append(rigid_fit_px(kp, (W, H)))
            if kp is not None:
                m = (gt[:, 2] > 0) & (keypoint_weights(kp) > 0)
                if m.any():
                    px[n].append(float(np.median(np.linalg.norm(kp[m, :2] - gt[m, :2], axis=1))))
    return {n: (float(np.median(px[n])) if px[n] else None, np.array(scores[n])) for n in experts}


def window_ratios(a: np.ndarray, b: np.ndarray, memory: int = 9) -> np.ndarray:
    """Median(a) / median(b) over each window of the last ``memory`` frames on which the
    two scores differ (as the choice keeps them)."""
    keep = a != b
    a, b = a[keep], b[keep]
    return np.array(
        [np.median(a[max(0, k - memory) : k]) / np.median(b[max(0, k - memory) : k])
         for k in range(1, len(a) + 1)]
    )  # fmt: skip


def main() -> None:
    from vibrack.detect.runtime import DEFAULT_REFINER, DEFAULT_WEIGHTS, LOOKS_DIR, rack_detector
    from vibrack.evaluate.looks import CONDITIONS
    from vibrack.pipeline import detector_keypoints
    from vibrack.pipeline.detector_choice import looks_detector_files

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--conditions", default=",".join(c for c in CONDITIONS if c != "cycles"))
    ap.add_argument("--looks-pose", type=Path, default=None, help="the all-looks pose model")
    a = ap.parse_args()
    looks_pose, looks_stages = looks_detector_files(LOOKS_DIR)
    experts = {
        "shipped": detector_keypoints(rack_detector(DEFAULT_WEIGHTS, DEFAULT_REFINER)),
        "looks": detector_keypoints(rack_detector(a.looks_pose or looks_pose, looks_stages)),
    }
    print("| condition | px shipped | px all-looks | score shipped | score all-looks | "
          "9-frame ratio min / median / max |\n|---|---|---|---|---|---|")  # fmt: skip
    for name in a.conditions.split(","):
        got = condition_scores(name, a.frames, experts)
        (ps, ss), (pl, sl) = got["shipped"], got["looks"]
        r = window_ratios(ss, sl)

        def f(v):
            return "–" if v is None or not np.isfinite(v) else f"{v:.2f}"

        ratio = " / ".join(f(x) for x in (r.min(), np.median(r), r.max())) if len(r) else "–"
        print(f"| {name} | {f(ps)} | {f(pl)} | {f(float(np.median(ss)))} | "
              f"{f(float(np.median(sl)))} | {ratio} |", flush=True)  # fmt: skip


if __name__ == "__main__":
    from results import recorded

    with recorded("detector_choice_scores"):
        main()
