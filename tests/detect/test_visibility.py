"""The keypoint visibility stage: its training samples, the tiny CI train -> export -> run
path inside the refiner cascade, clear errors, and the shipped stage on fixed frames."""

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from vibrack.detect.onnx_detector import DetectorError
from vibrack.detect.refine import MIN_CONFIDENCE, PATCH_PX, RefinerCascade, patch_side_px

REPO = Path(__file__).resolve().parents[2]
SHIPPED_REFINER = REPO / "weights" / "rack_refine.onnx"
SHIPPED_VISIBILITY = REPO / "weights" / "rack_visibility.onnx"


def test_samples_say_visible_for_v2_and_occluded_for_v1_centred_near_the_point():
    from vibrack.detect.visibility_train import OCCLUDED_REPEAT, make_visibility_samples

    image = np.full((200, 200, 3), 60, np.uint8)
    kp = np.zeros((10, 3))
    kp[:, 0], kp[:, 1] = np.linspace(40, 160, 10), 100.0
    kp[:, 2] = [2, 2, 1, 2, 0, 2, 1, 2, 2, 2]  # two occluded, one outside the image
    box = np.array([30.0, 60.0, 170.0, 140.0])
    P, K, Y = make_visibility_samples(
        [(image, [(box, kp)])], np.random.default_rng(0), 3, np.arange(10), augment=False
    )
    assert P.shape[1:] == (PATCH_PX, PATCH_PX, 3)
    assert 4 not in K  # no coordinates: no sample
    assert np.all(Y[np.isin(K, [2, 6])] == 0) and np.all(Y[~np.isin(K, [2, 6])] == 1)
    assert (K == 2).sum() == OCCLUDED_REPEAT * 3 and (K == 0).sum() == 3


@pytest.fixture(scope="module")
def tiny_visibility(tiny_dataset, tmp_path_factory):
    """One epoch of ``vibrack train-refiner --stage visibility`` on the tiny data set, in
    its own process (as a user runs it)."""
    out = tmp_path_factory.mktemp("visibility") / "tiny_visibility.onnx"
    cmd = [sys.executable, "-m", "vibrack.cli", "train-refiner", "--data", str(tiny_dataset.parent)]
    cmd += ["--out", str(out), "--epochs", "1", "--samples-per-point", "1"]
    cmd += ["--stage", "visibility"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    report = json.loads(out.with_suffix(".json").read_text())
    assert report["stage"] == "visibility" and report["epochs"] == 1
    assert 0 <= report["val_visible_called_visible"] <= 1
    return out


def test_the_cascade_runs_a_visibility_stage_last_moving_nothing(tiny_visibility, tiny_dataset):
    """Known by its file's metadata; it keeps the points where they are and lowers each
    confidence by its p of being seen (a point too unsure to refine is left alone)."""
    if not SHIPPED_REFINER.is_file():
        pytest.skip("no shipped refiner")
    from vibrack.detect.visibility import MIN_VISIBLE_PROB, VisibilityStage

    cascade = RefinerCascade([SHIPPED_REFINER, tiny_visibility])
    assert isinstance(cascade.stages[1], VisibilityStage)
    assert cascade.stages[1].patch_fraction == 0.16
    img = cv2.imread(str(next((tiny_dataset.parent / "images").rglob("*.jpg"))))
    kp = np.column_stack([np.linspace(50, 250, 10), np.linspace(80, 200, 10), np.ones(10)])
    kp[3, 2] = MIN_CONFIDENCE / 2
    box = np.array([40.0, 60.0, 260.0, 220.0])
    moved = cascade.stages[0].refine(img, kp, box)
    out = cascade.refine(img, kp, box)
    assert np.array_equal(out[:, :2], moved[:, :2])
    p = cascade.stages[1].visible_prob(img, moved, box)
    assert np.isnan(p[3]) and out[3, 2] == kp[3, 2]
    judged = np.arange(10) != 3
    assert np.all((p[judged] > 0) & (p[judged] < 1))
    assert np.allclose(out[judged, 2], kp[judged, 2] * np.maximum(p[judged], MIN_VISIBLE_PROB))
    assert patch_side_px(box, 0.16) < patch_side_px(box)


def test_a_refiner_is_not_a_visibility_stage_and_a_missing_file_says_so(tmp_path):
    from vibrack.detect.visibility import VisibilityStage

    with pytest.raises(DetectorError, match="no such visibility stage"):
        VisibilityStage(tmp_path / "vis.onnx")
    if SHIPPED_REFINER.is_file():
        with pytest.raises(DetectorError, match="not a visibility stage"):
            VisibilityStage(SHIPPED_REFINER)


@pytest.mark.skipif(not SHIPPED_VISIBILITY.is_file(), reason="no shipped visibility stage")
def test_the_shipped_stage_tells_hidden_junctions_on_fixed_frames():
    """Accuracy regression on seeded frames the training never saw (seed 4242, where
    the machine and a passer-by hide parts of the rack): of the refined points the
    simulator marks hidden most are called hidden, of the visible nearly none (measured
    61 hidden, 95.1 % called hidden; 339 visible, 98.5 % called visible; the pose
    model's own confidence calls none of the hidden ones hidden)."""
    from vibrack.detect.runtime import DEFAULT_REFINER, rack_detector
    from vibrack.detect.visibility import VisibilityStage
    from vibrack.pipeline.sources import SimulatorSource
    from vibrack.sim.scenario import Scenario

    det = rack_detector(refiner=DEFAULT_REFINER[:2])  # the points the stage is given
    stage = VisibilityStage(SHIPPED_VISIBILITY)
    p_seen, p_hidden = [], []
    for frame in SimulatorSource(Scenario(seed=4242, frames=40, fps=0.5)):
        lab = frame.meta["sim"].labels
        d = None if lab.box_xyxy is None else det.detect(frame.image)
        if d is None:
            continue
        p = stage.visible_prob(frame.image, d.keypoints, d.box_xyxy)
        v = lab.keypoints_2d[:, 2]
        p_seen.extend(p[v == 2])
        p_hidden.extend(p[v < 2])
    p_seen, p_hidden = np.array(p_seen), np.array(p_hidden)
    assert len(p_hidden) >= 10 and len(p_seen) >= 200, (len(p_hidden), len(p_seen))
    assert np.mean(p_seen >= 0.5) > 0.97, np.mean(p_seen >= 0.5)
    assert np.mean(p_hidden < 0.5) > 0.85, np.mean(p_hidden < 0.5)
