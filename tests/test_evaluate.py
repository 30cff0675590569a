"""vibrack evaluate on exact keypoints (the ablation): the report, plots and summary."""

import json

import pytest

pytest.importorskip("mujoco")


def test_evaluate_writes_the_paper_tables(tmp_path):
    from typer.testing import CliRunner

    from vibrack.cli import app

    res = CliRunner().invoke(
        app,
        [
            "evaluate",
            "--out",
            str(tmp_path),
            "--oracle-keypoints",
            "--runs",
            "2",
            "--seconds",
            "20",
        ],
    )
    assert res.exit_code == 0, res.output
    s = json.loads((tmp_path / "summary.json").read_text())
    for key in (
        "angle_mean_abs_err_deg",
        "angle_max_abs_err_deg",
        "angle_min_abs_err_deg",
        "failure_rate",
        "frames",
        "fps_end_to_end",
    ):
        assert key in s
    # exact keypoints, but the installed placement is off by the episode's camera jitter
    # (a few cm): that costs a few tenths of a degree here (measured 0.29)
    assert s["frames"] == 80 and s["angle_mean_abs_err_deg"] < 0.5 and len(s["table1"]) == 3
    report = (tmp_path / "report.md").read_text()
    assert "Table 1" in report and "Table 2" in report and "6.97" in report
    # the solver was given the scenario's installed camera placement, and says so
    assert s["camera_placement"] == {"left_of_arm_m": pytest.approx(0.75), "tolerance_m": 0.05}
    assert "+0.75 m left of the arm plane" in report
    assert (tmp_path / "errors.png").stat().st_size > 1000 and (
        tmp_path / "fps.png"
    ).stat().st_size > 1000
    # every frame in frames.csv, and its errors are the ones Table 1 summarises
    import csv

    rows = list(csv.DictReader((tmp_path / "frames.csv").open()))
    assert len(rows) == 80 and {r["run"] for r in rows} == {"0", "1"}
    errs = [float(r["robust_err_deg"]) for r in rows if r["robust_err_deg"]]
    assert len(errs) == round(80 * (1 - s["failure_rate"]))
    assert max(errs) == pytest.approx(s["angle_max_abs_err_deg"])
    assert sum(errs) / len(errs) == pytest.approx(s["angle_mean_abs_err_deg"])


def test_evaluate_without_the_placement_is_the_ablation(tmp_path):
    from typer.testing import CliRunner

    from vibrack.cli import app

    args = ["evaluate", "--out", str(tmp_path), "--oracle-keypoints", "--runs", "1"]
    res = CliRunner().invoke(app, [*args, "--seconds", "5", "--no-placement"])
    assert res.exit_code == 0, res.output
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["camera_placement"] is None
    assert s["angle_mean_abs_err_deg"] < 0.1  # exact keypoints alone: exact angles
    assert (
        "none (the arm-plane offset from the images alone)" in (tmp_path / "report.md").read_text()
    )


def test_evaluate_without_a_model_says_what_to_do(tmp_path):
    from typer.testing import CliRunner

    from vibrack.cli import app

    res = CliRunner().invoke(
        app, ["evaluate", "--out", str(tmp_path), "--weights", str(tmp_path / "none.onnx")]
    )
    assert res.exit_code == 2 and "--oracle-keypoints" in res.output


def test_hold_precision_from_the_frames_and_after_the_filter():
    """Table 2's hold figure: the worst per-second deviation during the vibrate phase,
    from the frames' own angles (the paper's) and from the filtered ones (ours)."""
    from vibrack.evaluate.run import FrameScore, RunResult, table2

    res = RunResult()
    for k in range(12):  # 6 s of hold at 2 fps, then a pull-out frame closing the cycle
        noisy = 30.0 + (3.0 if k == 4 else 0.4 * (-1) ** k)  # one bad second at t = 2 s
        res.frames.append(FrameScore(0, k / 2, "vibrate", 1, 30.0, noisy, None, 30.2, None, None))
    res.frames.append(FrameScore(0, 6.0, "pull_out", 1, 30.0, 30.0, None, 30.0, None, None))
    t2 = table2(res)
    # second 2 holds frames 4 (33.0) and 5 (29.6): mean 31.3, 1.3 off
    assert t2["hold_precision_deg"] == pytest.approx(1.3, abs=1e-6)
    assert t2["hold_precision_filtered_deg"] == pytest.approx(0.2, abs=1e-6)


def test_failures_with_the_rack_in_sight_leave_out_the_mostly_hidden_frames():
    """Table 1's second failure rate counts only frames whose rack could be seen (fewer
    than RACK_HIDDEN_AT of its keypoints out of sight in the simulator)."""
    from vibrack.evaluate.run import RACK_HIDDEN_AT, FrameScore, RunResult, table1

    res = RunResult()
    # 8 frames: 6 answered in sight, one refused in sight, one lost behind a passer-by
    for k, (angle, hidden) in enumerate([(10.0, 2)] * 6 + [(None, 3), (None, RACK_HIDDEN_AT)]):
        reason = None if angle is not None else "inconsistent_keypoints"
        res.frames.append(
            FrameScore(0, k / 2, "move", 1, 10.0, angle, None, angle, None, reason, None, hidden)
        )
    r = table1(res, 1)[-1]["robust"]
    assert r["failure_rate"] == pytest.approx(2 / 8)
    assert r["failure_rate_in_sight"] == pytest.approx(1 / 7)


def test_refusals_are_broken_down_by_how_much_of_the_rack_was_in_sight():
    """Each refused frame falls in the band of its simulator count of keypoints out of
    sight, with its reason; answered frames count in ``frames`` only."""
    from vibrack.evaluate.run import FrameScore, RunResult, refusals_by_sight

    res = RunResult()
    cases = [(10.0, 0, None), (None, 4, "inconsistent_keypoints"), (10.0, 6, None),
             (None, 7, "missing_keypoints"), (None, 10, "no_rack"), (None, 9, "no_rack"),
             (None, None, "no_rack")]  # fmt: skip
    for k, (angle, hidden, reason) in enumerate(cases):
        res.frames.append(
            FrameScore(0, k / 2, "move", 1, 10.0, angle, None, angle, None, reason, None, hidden)
        )
    bands = refusals_by_sight(res)
    assert [b["hidden"] for b in bands] == ["0-5", "6-7", "8-10"]
    assert [(b["frames"], b["refused"]) for b in bands] == [(2, 1), (2, 1), (2, 2)]
    assert bands[0]["reasons"] == {"inconsistent_keypoints": 1}
    assert bands[1]["reasons"] == {"missing_keypoints": 1}
    assert bands[2]["reasons"] == {"no_rack": 2}


def test_each_run_starts_without_the_last_runs_track():
    """Each run is another camera: a tracked detector's box from the previous run's last
    frame must not be where the next run looks first (it made the look benchmark's rows
    depend on the order of its conditions)."""
    pytest.importorskip("mujoco", reason="the simulator needs MuJoCo: pip install -e '.[sim]'")
    from vibrack.evaluate.run import evaluate_runs
    from vibrack.pipeline import oracle_keypoints
    from vibrack.sim.scenario import Scenario

    class Counting:
        resets = 0

        def __call__(self, frame):
            return oracle_keypoints(frame)

        def reset(self):
            self.resets += 1

    kp = Counting()
    evaluate_runs(Scenario(seed=3, frames=2, camera={"width": 160, "height": 160}), 2, kp)
    assert kp.resets == 2
