"""The shipped detector's figures on a fixed small set of looks (the model card's check).

A few frames of six look-benchmark conditions (validation seeds, ``SMALL_SET``), through
the deployed pipeline; the figures go into ``weights/card_small_set.json``, which the
model card quotes and ``tests/detect/test_shipped_models.py`` recomputes, so a shipped
file that does not meet its card fails CI.

    python benchmarks/card_small_set.py [--weights W] [--refiner A,B,C] [--out weights/card_small_set.json]
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

#: (conditions, frames per condition, runs, split) of the small set
SMALL_SET = (("clean", "greyscale", "ir_night", "paint_grey", "jpeg_q15", "fog"), 10, 1, "val")


def small_set_rows(weights: Path, refiner) -> dict:
    from vibrack.detect.runtime import rack_detector
    from vibrack.evaluate.looks import evaluate_looks
    from vibrack.pipeline import detector_keypoints

    names, frames, runs, split = SMALL_SET
    kp = detector_keypoints(rack_detector(weights, refiner))
    return evaluate_looks(kp, list(names), split, frames, runs)


def main() -> None:
    from vibrack.detect.runtime import DEFAULT_REFINER, DEFAULT_WEIGHTS
    from vibrack.evaluate.looks import table_markdown

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--weights", type=Path, default=DEFAULT_WEIGHTS)
    ap.add_argument("--refiner", default=",".join(map(str, DEFAULT_REFINER)))
    ap.add_argument("--out", type=Path, default=Path("weights/card_small_set.json"))
    a = ap.parse_args()
    stages = tuple(Path(p) for p in a.refiner.split(","))
    rows = small_set_rows(a.weights, stages)
    names, frames, runs, split = SMALL_SET
    print(f"small set: {frames} frames x {runs} run of each condition, {split} seeds\n")
    print(table_markdown(rows))
    a.out.write_text(json.dumps({"weights": str(a.weights), "refiner": a.refiner, "frames": frames,
                                 "runs": runs, "split": split, "conditions": rows}, indent=1))  # fmt: skip


if __name__ == "__main__":
    from results import recorded

    with recorded("card_small_set"):
        main()
