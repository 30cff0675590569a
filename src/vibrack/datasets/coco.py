"""COCO keypoints (the format CVAT and Label Studio export), written and read.

One category ``rack`` with the 10 keypoint names and the skeleton (1-based, as COCO
numbers keypoints); an annotation per rack with ``keypoints`` as a flat
[x1, y1, v1, ...] list (pixels), ``num_keypoints`` (labelled ones, v > 0), ``bbox``
[x, y, w, h] and ``area``.  Parsed here without pycocotools.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from vibrack.rack import KEYPOINT_NAMES, NUM_KEYPOINTS, SKELETON


def category() -> dict:
    return {
        "id": 1,
        "name": "rack",
        "supercategory": "vibrator",
        "keypoints": list(KEYPOINT_NAMES),
        "skeleton": [[a + 1, b + 1] for a, b in SKELETON],
    }


class CocoWriter:
    """Accumulates images and annotations; :meth:`write` saves the JSON."""

    def __init__(self) -> None:
        self.images: list[dict] = []
        self.annotations: list[dict] = []

    def add(self, file_name: str, width: int, height: int, box_xyxy, keypoints) -> int:
        """Add an image and (if ``box_xyxy`` is not None) its rack; returns the image id."""
        image_id = len(self.images) + 1
        self.images.append(
            {"id": image_id, "file_name": file_name, "width": width, "height": height}
        )
        if box_xyxy is not None:
            x0, y0, x1, y1 = (float(v) for v in box_xyxy)
            kp = np.asarray(keypoints, float)
            flat = []
            for x, y, v in kp:
                flat += (
                    [0.0, 0.0, 0] if v == 0 else [round(float(x), 3), round(float(y), 3), int(v)]
                )
            self.annotations.append(
                {
                    "id": len(self.annotations) + 1,
                    "image_id": image_id,
                    "category_id": 1,
                    "bbox": [x0, y0, x1 - x0, y1 - y0],
                    "area": (x1 - x0) * (y1 - y0),
                    "iscrowd": 0,
                    "keypoints": flat,
                    "num_keypoints": int(np.sum(kp[:, 2] > 0)),
                }
            )
        return image_id

    def write(self, path: Path) -> None:
        doc = {"images": self.images, "annotations": self.annotations, "categories": [category()]}
        Path(path).write_text(json.dumps(doc), encoding="utf-8")


def read_coco_keypoints(path: Path) -> dict[str, list[tuple[np.ndarray, np.ndarray]]]:
    """file_name -> [(box_xyxy (4,), keypoints (10, 3)), ...] from a COCO keypoints file.

    Raises:
        ValueError: a missing section, or an annotation with a wrong keypoint count.
    """
    doc = json.loads(Path(path).read_text(encoding="utf-8"))
    for key in ("images", "annotations", "categories"):
        if key not in doc:
            raise ValueError(f"{path}: not a COCO file (no {key!r})")
    names = {img["id"]: img["file_name"] for img in doc["images"]}
    out: dict[str, list] = {name: [] for name in names.values()}
    for ann in doc["annotations"]:
        kp = np.asarray(ann["keypoints"], float)
        if kp.size != 3 * NUM_KEYPOINTS:
            raise ValueError(
                f"annotation {ann.get('id')}: {kp.size // 3} keypoints, expected {NUM_KEYPOINTS}"
            )
        x, y, w, h = ann["bbox"]
        out[names[ann["image_id"]]].append(
            (np.array([x, y, x + w, y + h]), kp.reshape(NUM_KEYPOINTS, 3))
        )
    return out
