"""Further looks at a refused frame (``DetectorKeypoints.looks_again``: mirrored, then
the training crops' extremes) on recorded detections of a fresh seed's end-on hold
(a fresh seed's run: the rack held at theta = 83.8 deg for 25 s, where the pose model,
through the tracker's middle crop, often pulls cuboid points onto the wrong rods).

Measured on this recording (``python benchmarks/bench_end_on_hold.py``, which replays
it; 2026-12-25, AMD EPYC): of the hold's 55 frames with a rack, 10 refused with no
further look (answers up to 4.1 deg off), 5 with the mirrored look alone, 3 with the
other crops too, whose answers are 1.1 deg mean and 1.9 deg worst (the sequence
estimator weighs the repeated end-on view's shared detection error as one look, so the
hold sits 1-1.5 deg off with a stated sigma of 2-3 deg).  An Intel Xeon at an earlier
commit gave 6 / 2 / 2.

A second recording (another fresh seed's run, its first 38 s, the rack turning to
82.7 deg and held end-on) keeps the rule that a look refused as uncertain ends a
frame's looks: such a look is fused, and at t = 35.5 s the pipeline once went on to
the next crop, whose keypoints (on the wrong rods, a rack at 41.5 deg) were
solved with the same instant already in the window; the motion prior over no time
tied the two, and the frame was answered 41.2 deg off with a stated sigma under 1 deg."""

import sys
from pathlib import Path

import numpy as np

from vibrack.angles import rack_angle_error_deg
from vibrack.geometry import AngleEstimator
from vibrack.pipeline import solve_with_second_look
from vibrack.pipeline.sources import Frame

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from bench_end_on_hold import Recorded, replay  # noqa: E402

AFTER_UNCERTAIN = Path(__file__).parent / "data" / "further_look_after_uncertain.npz"


def test_the_other_crops_answer_an_end_on_hold_the_mirrored_look_leaves_refused():
    refused_none, _ = replay(tried=0)
    refused_mirrored, _ = replay(tried=1)
    refused, errors = replay(tried=None)
    _, errors_none = replay(tried=0)
    assert refused_none > refused_mirrored >= refused, (refused_none, refused_mirrored)
    assert refused <= 3, refused
    assert errors_none.max() > 4.0  # without the further looks a frame goes far off
    assert errors.max() < 2.5 and errors.mean() < 1.4, (errors.max(), errors.mean())


def test_a_look_refused_as_uncertain_ends_the_frames_looks():
    """Each frame is fused at most once, whichever of its looks is fused (module
    docstring: the second recording), and no answer is far off.  Measured: the worst
    answer 2.7 deg off (the camera's first frame, answered live), 41.2 deg before the
    rule, when one frame was fused five times."""
    rec = np.load(AFTER_UNCERTAIN)
    est = AngleEstimator()  # no placement given: the frame went wrong without one
    fused: dict[int, int] = {}
    solve = est.solve

    def counted(obs):
        r = solve(obs)
        if r.ok or r.reason == "uncertain_angle":  # the two outcomes that fuse a frame
            fused[obs.id] = fused.get(obs.id, 0) + 1
        return r

    est.solve = counted
    W, H = (int(v) for v in rec["size"])
    image = np.zeros((H, W, 1), np.uint8)
    errors = []
    for i, (t, truth) in enumerate(zip(rec["t"], rec["truth"], strict=True)):
        kp = rec["kp"][i].astype(float)
        if np.isnan(kp).all():
            continue
        looks = Recorded(rec["kp_looks"][i].astype(float), None)
        r, _ = solve_with_second_look(est, kp, Frame(i, float(t), image), looks, "r")
        if r.ok:
            errors.append(abs(float(rack_angle_error_deg(r.angle_deg, truth))))
    assert max(fused.values()) == 1, {k: v for k, v in fused.items() if v > 1}
    assert len(errors) > 60 and max(errors) < 5.0, (len(errors), max(errors))
