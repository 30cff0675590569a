"""The keypoint refiner: patch geometry, training samples, the tiny CI train -> export ->
run path, and the shipped refiner's gain on fixed seeded frames."""

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from vibrack.detect.onnx_detector import DetectorError
from vibrack.detect.refine import (
    MIN_CONFIDENCE,
    PATCH_PX,
    KeypointRefiner,
    cut_patches,
    patch_side_px,
)

REPO = Path(__file__).resolve().parents[2]
SHIPPED_POSE = REPO / "weights" / "rack_pose.onnx"
SHIPPED_REFINER = REPO / "weights" / "rack_refine.onnx"
SHIPPED_FINE = REPO / "weights" / "rack_refine_fine.onnx"


@pytest.mark.parametrize("side", [PATCH_PX, 2 * PATCH_PX, 0.5 * PATCH_PX])
def test_patch_centre_is_the_requested_point(side):
    """A bright pixel at the requested centre lands on the patch centre (P - 1) / 2,
    at any scale: the warp maps pixel centres onto pixel centres."""
    img = np.zeros((200, 200, 3), np.uint8)
    cv2.circle(img, (90, 110), 6, (255, 255, 255), -1, lineType=cv2.LINE_8)
    (patch,) = cut_patches(img, np.array([[90.0, 110.0]]), side)
    g = patch[..., 0].astype(float)
    ys, xs = np.mgrid[:PATCH_PX, :PATCH_PX]
    centroid = np.array([(g * xs).sum(), (g * ys).sum()]) / g.sum()
    assert np.allclose(centroid, (PATCH_PX - 1) / 2, atol=0.05)


def test_patch_side_follows_the_box():
    assert patch_side_px(np.array([0, 0, 300, 100])) == pytest.approx(0.32 * 300)
    assert patch_side_px(np.array([0, 0, 300, 100]), 0.16) == pytest.approx(0.16 * 300)
    assert patch_side_px(np.array([0, 0, 10, 10])) == 16.0  # floor for tiny boxes


@pytest.mark.parametrize("stage", ["coarse", "fine"])
def test_training_targets_point_at_the_true_keypoint(stage):
    """Every sample's target offset points at its keypoint's dot in the patch, mirrored
    samples included (their index is the flip_idx partner), for each stage's patch."""
    from vibrack.detect.refine_train import STAGES, make_samples

    recipe = STAGES[stage]

    img = np.zeros((400, 400, 3), np.uint8)
    kp = np.zeros((10, 3))
    for k in range(10):
        kp[k] = (60 + 30 * k, 120 + 17 * k, 2)
        cv2.circle(img, (int(kp[k, 0]), int(kp[k, 1])), 2, (10 * (k + 1),) * 3, -1)
    box = np.array([40.0, 100.0, 360.0, 300.0])
    flip_idx = np.array([1, 0, 3, 2, 5, 4, 7, 6, 9, 8])
    P, K, T, half = make_samples(
        [(img, [(box, kp)])], np.random.default_rng(0), 6, flip_idx, augment=True, recipe=recipe
    )
    assert len(P) > 40 and np.all(np.abs(T) < 1)
    flipped = 0
    for patch, k, t, h in zip(P, K, T, half, strict=True):
        # the stage's own patch, with the box-side jitter
        assert 0.9 <= h / (patch_side_px(box, recipe.patch_fraction) / 2) <= 1.1
        u, v = (PATCH_PX - 1) / 2 + t * PATCH_PX / 2  # where the true point is
        level = int(patch[int(round(v)), int(round(u)), 0])
        owner = level // 10 - 1  # the keypoint whose dot this is
        assert k in (owner, flip_idx[owner])
        flipped += k != owner
    assert 0.2 < flipped / len(P) < 0.8


def test_cli_defaults_are_the_shipped_recipe():
    import inspect

    from vibrack.cli.detect import train_refiner_cmd
    from vibrack.detect.refine_train import EPOCHS, SAMPLES_PER_POINT

    params = inspect.signature(train_refiner_cmd).parameters
    assert params["epochs"].default == EPOCHS
    assert params["samples_per_point"].default == SAMPLES_PER_POINT


def test_missing_or_wrong_refiner_file_is_one_clear_error(tmp_path):
    with pytest.raises(DetectorError, match="train-refiner"):
        KeypointRefiner(tmp_path / "nope.onnx")
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not a model")
    with pytest.raises(DetectorError, match="not a usable ONNX model"):
        KeypointRefiner(bad)
    if SHIPPED_POSE.is_file():
        with pytest.raises(DetectorError, match="not a keypoint refiner"):
            KeypointRefiner(SHIPPED_POSE)


