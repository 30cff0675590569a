"""The command line, run as a user runs it (a subprocess), and through Typer's runner."""

import json
import subprocess
import sys

import numpy as np
from typer.testing import CliRunner

from vibrack.cli import app
from vibrack.geometry import AngleEstimator
from vibrack.geometry.synthetic import cab_sequence, random_view
from vibrack.keypoints import observation_to_record

runner = CliRunner()


def keypoints_file(tmp_path, records):
    path = tmp_path / "kp.jsonl"
    path.write_text("".join((r if isinstance(r, str) else json.dumps(r)) + "\n" for r in records))
    return path


def test_angle_gives_one_result_per_line_and_survives_bad_lines(tmp_path):
    rng = np.random.default_rng(0)
    good = [observation_to_record(random_view(rng, 0.5).obs) for _ in range(3)]
    coincident = json.loads(json.dumps(good[0]))
    coincident["keypoints"][3] = coincident["keypoints"][2]
    nan_line = json.dumps(good[1]).replace(str(good[1]["keypoints"][4][0]), "NaN", 1)
    lines = [
        good[0],
        "this is not json",
        good[1],
        {"image_size": [640, 480]},
        "",
        coincident,
        nan_line,
        good[2],
    ]
    path = keypoints_file(tmp_path, lines)
    for method in ("robust", "paper"):
        res = runner.invoke(app, ["angle", str(path), "--method", method])
        assert res.exit_code == 0, res.output
        out = [json.loads(x) for x in res.stdout.splitlines()]
        assert len(out) == len(lines)
        assert "Traceback" not in res.output
        status = [o["status"] for o in out]
        assert status[1] == status[3] == status[4] == status[5] == status[6] == "failed"
        assert out[5]["reason"] == "coincident_keypoints"
        assert out[1]["reason"] == "invalid_input" and "line 2" in out[1]["message"]
        assert out[6]["reason"] == "invalid_input" and "NaN" in out[6]["message"]
        if method == "robust":
            assert status[0] == status[2] == status[7] == "ok"


def test_angle_fuses_a_sequence_and_reports_the_camera(tmp_path):
    frames = cab_sequence(np.random.default_rng(1), 40, 1.0, sequence="cab-7")
    path = keypoints_file(tmp_path, [observation_to_record(f.obs) for f in frames])
    res = runner.invoke(app, ["angle", str(path)])
    out = [json.loads(x) for x in res.stdout.splitlines()]
    # the same fused camera as the library's (a hold's frames are fused twice: views.py)
    est = AngleEstimator()
    library = [est.solve(f.obs) for f in frames][-1]
    assert out[-1]["sequence"] == "cab-7" and out[-1]["fused_frames"] > 30
    assert out[-1]["fused_frames"] == library.fused_frames
    assert out[-1]["angle_deg"] == library.angle_deg
    assert abs(out[-1]["focal_px"] / frames[0].camera.focal_px - 1) < 0.1
    assert abs(out[-1]["angle_deg"] - frames[-1].angle_deg) < 3.0


def test_rack_dims_option_and_its_validation(tmp_path):
    path = keypoints_file(
        tmp_path, [observation_to_record(random_view(np.random.default_rng(2), 0.0).obs)]
    )
    assert (
        runner.invoke(app, ["angle", str(path), "--rack-dims", "1.6", "0.6", "0.35"]).exit_code == 0
    )
    res = runner.invoke(app, ["angle", str(path), "--rack-dims", "1.6", "0", "0.35"])
    assert res.exit_code == 2 and "must be a positive number" in res.output


def test_user_mistakes_print_one_line_and_exit_2(tmp_path):
    for args in (["angle", str(tmp_path / "missing.jsonl")], ["angle", "-", "--method", "magic"]):
        proc = subprocess.run(
            [sys.executable, "-m", "vibrack.cli", *args], capture_output=True, text=True, input=""
        )
        assert proc.returncode == 2
        assert proc.stderr.startswith("error: ") and len(proc.stderr.strip().splitlines()) == 1


def test_training_rates_and_look_strength_are_checked_before_any_work(tmp_path):
    (tmp_path / "data.yaml").write_text("path: .\ntrain: images/train\nval: images/val\n")
    data = str(tmp_path / "data.yaml")
    for args, named in (
        (["train", "--data", data, "--lr0", "0"], "--lr0 0.0"),
        (["train", "--data", data, "--look-strength", "1.5"], "--look-strength 1.5"),
        (["train-refiner", "--data", str(tmp_path), "--look-strength", "-0.1"], "--look-strength"),
    ):
        res = runner.invoke(app, args)
        assert res.exit_code == 2 and named in res.output, res.output


