"""Ultralytics YOLO-pose data sets.

Layout: ``DIR/data.yaml``, ``DIR/images/{train,val}/*.jpg``, ``DIR/labels/{train,val}/*.txt``.
A label line per rack: ``0 cx cy w h x1 y1 v1 ... x10 y10 v10`` with coordinates
normalised by the image width / height and v in {0, 1, 2} (0 = not labelled: outside
the image; 1 = occluded; 2 = visible), as Ultralytics reads them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from vibrack.rack import FLIP_IDX, KEYPOINT_NAMES, KPT_OKS_SIGMAS, NUM_KEYPOINTS

SPLITS = ("train", "val")


def sequence_of(image_stem: str) -> str:
    """The camera sequence of an image named ``<sequence>_<frame>`` (as ``vibrack
    simulate`` names them); a name without ``_`` is one camera of its own, "camera"."""
    return image_stem.rsplit("_", 1)[0] if "_" in image_stem else "camera"


def write_data_yaml(root: Path) -> Path:
    """``data.yaml`` for a data set rooted at ``root`` (absolute path: Ultralytics
    resolves a relative one against its own data-sets folder)."""
    root = Path(root).resolve()
    spec = {
        "path": str(root),
        "train": "images/train",
        "val": "images/val",
        "kpt_shape": [NUM_KEYPOINTS, 3],
        "flip_idx": list(FLIP_IDX),
        "kpt_names": {0: list(KEYPOINT_NAMES)},
        "kpt_oks_sigmas": list(KPT_OKS_SIGMAS),
        "names": {0: "rack"},
    }
    path = root / "data.yaml"
    path.write_text(yaml.safe_dump(spec, sort_keys=False), encoding="utf-8")
    return path


def label_line(box_xyxy: np.ndarray, keypoints: np.ndarray, width: int, height: int) -> str:
    """One rack as a YOLO-pose label line.

    Args:
        box_xyxy: (4,) pixels.
        keypoints: (10, 3) x, y pixels and v; points with v = 0 are written as 0 0 0.
    """
    x0, y0, x1, y1 = box_xyxy
    vals = [(x0 + x1) / 2 / width, (y0 + y1) / 2 / height, (x1 - x0) / width, (y1 - y0) / height]
    for x, y, v in keypoints:
        vals += [0.0, 0.0, 0] if v == 0 else [x / width, y / height, int(v)]
    return "0 " + " ".join(f"{v:.6f}" if isinstance(v, float) else str(v) for v in vals)


def parse_label_line(line: str, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`label_line`: (box_xyxy (4,), keypoints (10, 3)) in pixels."""
    vals = [float(v) for v in line.split()]
    if len(vals) != 5 + 3 * NUM_KEYPOINTS:
        raise ValueError(f"a pose label has {5 + 3 * NUM_KEYPOINTS} values, got {len(vals)}")
    cx, cy, w, h = vals[1:5]
    box = np.array(
        [(cx - w / 2) * width, (cy - h / 2) * height, (cx + w / 2) * width, (cy + h / 2) * height]
    )
    kp = np.array(vals[5:]).reshape(NUM_KEYPOINTS, 3)
    kp[:, 0] *= width
    kp[:, 1] *= height
    return box, kp