@pytest.fixture(scope="module")
def tiny_refiner(tiny_dataset, tmp_path_factory):
    """One epoch of ``vibrack train-refiner`` on the tiny data set, in its own process
    (as a user runs it; see tiny_run in conftest on torch beside MuJoCo's EGL)."""
    out = tmp_path_factory.mktemp("refiner") / "tiny_refine.onnx"
    cmd = [sys.executable, "-m", "vibrack.cli", "train-refiner", "--data", str(tiny_dataset.parent)]
    cmd += ["--out", str(out), "--epochs", "1", "--samples-per-point", "2"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert '"val_err_px"' in proc.stdout
    report = json.loads(out.with_suffix(".json").read_text())  # the model card reads it
    assert report["epochs"] == 1 and report["samples_per_point"] == 2 and report["hours"] > 0
    return out


def test_tiny_refiner_trains_exports_and_runs(tiny_refiner, tiny_dataset):
    ref = KeypointRefiner(tiny_refiner)
    img = cv2.imread(str(next((tiny_dataset.parent / "images").rglob("*.jpg"))))
    kp = np.column_stack([np.linspace(50, 250, 10), np.linspace(80, 200, 10), np.ones(10)])
    kp[3, 2] = MIN_CONFIDENCE / 2  # too unsure to move
    out = ref.refine(img, kp, np.array([40.0, 60.0, 260.0, 220.0]))
    assert out.shape == (10, 3) and np.isfinite(out).all()
    assert np.array_equal(out[:, 2], kp[:, 2])  # confidences are the pose model's
    assert np.array_equal(out[3], kp[3])
    # a move is bounded by the patch: at most ~half a patch side per pass
    side = patch_side_px(np.array([40.0, 60.0, 260.0, 220.0]))
    assert np.all(np.linalg.norm(out[:, :2] - kp[:, :2], axis=1) <= side * 0.75)


def test_evaluate_detector_with_the_tiny_refiner(tiny_refiner, tiny_dataset):
    if not SHIPPED_POSE.is_file():
        pytest.skip("no shipped pose weights")
    from vibrack.detect.evaluate import evaluate_detector

    s = evaluate_detector(tiny_dataset.parent, SHIPPED_POSE, quiet=True, refiner=tiny_refiner)
    assert s["refiner"] == tiny_refiner.name and np.isfinite(s["latency_ms"])


@pytest.fixture(scope="module")
def tiny_fine_refiner(tiny_dataset, tmp_path_factory):
    """One epoch of ``vibrack train-refiner --stage fine`` on the tiny data set, at half the
    shipped width (``--width 8``: the cascade takes any width)."""
    out = tmp_path_factory.mktemp("refiner") / "tiny_refine_fine.onnx"
    cmd = [sys.executable, "-m", "vibrack.cli", "train-refiner", "--data", str(tiny_dataset.parent)]
    cmd += ["--out", str(out), "--epochs", "1", "--samples-per-point", "2", "--stage", "fine"]
    cmd += ["--width", "8"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    report = json.loads(out.with_suffix(".json").read_text())
    assert report["stage"] == "fine" and report["patch_fraction"] == 0.16
    assert report["width"] == 8
    import onnx

    first_conv = next(n for n in onnx.load(str(out)).graph.node if n.op_type == "Conv")
    weights = {t.name: t for t in onnx.load(str(out)).graph.initializer}
    assert weights[first_conv.input[1]].dims[0] == 8  # 8 output channels
    return out


def test_a_stage_reads_its_patch_from_its_file_and_the_cascade_runs_both(
    tiny_refiner, tiny_fine_refiner, tiny_dataset
):
    """The fine stage's file says 0.16 (a file without the key is a coarse stage, 0.32);
    the cascade moves points by at most what its two patches allow, in that order."""
    from vibrack.detect.refine import RefinerCascade
    from vibrack.detect.runtime import refiner_name

    assert KeypointRefiner(tiny_refiner).patch_fraction == 0.32
    assert KeypointRefiner(tiny_fine_refiner).patch_fraction == 0.16
    cascade = RefinerCascade([tiny_refiner, tiny_fine_refiner])
    assert refiner_name([tiny_refiner, tiny_fine_refiner]) == cascade.name
    assert cascade.name == "tiny_refine.onnx + tiny_refine_fine.onnx"
    img = cv2.imread(str(next((tiny_dataset.parent / "images").rglob("*.jpg"))))
    kp = np.column_stack([np.linspace(50, 250, 10), np.linspace(80, 200, 10), np.ones(10)])
    box = np.array([40.0, 60.0, 260.0, 220.0])
    coarse = cascade.stages[0].refine(img, kp, box)
    both = cascade.refine(img, kp, box)
    fine_side = patch_side_px(box, 0.16)
    assert np.allclose(both, cascade.stages[1].refine(img, coarse, box))
    assert np.all(np.linalg.norm(both[:, :2] - coarse[:, :2], axis=1) <= fine_side * 0.75)
    with pytest.raises(DetectorError, match="at least one stage"):
        RefinerCascade([])


def test_refiner_option_takes_stages_in_order_and_names_a_missing_one(
    tmp_path, tiny_refiner, capsys
):
    import typer

    from vibrack.cli.core import refiner_path

    assert refiner_path("none") is None
    assert refiner_path(f"{tiny_refiner}, {tiny_refiner}") == (tiny_refiner, tiny_refiner)
    with pytest.raises(typer.Exit):
        refiner_path(f"{tiny_refiner},{tmp_path / 'fine.onnx'}")
    assert "fine.onnx: no such refiner model" in capsys.readouterr().err


@pytest.mark.skipif(not SHIPPED_REFINER.is_file(), reason="no shipped refiner")
def test_shipped_refiner_brings_keypoints_closer_on_fixed_frames():
    """Accuracy regression on seeded frames the training never saw: the shipped pose
    model's keypoints, refined, are at least 30 % closer to the truth (measured: about
    half the error) and within 5 px on average."""
    from vibrack.detect.runtime import rack_detector
    from vibrack.pipeline.sources import SimulatorSource
    from vibrack.sim.scenario import Scenario

    sc = Scenario(seed=4242, frames=16)
    plain, refined = rack_detector(refiner=None), rack_detector()
    err_plain, err_refined = [], []
    for frame in SimulatorSource(sc):
        lab = frame.meta["sim"].labels
        if lab.box_xyxy is None:
            continue
        gt = lab.keypoints_2d
        vis = gt[:, 2] == 2
        for det, errs in ((plain, err_plain), (refined, err_refined)):
            d = det.detect(frame.image)
            if d is not None:
                errs.extend(np.linalg.norm(d.keypoints[vis, :2] - gt[vis, :2], axis=1))
    assert refined.last_mode == "crop+refine"  # tracked after the first frame, then refined
    assert len(err_refined) >= 100
    e0, e1 = float(np.mean(err_plain)), float(np.mean(err_refined))
    assert e1 < 0.7 * e0, (e0, e1)
    assert e1 < 5.0, (e0, e1)


@pytest.mark.skipif(not SHIPPED_FINE.is_file(), reason="no shipped fine stage")
def test_the_fine_stage_brings_the_coarse_stages_keypoints_closer_on_fixed_frames():
    """Accuracy regression of the second stage on seeded frames the training never saw:
    visible keypoints at least 30 % closer than after the coarse stage alone (measured
    0.87 -> 0.48 px mean) and under 0.53 px on average (the earlier fine stage, 24
    epochs on a quarter of the frames, gave 0.57 px: this fails on it)."""
    from vibrack.detect.runtime import rack_detector
    from vibrack.pipeline.sources import SimulatorSource
    from vibrack.sim.scenario import Scenario

    coarse, both = rack_detector(refiner=SHIPPED_REFINER), rack_detector()
    errs: dict[str, list] = {"coarse": [], "both": []}
    for frame in SimulatorSource(Scenario(seed=4242, frames=16)):
        lab = frame.meta["sim"].labels
        if lab.box_xyxy is None:
            continue
        vis = lab.keypoints_2d[:, 2] == 2
        for name, det in (("coarse", coarse), ("both", both)):
            d = det.detect(frame.image)
            if d is not None:
                e = np.linalg.norm(d.keypoints[vis, :2] - lab.keypoints_2d[vis, :2], axis=1)
                errs[name].extend(e)
    assert len(errs["both"]) >= 100
    e0, e1 = float(np.mean(errs["coarse"])), float(np.mean(errs["both"]))
    assert e1 < 0.7 * e0 and e1 < 0.53, (e0, e1)


@pytest.mark.skipif(not SHIPPED_REFINER.is_file(), reason="no shipped refiner")
def test_a_refiner_file_without_a_patch_fraction_is_a_coarse_stage():
    import onnx

    from vibrack.detect.refine import PATCH_FRACTION_KEY

    meta = {p.key for p in onnx.load(str(SHIPPED_REFINER), load_external_data=False).metadata_props}
    assert PATCH_FRACTION_KEY not in meta  # trained before stages had one
    assert KeypointRefiner(SHIPPED_REFINER).patch_fraction == 0.32


@pytest.mark.skipif(not SHIPPED_REFINER.is_file(), reason="no shipped refiner")
def test_mirror_averaging_makes_the_refiner_left_right_equivariant():
    """Refining a mirrored frame (keypoints mirrored and relabelled with FLIP_IDX) gives
    the mirror of the refined frame, to float precision: the network's own left-right
    bias cancels.  Without the averaging it does not (the measured bias, over 0.1 px)."""
    from vibrack.pipeline.sources import SimulatorSource
    from vibrack.rack import FLIP_IDX
    from vibrack.sim.scenario import Scenario

    frame = next(iter(SimulatorSource(Scenario(seed=4242, frames=1))))
    lab = frame.meta["sim"].labels
    img, W = frame.image, frame.image.shape[1]
    rng = np.random.default_rng(0)
    kp = np.column_stack([lab.keypoints_2d[:, :2] + rng.normal(0, 3, (10, 2)), np.ones(10)])
    box = np.asarray(lab.box_xyxy, float)

    def mirrored(points):  # pixel centres: x -> W - 1 - x, keypoint k shows FLIP_IDX[k]
        out = points[list(FLIP_IDX)].copy()
        out[:, 0] = W - 1 - out[:, 0]
        return out

    box_m = np.array([W - 1 - box[2], box[1], W - 1 - box[0], box[3]])
    gaps = {}
    for mirror in (True, False):
        ref = KeypointRefiner(SHIPPED_REFINER, mirror=mirror)
        a = ref.refine(img, kp, box)
        b = ref.refine(np.ascontiguousarray(img[:, ::-1]), mirrored(kp), box_m)
        gaps[mirror] = float(np.abs(mirrored(a)[:, :2] - b[:, :2]).max())
    assert gaps[True] < 1e-3, gaps
    assert gaps[False] > 0.1, gaps


@pytest.mark.parametrize("threads", [1, 2])
def test_every_stage_and_the_pose_model_run_on_the_threads_asked_for(threads):
    """The run-time detector's sessions get the thread counts it is given (the defaults
    POSE_THREADS and REFINER_THREADS: one each, a core per pipeline stage)."""
    from vibrack.detect.runtime import POSE_THREADS, REFINER_THREADS, rack_detector

    det = rack_detector(threads=threads, refiner_threads=threads)
    sessions = [det.detector.detector.session, *(s.session for s in det.refiner.stages)]
    assert [s.get_session_options().intra_op_num_threads for s in sessions] == [threads] * 4
    default = rack_detector()
    assert default.detector.detector.session.get_session_options().intra_op_num_threads == (
        POSE_THREADS
    )
    assert {
        s.session.get_session_options().intra_op_num_threads for s in default.refiner.stages
    } == {REFINER_THREADS}


def test_refiner_stages_run_with_the_pose_model_give_the_same_keypoints():
    """``stages_in_locate`` moves refiner stages into ``locate`` (the stage run a frame
    ahead); ``refine_located(locate(f))`` and ``detect(f)`` give the same keypoints as
    with every stage in ``refine_located``, and ``locate`` alone differs (the coarse
    stage did run in it)."""
    from vibrack.detect.runtime import rack_detector
    from vibrack.pipeline.sources import SimulatorSource
    from vibrack.sim.scenario import Scenario

    frames = [f.image for f in SimulatorSource(Scenario(seed=4242, frames=4))]
    split, whole = rack_detector(stages_in_locate=1), rack_detector(stages_in_locate=0)
    assert split.stages_in_locate == 1 and whole.stages_in_locate == 0
    answered = 0
    for image in frames:
        a_loc, b_loc = split.locate(image), whole.locate(image)
        if a_loc is None:
            assert b_loc is None
            continue
        assert not np.allclose(a_loc.keypoints[:, :2], b_loc.keypoints[:, :2], atol=1e-3)
        a, b = split.refine_located(image, a_loc), whole.refine_located(image, b_loc)
        np.testing.assert_allclose(a.keypoints, b.keypoints, atol=1e-4)
        answered += 1
    assert answered >= 3