def test_a_missing_looks_detector_is_one_line_before_any_work(tmp_path):
    """Every command that runs the detector takes --looks-detector; a folder that is not
    there, or one without the detector's files, stops it with one line that says what
    to give."""
    (tmp_path / "clip.mp4").write_bytes(b"")
    for args in (
        ["estimate", str(tmp_path / "clip.mp4")],
        ["evaluate-looks", "--out", str(tmp_path / "looks"), "--conditions", "clean"],
        ["demo", "--out", str(tmp_path / "demo")],
    ):
        res = runner.invoke(app, [*args, "--looks-detector", str(tmp_path / "nope")])
        assert res.exit_code == 2 and "no such folder" in res.output, res.output
    (tmp_path / "empty").mkdir()
    res = runner.invoke(app, ["demo", "--out", str(tmp_path / "demo"), "--looks-detector",
                              str(tmp_path / "empty")])  # fmt: skip
    assert res.exit_code == 2 and "rack_pose_int8.onnx: no such file" in res.output, res.output
    assert len(res.output.strip().splitlines()) == 1


def test_calibrate_one_line_per_file_and_failures_in_band(tmp_path, york_urban_dir):
    good = sorted(york_urban_dir.glob("*.json"))[0]
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    res = runner.invoke(app, ["calibrate", str(good), str(bad), str(tmp_path / "nope.json")])
    assert res.exit_code == 0
    out = [json.loads(x) for x in res.stdout.splitlines()]
    assert [o["status"] for o in out] == ["ok", "failed", "failed"]
    truth = json.loads(good.read_text())["focal_px"]
    assert abs(out[0]["focal_px"] / truth - 1) < 0.05
    assert np.allclose(np.linalg.norm(out[0]["directions"], axis=1), 1.0)


def test_demo_runs_the_shipped_detector_on_the_simulator(tmp_path, monkeypatch):
    """The main job on 8 s of its default seed, accuracy included.  ``vibrack demo
    --seconds 8 --seed S`` for S = 7..11 measured a mean error of 0.08-0.40 deg, a worst
    frame of 0.29-1.32 deg and no refusal with the rack in sight; the limits are about
    3 x those."""
    res = runner.invoke(app, ["demo", "--out", str(tmp_path), "--seconds", "8"])
    assert res.exit_code == 0, res.output
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["frames"] == 16 and summary["fps_end_to_end"] > 0
    assert summary["angle_mean_abs_err_deg"] < 1.0, summary["angle_mean_abs_err_deg"]
    assert summary["angle_max_abs_err_deg"] < 4.0, summary["angle_max_abs_err_deg"]
    assert summary["failure_rate_in_sight"] <= 1 / 16, summary["failure_rate_in_sight"]
    assert "people from the cab" in res.output
    assert (tmp_path / "demo.mp4").stat().st_size > 10_000
    assert {"report.md", "errors.png", "fps.png"} <= {p.name for p in tmp_path.iterdir()}
    bad = runner.invoke(app, ["demo", "--out", str(tmp_path), "--weights", "nope.onnx"])
    assert bad.exit_code == 2 and "nope.onnx" in bad.output
    assert "rack_refine.onnx" in (tmp_path / "report.md").read_text()  # the refiner ran
    for args in (["demo", "--out", str(tmp_path)], ["estimate", str(tmp_path / "demo.mp4")]):
        bad = runner.invoke(app, [*args, "--refiner", "nope_refine.onnx"])
        assert bad.exit_code == 2 and "no such refiner model" in bad.output
    video = str(tmp_path / "demo.mp4")
    bad = runner.invoke(
        app, ["estimate", video, "--camera-left-of-arm-m", "0.75", "--placement-tolerance-m", "0"]
    )
    assert bad.exit_code == 2 and "positive 1-sigma" in bad.output
    # the demo's clip through vibrack estimate: every frame once, in order, the camera's
    # first 8 answered again once it was known (the start-up hold)
    out = tmp_path / "angles.jsonl"
    res = runner.invoke(app, ["estimate", video, "--out", str(out)])
    assert res.exit_code == 0, res.output
    frames = [r for r in map(json.loads, out.read_text().splitlines()) if r["type"] == "frame"]
    assert [r["frame"] for r in frames] == list(range(16))
    revised = [r["frame"] for r in frames if r.get("start_up") == "revised"]
    # the clip's first frames, each answered again (some of the annotated clip's refused
    # then: the overlays move its keypoints, and too few are left to tell which)
    assert len(revised) >= 8 and revised == list(range(len(revised)))
    assert sum(frames[i]["status"] == "ok" for i in revised) >= 4
    assert all("first_answer_deg" in frames[i] for i in revised)
    summary = json.loads(out.read_text().splitlines()[-1])
    assert summary["start_up_revised"] == len(revised)
    # the default model paths (weights/...) name the shipped files from any folder
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    res = runner.invoke(app, ["estimate", video, "--out", "here.jsonl"])
    assert res.exit_code == 0, res.output
    here = (elsewhere / "here.jsonl").read_text().splitlines()
    assert here[:-1] == out.read_text().splitlines()[:-1]  # the last line holds the timing


def test_no_two_commands_share_a_name():
    """Typer keeps the last command registered under a name: a second ``export`` once
    hid the detector's (now ``export-model``) behind the server's."""
    from vibrack.cli import app

    names = [c.name or c.callback.__name__.replace("_", "-") for c in app.registered_commands]
    assert len(names) == len(set(names)), sorted(n for n in names if names.count(n) > 1)
