"""The written data set: layout, YOLO labels, COCO, ground truth, Ultralytics loading."""

import json

import numpy as np
import pytest
import yaml

from vibrack.datasets.coco import read_coco_keypoints
from vibrack.datasets.yolo import parse_label_line
from vibrack.sim.dataset import simulate
from vibrack.sim.scenario import Scenario


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim")
    sc = Scenario(
        seed=9, frames=5, sequences=2, val_fraction=0.5, camera={"width": 320, "height": 320}
    )
    summary = simulate(sc, out, video=True, quiet=True)
    import cv2

    from vibrack.viz.draw import dataset_contact_sheet

    sheet = dataset_contact_sheet(out, frames=8)
    assert sheet.shape == (2 * 320, 4 * 320, 3)  # 8 tiles of 320 px in rows of 4
    cv2.imwrite(str(out / "contact_sheet.png"), sheet)
    return out, summary


def test_layout_and_split(dataset):
    out, summary = dataset
    assert summary["train"] == 5 and summary["val"] == 5  # one sequence each: split by sequence
    for name in (
        "data.yaml",
        "annotations.json",
        "ground_truth.jsonl",
        "video.mp4",
        "contact_sheet.png",
        "scenario.yaml",
    ):
        assert (out / name).is_file(), name
    assert len(list((out / "images" / "train").glob("*.jpg"))) == 5
    spec = yaml.safe_load((out / "data.yaml").read_text())
    assert (
        spec["kpt_shape"] == [10, 3]
        and spec["names"] == {0: "rack"}
        and len(spec["flip_idx"]) == 10
    )


def test_yolo_labels_coco_and_ground_truth_agree(dataset):
    out, _ = dataset
    coco = read_coco_keypoints(out / "annotations.json")
    records = [json.loads(line) for line in (out / "ground_truth.jsonl").read_text().splitlines()]
    assert len(records) == 10
    for rec in records:
        W, H = rec["image_size"]
        kp = np.array(rec["keypoints_2d"])
        label = (
            (out / rec["image"].replace("images/", "labels/").replace(".jpg", ".txt"))
            .read_text()
            .strip()
        )
        box, kp_yolo = parse_label_line(label, W, H)
        np.testing.assert_allclose(kp_yolo[kp[:, 2] > 0], kp[kp[:, 2] > 0], atol=1e-3 * W)
        ((coco_box, coco_kp),) = coco[rec["image"]]
        np.testing.assert_allclose(coco_box, box, atol=1e-3 * W)
        np.testing.assert_allclose(coco_kp[:, 2], kp[:, 2])
        for key in (
            "split",
            "sequence",
            "t",
            "phase",
            "K",
            "angle_deg",
            "sensor_angle_deg",
            "keypoints_3d_cam",
            "rods_world",
            "sensors",
            "sensors_true",
        ):
            assert key in rec
        assert abs(rec["sensor_angle_deg"] - rec["angle_deg"]) < 10  # noisy Eq. 3 near the truth


def test_ultralytics_accepts_the_data_set(dataset):
    ultralytics = pytest.importorskip("ultralytics", reason="the detector extra is not installed")
    from ultralytics.data.utils import check_det_dataset

    out, _ = dataset
    info = check_det_dataset(str(out / "data.yaml"))
    assert info["kpt_shape"] == [10, 3] and info["nc"] == 1
    assert ultralytics.__version__.startswith("8.")


@pytest.mark.parametrize("backend", ["osmesa", "glx"])
def test_a_missing_gl_backend_is_one_clear_line(tmp_path, backend):
    import os
    import subprocess
    import sys

    env = dict(os.environ, MUJOCO_GL=backend, DISPLAY="")
    code = "from vibrack.cli import main; main()"
    proc = subprocess.run(
        [sys.executable, "-c", code, "simulate", "--out", str(tmp_path / "x"), "--frames", "1"],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert proc.returncode == 2
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("error: ") and "MUJOCO_GL=egl" in last and "Traceback" not in proc.stderr


def test_crop_dataset_oversamples_end_on_views_of_the_training_split(dataset, tmp_path):
    import shutil

    from vibrack.datasets.crops import angles_by_stem, make_crop_dataset

    out, _ = dataset
    angles = angles_by_stem(out)
    train = sorted(p.stem for p in (out / "images" / "train").glob("*.jpg"))
    cut_deg = sorted(abs(angles[s]) for s in train)[2]  # the 3 largest |theta| qualify
    make_crop_dataset(out, tmp_path / "c", size=128, seed=1, end_on_deg=cut_deg, end_on_copies=2)
    crops = sorted(p.stem for p in (tmp_path / "c" / "images" / "train").glob("*.jpg"))
    extra = [s for s in train if abs(angles[s]) >= cut_deg]
    assert len(extra) == 3 and len(crops) == 5 + 2 * 3
    assert {f"{s}_x{k}" for s in extra for k in (1, 2)} <= set(crops)
    assert len(list((tmp_path / "c" / "images" / "val").glob("*.jpg"))) == 5  # val untouched
    assert len(list((tmp_path / "c" / "labels" / "train").glob("*.txt"))) == len(crops)
    # without the simulator's ground truth there are no angles: an error, not a silent no-op
    bare = tmp_path / "bare"
    shutil.copytree(out, bare, ignore=shutil.ignore_patterns("ground_truth.jsonl"))
    with pytest.raises(ValueError, match="ground_truth.jsonl"):
        make_crop_dataset(bare, tmp_path / "d", end_on_deg=60, end_on_copies=1)


def test_crop_dataset_keeps_the_labels(dataset, tmp_path):
    from vibrack.datasets.crops import make_crop_dataset

    out, _ = dataset
    spec = make_crop_dataset(out, tmp_path / "crops", size=256, whole_fraction=0.0, seed=1)
    assert spec.is_file()
    crops = sorted((tmp_path / "crops" / "labels" / "val").glob("*.txt"))
    assert len(crops) == 5
    for lab in crops:
        box, kp = parse_label_line(lab.read_text().strip(), 256, 256)
        # the rack fills the crop: its box is 1 / 1.4 of the side along its larger extent
        assert 0.6 < max(box[2] - box[0], box[3] - box[1]) / 256 < 0.8
        assert np.all(kp[kp[:, 2] > 0, :2] >= -0.5) and np.all(kp[kp[:, 2] > 0, :2] <= 255.5)
