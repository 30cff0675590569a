"""Import real annotations: COCO keypoints (as CVAT's "COCO Keypoints 1.0" and Label
Studio's COCO export write them) into our YOLO-pose layout, with a validator.

Every problem is reported, one line per label, and nothing is dropped silently: an
annotation with a fault is left out of the data set *and* listed in
``DIR/import_report.txt`` and in the returned report.  Checks: the category carries
10 keypoints (matched to ours by name when the names are ours, in any order; else
taken in the file's order, which the report says); v in {0, 1, 2}; labelled points
inside the image; a positive box inside the image (a missing box is derived from the
points); the image file exists.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from vibrack.datasets.yolo import label_line, write_data_yaml
from vibrack.rack import KEYPOINT_NAMES, NUM_KEYPOINTS


@dataclass
class ImportReport:
    images: int = 0
    annotations: int = 0
    imported: int = 0
    problems: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def _norm(name: str) -> str:
    return name.strip().lower().replace(" ", "_").replace("-", "_")


def keypoint_order(category: dict, report: ImportReport) -> list[int] | None:
    """Indices into the file's keypoint list for our order 0..9, or None if unusable."""
    names = [_norm(n) for n in category.get("keypoints", [])]
    if len(names) != NUM_KEYPOINTS:
        report.problems.append(
            f"category {category.get('name')!r}: {len(names)} keypoints, a rack has {NUM_KEYPOINTS}"
        )
        return None
    if sorted(names) == sorted(KEYPOINT_NAMES):
        return [names.index(n) for n in KEYPOINT_NAMES]
    report.notes.append(
        f"category {category.get('name')!r}: keypoint names {names} are not ours; taken in the file's order "
        "(paper points 1..10)"
    )
    return list(range(NUM_KEYPOINTS))


def validate_annotation(
    ann: dict, width: int, height: int, order: list[int]
) -> tuple[np.ndarray | None, np.ndarray | None, list[str]]:
    """(box_xyxy, keypoints (10, 3)) of one annotation in our order, and its problems."""
    problems = []
    kp = np.asarray(ann.get("keypoints", []), dtype=float)
    if kp.size != 3 * NUM_KEYPOINTS:
        return None, None, [f"{kp.size // 3} keypoints, expected {NUM_KEYPOINTS}"]
    kp = kp.reshape(NUM_KEYPOINTS, 3)[order]
    if not np.all(np.isin(kp[:, 2], (0, 1, 2))):
        problems.append(f"visibility values {sorted(set(kp[:, 2].tolist()))}, expected 0, 1 or 2")
    lab = kp[:, 2] > 0
    out = lab & (
        (kp[:, 0] < -0.5) | (kp[:, 0] > width - 0.5) | (kp[:, 1] < -0.5) | (kp[:, 1] > height - 0.5)
    )
    if out.any():
        problems.append(
            f"points {(np.flatnonzero(out) + 1).tolist()} lie outside the {width}x{height} image"
        )
    if not lab.any():
        problems.append("no labelled keypoint")
    bbox = ann.get("bbox")
    if bbox and len(bbox) == 4:
        x, y, w, h = (float(v) for v in bbox)
        box = np.array([x, y, x + w, y + h])
        if w <= 0 or h <= 0:
            problems.append(f"box of non-positive size {w}x{h}")
        elif box[0] < -1 or box[1] < -1 or box[2] > width + 1 or box[3] > height + 1:
            problems.append(f"box {np.round(box, 1).tolist()} leaves the image")
    elif lab.any():
        box = np.concatenate([kp[lab, :2].min(axis=0), kp[lab, :2].max(axis=0)])
    else:
        box = None
    return (None, None, problems) if problems else (box, kp, [])


def import_coco(
    coco_json: Path, images_dir: Path, out: Path, val_fraction: float = 0.2, seed: int = 0
) -> ImportReport:
    """Convert a COCO keypoints file (+ its images) into a YOLO-pose data set at ``out``."""
    coco_json, images_dir, out = Path(coco_json), Path(images_dir), Path(out)
    doc = json.loads(coco_json.read_text(encoding="utf-8"))
    report = ImportReport()
    for key in ("images", "annotations", "categories"):
        if key not in doc:
            raise ValueError(f"{coco_json}: not a COCO file (no {key!r})")
    orders = {c["id"]: keypoint_order(c, report) for c in doc["categories"]}
    by_image: dict[int, list[dict]] = {}
    for ann in doc["annotations"]:
        by_image.setdefault(ann["image_id"], []).append(ann)
    rng = np.random.default_rng(seed)
    for split in ("train", "val"):
        (out / "images" / split).mkdir(parents=True, exist_ok=True)
        (out / "labels" / split).mkdir(parents=True, exist_ok=True)
    for img in doc["images"]:
        report.images += 1
        src = images_dir / img["file_name"]
        if not src.is_file():
            src = images_dir / Path(img["file_name"]).name
        anns = by_image.get(img["id"], [])
        report.annotations += len(anns)
        if not src.is_file():
            report.problems.append(
                f"image {img['file_name']}: file not found in {images_dir} ({len(anns)} labels left out)"
            )
            continue
        W, H = int(img.get("width") or 0), int(img.get("height") or 0)
        if not W or not H:
            im = cv2.imread(str(src))
            H, W = im.shape[:2]
        lines = []
        for ann in anns:
            order = orders.get(ann.get("category_id"))
            if order is None:
                report.problems.append(
                    f"image {img['file_name']} annotation {ann.get('id')}: category without 10 keypoints"
                )
                continue
            box, kp, problems = validate_annotation(ann, W, H, order)
            if problems:
                report.problems.extend(
                    f"image {img['file_name']} annotation {ann.get('id')}: {p}" for p in problems
                )
                continue
            lines.append(label_line(np.clip(box, 0, [W - 1, H - 1, W - 1, H - 1]), kp, W, H))
            report.imported += 1
        split = "val" if rng.random() < val_fraction else "train"
        stem = Path(img["file_name"]).stem
        shutil.copyfile(src, out / "images" / split / f"{stem}{src.suffix}")
        (out / "labels" / split / f"{stem}.txt").write_text("".join(ln + "\n" for ln in lines))
    write_data_yaml(out)
    (out / "import_report.txt").write_text("\n".join(report.notes + report.problems) + "\n")
    return report
