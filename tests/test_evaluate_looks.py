"""The look benchmark: its conditions, its seeds, its scoring on a fixed small set."""

import numpy as np
import pytest

from vibrack.detect.metrics import ImageResult
from vibrack.evaluate.looks import (
    CONDITIONS,
    FAR_OFF_DEG,
    TEST_SEED,
    VAL_SEED,
    condition_scenario,
    score_condition,
    table_markdown,
)


def record(gt_xy, pred_xy, error_deg, conf=0.9):
    """A frame's record: one labelled rack (10 visible points) and its prediction."""
    gt = np.column_stack([gt_xy, np.full(10, 2.0)])[None]
    pred = (
        np.zeros((0, 10, 3))
        if pred_xy is None
        else np.column_stack([pred_xy, np.full(10, conf)])[None]
    )
    score = np.zeros(0) if pred_xy is None else np.array([conf])
    return {
        "image_result": ImageResult(gt, np.array([100.0 * 100.0]), pred, score),
        "in_sight": True,
        "error_deg": error_deg,
    }


def test_scoring_of_a_fixed_small_set():
    """Four frames: two exact, one 3 px off, one refused with no detection; one answer
    12° off. AP50 counts the three detections of four racks, the pixel error is the mean
    over matched visible points, refusals and far answers are shares of the in-sight."""
    rng = np.random.default_rng(0)
    gt = [rng.uniform(100, 200, (10, 2)) for _ in range(4)]
    frames = [
        record(gt[0], gt[0], 0.5),
        record(gt[1], gt[1], 12.0),
        record(gt[2], gt[2] + [3.0, 0.0], 1.5),
        record(gt[3], None, None),
    ]
    row = score_condition(frames)
    assert row["ap50"] == pytest.approx(0.75, abs=0.01)  # recall 3/4 at precision 1
    assert row["kpt_err_px"] == pytest.approx(1.0)  # (0 + 0 + 3) / 3 per point
    assert row["angle_mean_deg"] == pytest.approx((0.5 + 12.0 + 1.5) / 3)
    assert row["angle_max_deg"] == 12.0 > FAR_OFF_DEG
    assert row["refused_in_sight_pct"] == 25.0 and row["far_off_pct"] == 25.0
    assert "| c |" in table_markdown({"c": row})


def test_conditions_have_reserved_seeds_of_their_own():
    """Each condition its own seeds, but a pair compared on the same episodes."""
    from vibrack.evaluate.looks import SAME_EPISODES

    own = [n for n in CONDITIONS if n not in SAME_EPISODES]
    seeds = {condition_scenario(n, "test", 4).seed for n in own}
    val = {condition_scenario(n, "val", 4).seed for n in own}
    assert len(seeds) == len(val) == len(own) and not seeds & val
    for a, b in SAME_EPISODES.items():
        assert condition_scenario(a).seed == condition_scenario(b).seed
    assert all(TEST_SEED <= s < TEST_SEED + 1000 for s in seeds)
    assert all(VAL_SEED <= s < VAL_SEED + 1000 for s in val)
    assert condition_scenario("paint_blue").look.rack_paints == ("blue",)
    assert condition_scenario("randomised").look.preset == "randomised"
    assert condition_scenario("cycles", frames=100).frames <= 24  # seconds a frame
    with pytest.raises(KeyError, match="choose from clean"):
        condition_scenario("snow")


def test_a_condition_runs_end_to_end_on_exact_keypoints():
    """The wiring, with the simulator's keypoints (no detector): every frame scored,
    AP 1, the angle right."""
    pytest.importorskip("mujoco", reason="the simulator needs MuJoCo: pip install -e '.[sim]'")
    from vibrack.evaluate.looks import evaluate_looks
    from vibrack.pipeline import oracle_keypoints

    seen = []
    rows = evaluate_looks(
        oracle_keypoints, ["fog"], frames=6, on_example=lambda n, f: seen.append(n)
    )
    row = rows["fog"]
    assert seen == ["fog"] and row["frames"] == 6
    assert row["ap50"] == pytest.approx(1.0) and row["kpt_err_px"] < 1e-6
    assert row["angle_max_deg"] < 2.0
