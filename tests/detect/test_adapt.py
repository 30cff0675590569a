"""``vibrack adapt`` end to end on a tiny COCO file: one command, a deployable detector.

The tiny simulated data set stands in for a site's labelled frames (its COCO file is
what CVAT exports); one epoch of everything.  Run as a user runs it, in its own process
(MuJoCo's EGL context and torch's CUDA bindings do not share one, tests/detect/conftest).
"""

import json
import subprocess
import sys

import pytest

from vibrack.detect.adapt import STAGE_FILES, STEPS


def adapt_cmd(root, out, *extra):
    return [
        sys.executable, "-m", "vibrack.cli", "adapt",
        "--coco", str(root / "annotations.json"), "--images", str(root),
        "--out", str(out), "--sim", str(root), "--epochs", "1", "--refiner-epochs", "1",
        "--imgsz", "160", "--export-imgsz", "160", "--batch", "4", "--val-fraction", "0.4",
        *extra,
    ]  # fmt: skip


def run(cmd, timeout=900):
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def adapted(tiny_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("adapt") / "run"
    proc = run(adapt_cmd(tiny_dataset.parent, out))
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return out, proc


def test_one_command_gives_every_model_and_a_card(adapted):
    out, proc = adapted
    models = out / "models"
    for name in ("rack_pose.onnx", "rack_pose_int8.onnx", "rack_pose.pt", *STAGE_FILES):
        assert (models / name).is_file(), name
    state = json.loads((out / "adapt.json").read_text())
    assert list(state["done"]) == list(STEPS)
    scores = state["done"]["evaluate"]["scores"]
    assert set(scores) == {"shipped", "adapted_float", "adapted_int8"}
    card = (models / "MODEL_CARD.md").read_text()
    assert "| adapted, 8-bit |" in card and "held-out site frames" in card
    assert state["done"]["data"]["sim_train"] > 0
    assert "AP50" in proc.stdout


def test_the_adapted_models_run_in_the_deployed_detector(adapted, tiny_dataset):
    import cv2

    from vibrack.detect.runtime import rack_detector

    out, _ = adapted
    models = out / "models"
    det = rack_detector(models / "rack_pose_int8.onnx", tuple(models / f for f in STAGE_FILES))
    image = cv2.imread(str(next((tiny_dataset.parent / "images" / "val").glob("*.jpg"))))
    det.detect(image)  # runs; one epoch on 4 frames need not find the rack


def test_a_second_run_resumes_and_other_settings_are_refused(adapted):
    out, _ = adapted
    best = out / "runs" / "pose" / "weights" / "best.pt"
    before = best.stat().st_mtime_ns
    root = json.loads((out / "adapt.json").read_text())["plan"]["images"]
    from pathlib import Path

    again = run(adapt_cmd(Path(root), out), timeout=300)
    assert again.returncode == 0, again.stderr[-2000:]
    assert best.stat().st_mtime_ns == before  # nothing trained again
    other = run(adapt_cmd(Path(root), out, "--seed", "5"), timeout=300)
    assert other.returncode == 2
    assert "other settings" in other.stderr and other.stderr.count("\n") == 1


def test_a_stopped_run_goes_on_from_its_last_step(tiny_dataset, tmp_path):
    """Stopped after the pose model's training, the next run does the rest only."""
    out = tmp_path / "run"
    root = tiny_dataset.parent
    stop = (
        "import sys\n"
        "from vibrack.detect.adapt import AdaptPlan, AdaptRun\n"
        f"plan = AdaptPlan(coco={str(root / 'annotations.json')!r}, images={str(root)!r},"
        " epochs=1, refiner_epochs=1, imgsz=160, export_imgsz=160, batch=4, val_fraction=0.4)\n"
        "def stop(k, name):\n"
        "    if name == 'refiner':\n"
        "        raise KeyboardInterrupt\n"
        f"try:\n    AdaptRun(plan, {str(out)!r}).run(stop)\n"
        "except KeyboardInterrupt:\n    sys.exit(3)\n"
    )
    proc = run([sys.executable, "-c", stop])
    assert proc.returncode == 3, proc.stderr[-2000:]
    state = json.loads((out / "adapt.json").read_text())
    assert list(state["done"]) == ["pseudo", "import", "data", "pose"]
    best = out / "runs" / "pose" / "weights" / "best.pt"
    before = best.stat().st_mtime_ns
    go_on = stop.replace("if name == 'refiner'", "if False")
    proc = run([sys.executable, "-c", go_on])
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert list(json.loads((out / "adapt.json").read_text())["done"]) == list(STEPS)
    assert best.stat().st_mtime_ns == before


def test_bad_input_is_one_line(tmp_path):
    proc = run(
        [sys.executable, "-m", "vibrack.cli", "adapt", "--coco", str(tmp_path / "x.json"),
         "--images", str(tmp_path), "--out", str(tmp_path / "o")]
    )  # fmt: skip
    assert proc.returncode == 2 and "no such COCO file" in proc.stderr
