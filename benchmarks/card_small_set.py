"""The shipped detector's figures on a fixed small set of looks (the model card's check).

A few frames of six look-benchmark conditions (validation seeds, ``SMALL_SET``), through
the deployed pipeline; the figures go into ``weights/card_small_set.json``, which the
model card quotes and ``tests/detect/test_shipped_models.py`` recomputes, so a shipped
file that does not meet its card fails CI.

    python benchmarks/card_small_set.py [--weights W] [--refiner A,B,C] [--out weights/card_small_set.json]
    python benchmarks/card_small_set.py --looks weights/looks --out weights/looks/card_small_set.json

The first card is the pose model and refiner alone; with ``--looks`` the pipeline's
default, the two detectors chosen per camera (``vibrack.pipeline.detector_choice``).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

#: (conditions, frames per condition, runs, split) of the small set
SMALL_SET = (("clean", "greyscale", "ir_night", "paint_grey", "jpeg_q15", "fog"), 10, 1, "val")


def small_set_rows(weights: Path, refiner, looks: Path | None = None) -> dict:
    from vibrack.evaluate.looks import evaluate_looks
    from vibrack.pipeline.detector_choice import site_keypoints

    names, frames, runs, split = SMALL_SET
    kp = site_keypoints(weights, refiner, looks)
    return evaluate_looks(kp, list(names), split, frames, runs)


def main() -> None:
    from vibrack.detect.runtime import DEFAULT_REFINER, DEFAULT_WEIGHTS
    from vibrack.evaluate.looks import table_markdown

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--weights", type=Path, default=DEFAULT_WEIGHTS)
    ap.add_argument("--refiner", default=",".join(map(str, DEFAULT_REFINER)))
    ap.add_argument("--looks", type=Path, default=None, help="the all-looks detector's folder")
    ap.add_argument("--out", type=Path, default=Path("weights/card_small_set.json"))
    a = ap.parse_args()
    stages = tuple(Path(p) for p in a.refiner.split(","))
    rows = small_set_rows(a.weights, stages, a.looks)
    names, frames, runs, split = SMALL_SET
    print(f"small set: {frames} frames x {runs} run of each condition, {split} seeds\n")
    print(table_markdown(rows))
    repo = Path(__file__).resolve().parents[1]

    def named(path):  # the repository's files by their path in it, not this machine's
        path = Path(path).resolve()
        return str(path.relative_to(repo)) if path.is_relative_to(repo) else str(path)

    a.out.write_text(json.dumps({"weights": named(a.weights), "refiner": ",".join(named(p) for p in stages),
                                 "looks": None if a.looks is None else named(a.looks), "frames": frames,
                                 "runs": runs, "split": split, "conditions": rows}, indent=1))  # fmt: skip


if __name__ == "__main__":
    from results import recorded

    with recorded("card_small_set"):
        main()
