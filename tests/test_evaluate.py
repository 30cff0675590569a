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
    assert s["frames"] == 80 and s["angle_mean_abs_err_deg"] < 0.1 and len(s["table1"]) == 3
    report = (tmp_path / "report.md").read_text()
    assert "Table 1" in report and "Table 2" in report and "6.97" in report
    assert (tmp_path / "errors.png").stat().st_size > 1000 and (
        tmp_path / "fps.png"
    ).stat().st_size > 1000


def test_evaluate_without_a_model_says_what_to_do(tmp_path):
    from typer.testing import CliRunner

    from vibrack.cli import app

    res = CliRunner().invoke(
        app, ["evaluate", "--out", str(tmp_path), "--weights", str(tmp_path / "none.onnx")]
    )
    assert res.exit_code == 2 and "--oracle-keypoints" in res.output
