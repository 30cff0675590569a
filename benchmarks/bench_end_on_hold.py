"""A recorded end-on hold on the simulator, replayed through the sequence estimator with
the further looks a frame gets (``DetectorKeypoints.looks_again``: none, the mirrored
look, then the training crops' extremes), under the default ``SolverConfig`` and under
variants of it.

    python benchmarks/bench_end_on_hold.py [--variant FIELD=VALUE[,FIELD=VALUE...]] ...

The recording (``tests/data/end_on_hold_further_looks.npz``, the shipped detector's
keypoints of a fresh seed's run, its installed camera placement given): the rack held
at theta = 83.8 deg for 25 s, where the pose model, through the tracker's middle crop,
often pulls cuboid points onto the wrong rods, so the detector's error repeats from
frame to frame.  ``tests/test_further_looks.py`` holds the default's figures.  Each
row: the hold's frames with a rack refused, and the |error| of its answers.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from vibrack.angles import rack_angle_error_deg
from vibrack.geometry import AngleEstimator
from vibrack.geometry.solver_config import (
    DEFAULT_SOLVER_CONFIG,
    SolverConfig,
    config_from_assignments,
)
from vibrack.pipeline import solve_with_second_look
from vibrack.pipeline.sources import Frame

RECORDING = Path(__file__).resolve().parents[1] / "tests" / "data" / "end_on_hold_further_looks.npz"
HOLD_S = (10.0, 37.5)  # the end-on hold, from the simulator's phases
LOOKS = {"no further look": 0, "the mirrored look": 1, "every further look": None}


class Recorded:
    """A frame's recorded further looks (K, 10, 3; NaN: no rack in that look), the
    first ``tried`` of them (None: all)."""

    def __init__(self, looks: np.ndarray, tried: int | None):
        self.looks = looks[:tried]

    def looks_again(self, _frame):
        for kp in self.looks:
            yield None if np.isnan(kp).all() else (kp, None, 1, "recorded")


def replay(tried: int | None, config: SolverConfig = DEFAULT_SOLVER_CONFIG):
    """(refused frames in the hold, |errors| (deg) of the hold's answers) with the first
    ``tried`` further looks (None: all)."""
    from vibrack.sim.model import installed_camera_placement
    from vibrack.sim.scenario import load_scenario

    rec = np.load(RECORDING)
    placement = installed_camera_placement(load_scenario(None, seed=int(rec["seed"])))
    est = AngleEstimator(placement=placement, config=config)
    W, H = (int(v) for v in rec["size"])
    image = np.zeros((H, W, 1), np.uint8)  # the solver reads the frame's size only
    refused, errors = 0, []
    for i, (t, truth) in enumerate(zip(rec["t"], rec["truth"], strict=True)):
        kp = rec["kp"][i].astype(float)
        if np.isnan(kp).all():
            continue  # no rack: no look to replay
        looks = Recorded(rec["kp_looks"][i].astype(float), tried)
        r, _ = solve_with_second_look(est, kp, Frame(i, float(t), image), looks, "r")
        if HOLD_S[0] <= t <= HOLD_S[1]:
            if r.ok:
                errors.append(abs(float(rack_angle_error_deg(r.angle_deg, truth))))
            else:
                refused += 1
    return refused, np.array(errors)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variant", action="append", default=[], metavar="FIELD=VALUE,...",
                    help="a SolverConfig variant to run beside the default")  # fmt: skip
    a = ap.parse_args()
    print("| solver config | further looks | refused in the hold | mean error ° | max error ° |")
    print("|---|---|---|---|---|")
    for text in ["", *a.variant]:
        try:
            config = config_from_assignments(filter(None, text.split(",")))
        except ValueError as err:
            ap.error(str(err))
        for name, tried in LOOKS.items():
            refused, errors = replay(tried, config)
            print(
                f"| {text or 'default'} | {name} | {refused} | {errors.mean():.2f} | {errors.max():.2f} |"
            )


if __name__ == "__main__":
    from results import recorded

    with recorded("bench_end_on_hold"):
        main()
