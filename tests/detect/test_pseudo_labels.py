"""Pseudo-labels from a site's video: the solver's sure frames, labelled by its fit.

The video is a simulated clip of the plain look, which the shipped detector knows, so
that the labels can be scored against the simulator's exact keypoints.
"""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vibrack.detect.pseudo_labels import PseudoLabelConfig, pseudo_label_video
from vibrack.detect.runtime import DEFAULT_REFINER, DEFAULT_WEIGHTS


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    """40 frames at 2 frames/s of one camera (the first 32: its train split)."""
    from vibrack.sim.dataset import simulate
    from vibrack.sim.scenario import Scenario

    out = tmp_path_factory.mktemp("clip")
    simulate(Scenario(seed=31, frames=40, sequences=1, fps=2.0), out, quiet=True)
    return out


@pytest.fixture(scope="module")
def labelled(clip, tmp_path_factory):
    out = tmp_path_factory.mktemp("pseudo")
    rep = pseudo_label_video(str(clip / "images" / "train"), out, DEFAULT_WEIGHTS, DEFAULT_REFINER)
    return out, rep


def test_labels_are_the_fitted_rack_and_close_to_the_truth(clip, labelled):
    """Seed 31's clip: 7 of 32 frames labelled, 0.32 px mean from the truth (2026-12-22)."""
    out, rep = labelled
    assert rep["frames"] == 32 and rep["labelled"] >= 4
    assert sum(rep["skipped"].values()) + rep["labelled"] == rep["frames"]  # none unaccounted
    truth = [
        np.array(json.loads(ln)["keypoints_2d"])
        for ln in (clip / "ground_truth.jsonl").read_text().splitlines()
    ]
    doc = json.loads((out / "annotations.json").read_text())
    errors = []
    for img, ann in zip(doc["images"], doc["annotations"], strict=True):
        assert (out / img["file_name"]).is_file()
        k = int(Path(img["file_name"]).stem.rsplit("_", 1)[1])
        kp, gt = np.array(ann["keypoints"]).reshape(10, 3), truth[k]
        both = (gt[:, 2] == 2) & (kp[:, 2] > 0)
        errors.append(np.linalg.norm(kp[both, :2] - gt[both, :2], axis=1).mean())
    assert np.mean(errors) < 1.0


def test_a_strict_config_keeps_fewer_frames_and_bad_settings_are_named(clip, tmp_path):
    strict = PseudoLabelConfig(max_angle_std_deg=0.05, max_rms_px=0.2)
    rep = pseudo_label_video(
        str(clip / "images" / "train"), tmp_path, DEFAULT_WEIGHTS, DEFAULT_REFINER, strict
    )
    assert rep["labelled"] <= 2
    with pytest.raises(ValueError, match="max_rms_px"):
        PseudoLabelConfig(max_rms_px=0.0)


def test_adapt_from_a_video_alone(clip, tmp_path):
    out = tmp_path / "run"
    cmd = [
        sys.executable, "-m", "vibrack.cli", "adapt", "--video", str(clip / "images" / "train"),
        "--out", str(out), "--epochs", "1", "--refiner-epochs", "1", "--imgsz", "160",
        "--export-imgsz", "160", "--batch", "4", "--val-fraction", "0.3",
    ]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    state = json.loads((out / "adapt.json").read_text())
    assert state["done"]["pseudo"]["used"] and state["done"]["pseudo"]["labelled"] >= 4
    assert "pseudo-labels of" in (out / "models" / "MODEL_CARD.md").read_text()
