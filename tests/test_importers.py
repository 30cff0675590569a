"""Importing COCO keypoints (CVAT / Label Studio): every bad label is reported."""

import json

import cv2
import numpy as np

from vibrack.datasets.coco import category
from vibrack.datasets.importers import import_coco
from vibrack.datasets.yolo import parse_label_line
from vibrack.rack import KEYPOINT_NAMES


def write_coco(tmp_path, shuffled_names=False):
    imgs = tmp_path / "imgs"
    imgs.mkdir()
    for i in range(4):
        cv2.imwrite(str(imgs / f"f{i}.jpg"), np.zeros((120, 160, 3), np.uint8))
    cat = category()
    order = list(range(10))
    if shuffled_names:
        order = [3, 1, 2, 0, 4, 5, 6, 7, 9, 8]
        cat["keypoints"] = [KEYPOINT_NAMES[i].upper().replace("_", " ") for i in order]
    good = [[10.0 + 10 * i, 20.0 + 5 * i, 2] for i in range(10)]
    flat = [v for k in order for v in good[k]]
    bad_out = list(flat)
    bad_out[0] = 500.0  # point outside the image
    anns = [
        {"id": 1, "image_id": 1, "category_id": 1, "keypoints": flat, "bbox": [5, 15, 110, 70]},
        {"id": 2, "image_id": 2, "category_id": 1, "keypoints": bad_out, "bbox": [5, 15, 110, 70]},
        {
            "id": 3,
            "image_id": 3,
            "category_id": 1,
            "keypoints": flat[:27],
            "bbox": [5, 15, 110, 70],
        },
        {"id": 4, "image_id": 4, "category_id": 1, "keypoints": flat, "bbox": [5, 15, -3, 70]},
    ]
    images = [
        {"id": i + 1, "file_name": f"f{i}.jpg", "width": 160, "height": 120} for i in range(4)
    ]
    images.append({"id": 5, "file_name": "missing.jpg", "width": 160, "height": 120})
    path = tmp_path / "coco.json"
    path.write_text(json.dumps({"images": images, "annotations": anns, "categories": [cat]}))
    return path, imgs, good


def test_import_reports_every_bad_label_and_keeps_the_good(tmp_path):
    path, imgs, good = write_coco(tmp_path)
    rep = import_coco(path, imgs, tmp_path / "out", val_fraction=0.0)
    assert rep.images == 5 and rep.annotations == 4 and rep.imported == 1
    text = "\n".join(rep.problems)
    assert "annotation 2: points [1] lie outside" in text
    assert "annotation 3: 9 keypoints, expected 10" in text
    assert "annotation 4: box of non-positive size" in text
    assert "missing.jpg: file not found" in text
    assert (tmp_path / "out" / "import_report.txt").read_text().count("\n") >= 4
    _, kp = parse_label_line(
        (tmp_path / "out" / "labels" / "train" / "f0.txt").read_text(), 160, 120
    )
    np.testing.assert_allclose(kp, np.array(good), atol=1e-3)


def test_keypoints_are_matched_by_name(tmp_path):
    path, imgs, good = write_coco(tmp_path, shuffled_names=True)
    import_coco(path, imgs, tmp_path / "out", val_fraction=0.0)
    _, kp = parse_label_line(
        (tmp_path / "out" / "labels" / "train" / "f0.txt").read_text(), 160, 120
    )
    np.testing.assert_allclose(kp, np.array(good), atol=1e-3)
