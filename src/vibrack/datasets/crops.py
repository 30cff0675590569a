"""Rack-centred crops of a YOLO-pose data set, for the crop stage of the detector.

At run time the detector tracks the rack's box and runs the pose model on a square
crop around it (``vibrack.detect.tracker``), so the rack fills most of the model's
input.  This module makes the matching training data: for every labelled image a
square crop around its box, side = max(w, h) x U(scale range), centre jittered, resized
to ``size``; labels transformed, points falling outside the crop get v = 0.  A share of
images is also kept whole (letterboxed to ``size``) so the same model finds the rack
when there is no track yet.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import yaml

from vibrack.datasets.yolo import SPLITS, label_line, parse_label_line, write_data_yaml

#: crop side as a multiple of the box's larger side (the tracker uses the middle)
CROP_SCALE = (1.2, 1.6)
CENTRE_JITTER = 0.08  # of the crop side


def square_crop(box_xyxy: np.ndarray, scale: float, shift: np.ndarray | None = None) -> np.ndarray:
    """Square region (x0, y0, side) around a box: side = scale * max(w, h), centre moved
    by ``shift`` (2,) crop sides."""
    shift = np.zeros(2) if shift is None else shift
    x0, y0, x1, y1 = box_xyxy
    side = scale * max(x1 - x0, y1 - y0, 1.0)
    cx, cy = (x0 + x1) / 2 + shift[0] * side, (y0 + y1) / 2 + shift[1] * side
    return np.array([cx - side / 2, cy - side / 2, side])


def cut(image: np.ndarray, region: np.ndarray, size: int) -> np.ndarray:
    """The square region (x0, y0, side) of ``image`` resized to size x size (pixels outside
    the image filled grey); one affine warp, so it is exact to the pixel convention."""
    x0, y0, side = region
    s = size / side
    # pixel centres: output u = (x - x0) * s + (s - 1) / 2 maps centres onto centres
    M = np.array([[s, 0, -x0 * s + (s - 1) / 2], [0, s, -y0 * s + (s - 1) / 2]])
    return cv2.warpAffine(
        image, M, (size, size), flags=cv2.INTER_LINEAR, borderValue=(114, 114, 114)
    )


def to_crop(points_xy: np.ndarray, region: np.ndarray, size: int) -> np.ndarray:
    x0, y0, side = region
    s = size / side
    return (points_xy - [x0, y0]) * s + (s - 1) / 2


def from_crop(points_xy: np.ndarray, region: np.ndarray, size: int) -> np.ndarray:
    x0, y0, side = region
    s = size / side
    return (points_xy - (s - 1) / 2) / s + [x0, y0]


def angles_by_stem(src: Path) -> dict[str, float]:
    """Image stem -> ground-truth rotation angle (degrees) from ``src/ground_truth.jsonl``
    (written by ``vibrack simulate``); empty when the data set has none (real images)."""
    path = Path(src) / "ground_truth.jsonl"
    if not path.is_file():
        return {}
    out = {}
    for line in path.read_text().splitlines():
        if line.strip():
            g = json.loads(line)
            out[Path(g["image"]).stem] = float(g["angle_deg"])
    return out


def make_crop_dataset(
    src: Path,
    out: Path,
    size: int = 320,
    whole_fraction: float = 0.3,
    seed: int = 0,
    end_on_deg: float | None = None,
    end_on_copies: int = 0,
) -> Path:
    """Write the crop data set of ``src`` (a data set root) into ``out``; returns its data.yaml.

    ``end_on_deg`` / ``end_on_copies``: training images whose |rotation angle| is at least
    ``end_on_deg`` get ``end_on_copies`` more crops each (other scale and centre jitter,
    named ``<stem>_x<k>``).  Seen end-on (|theta| near 90 degrees) the near and far rods
    overlap and the pose model confuses them; those views are a minority of a vibration
    run, so they are oversampled.  Needs the simulator's ground_truth.jsonl.
    """
    rng = np.random.default_rng(seed)
    src, out = Path(src), Path(out)
    spec = yaml.safe_load((src / "data.yaml").read_text())
    root = Path(spec.get("path") or src)
    angles = angles_by_stem(src) if end_on_deg is not None and end_on_copies > 0 else {}
    if end_on_deg is not None and end_on_copies > 0 and not angles:
        raise ValueError(
            f"{src}: no ground_truth.jsonl, so no angles to oversample end-on views by"
        )
    if out.exists():
        shutil.rmtree(out)
    for split in SPLITS:
        (out / "images" / split).mkdir(parents=True)
        (out / "labels" / split).mkdir(parents=True)
        for img_path in sorted((root / spec[split]).glob("*.jpg")):
            image = cv2.imread(str(img_path))
            label = Path(str(img_path).replace("/images/", "/labels/")).with_suffix(".txt")
            lines = [ln for ln in label.read_text().splitlines() if ln.strip()]
            stem = img_path.stem
            copies = 1
            if split == "train" and abs(angles.get(stem, 0.0)) >= (end_on_deg or np.inf):
                copies += end_on_copies
            for k in range(copies):
                name = stem if k == 0 else f"{stem}_x{k}"
                _write_crop(image, lines, out, split, name, size, whole_fraction, rng)
    return write_data_yaml(out)


def _write_crop(
    image: np.ndarray,
    lines: list[str],
    out: Path,
    split: str,
    name: str,
    size: int,
    whole_fraction: float,
    rng: np.random.Generator,
) -> None:
    """One crop of ``image`` (its label ``lines``) written as ``out/{images,labels}/split/name``."""
    H, W = image.shape[:2]
    if not lines or (split == "train" and rng.random() < whole_fraction):
        region = np.array([0.0, -(W - H) / 2, W]) if W >= H else np.array([-(H - W) / 2, 0.0, H])
    else:
        box, _ = parse_label_line(lines[0], W, H)
        shift = rng.uniform(-CENTRE_JITTER, CENTRE_JITTER, 2) if split == "train" else np.zeros(2)
        scale = rng.uniform(*CROP_SCALE) if split == "train" else float(np.mean(CROP_SCALE))
        region = square_crop(box, scale, shift)
    cv2.imwrite(
        str(out / "images" / split / f"{name}.jpg"),
        cut(image, region, size),
        [cv2.IMWRITE_JPEG_QUALITY, 92],
    )
    with (out / "labels" / split / f"{name}.txt").open("w") as fh:
        for ln in lines:
            box, kp = parse_label_line(ln, W, H)
            corners = to_crop(box.reshape(2, 2), region, size)
            new_box = np.clip(corners.reshape(-1), 0, size - 1)
            if np.any(new_box[2:] - new_box[:2] <= 1):
                continue
            kp = kp.copy()
            kp[:, :2] = to_crop(kp[:, :2], region, size)
            outside = np.any((kp[:, :2] < -0.5) | (kp[:, :2] > size - 0.5), axis=1)
            kp[outside | (kp[:, 2] == 0)] = 0.0
            fh.write(label_line(new_box, kp, size, size) + "\n")
