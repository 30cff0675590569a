"""Drawing racks on images (OpenCV, BGR): keypoints, skeleton, box, text.

Small style objects in the spirit of supervision's annotators: ``RackAnnotator().
annotate(image, keypoints, box)`` returns the image with the rack drawn.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from vibrack.rack import SKELETON

VISIBLE_BGR = (60, 220, 60)
OCCLUDED_BGR = (0, 140, 255)
EDGE_BGR = (255, 200, 0)
BOX_BGR = (255, 80, 40)


@dataclass
class RackAnnotator:
    """Draws the 10 keypoints (visible green, occluded orange), the cuboid skeleton and
    the box; sizes scale with the image."""

    radius_px: int | None = None
    thickness_px: int | None = None

    def annotate(
        self, image: np.ndarray, keypoints: np.ndarray, box_xyxy=None, text: str | None = None
    ):
        """image (H, W, 3) BGR uint8; keypoints (10, 3) x, y, v (v = 0: not drawn)."""
        out = image.copy()
        scale = max(out.shape[:2]) / 640
        r = self.radius_px or max(2, int(round(3 * scale)))
        t = self.thickness_px or max(1, int(round(1.5 * scale)))
        kp = np.asarray(keypoints, float)
        for a, b in SKELETON:
            if kp[a, 2] > 0 and kp[b, 2] > 0:
                cv2.line(out, _pt(kp[a]), _pt(kp[b]), EDGE_BGR, t, cv2.LINE_AA)
        for i, (x, y, v) in enumerate(kp):
            if v > 0:
                colour = VISIBLE_BGR if v >= 2 else OCCLUDED_BGR
                cv2.circle(out, _pt((x, y)), r, colour, -1, cv2.LINE_AA)
                cv2.putText(
                    out,
                    str(i + 1),
                    _pt((x + r, y - r)),
                    cv2.FONT_HERSHEY_SIMPLEX,
                    0.35 * scale,
                    colour,
                    1,
                    cv2.LINE_AA,
                )
        if box_xyxy is not None:
            x0, y0, x1, y1 = (int(round(v)) for v in box_xyxy)
            cv2.rectangle(out, (x0, y0), (x1, y1), BOX_BGR, t)
        if text:  # white on a black outline: legible on sky and concrete alike
            for colour, width in (((0, 0, 0), 3), ((255, 255, 255), 1)):
                org = (8, int(22 * scale))
                cv2.putText(
                    out,
                    text,
                    org,
                    cv2.FONT_HERSHEY_SIMPLEX,
                    0.6 * scale,
                    colour,
                    width,
                    cv2.LINE_AA,
                )
        return out


def _pt(p) -> tuple[int, int]:
    return (int(round(p[0])), int(round(p[1])))


def contact_sheet(
    images: list[np.ndarray],
    columns: int = 4,
    tile_px: int = 320,
    captions: list[str] | None = None,
) -> np.ndarray:
    """Images (BGR) in a grid of ``columns``, each fitted into a tile_px square with its
    aspect kept (black bars), captioned top-left when ``captions`` are given."""
    tiles = []
    for k, im in enumerate(images):
        h, w = im.shape[:2]
        s = tile_px / max(h, w)
        small = cv2.resize(im, (round(w * s), round(h * s)), interpolation=cv2.INTER_AREA)
        tile = np.zeros((tile_px, tile_px, 3), np.uint8)
        y0, x0 = (tile_px - small.shape[0]) // 2, (tile_px - small.shape[1]) // 2
        tile[y0 : y0 + small.shape[0], x0 : x0 + small.shape[1]] = small
        if captions is not None:
            cv2.putText(tile, captions[k], (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.55,
                        (255, 255, 255), 2)  # fmt: skip
        tiles.append(tile)
    while len(tiles) % columns:
        tiles.append(np.zeros_like(tiles[0]))
    rows = [np.hstack(tiles[i : i + columns]) for i in range(0, len(tiles), columns)]
    return np.vstack(rows)


#: frames a data set's contact sheet shows, spread evenly over all its frames
CONTACT_SHEET_FRAMES = 16


def dataset_contact_sheet(dataset_dir, frames: int = CONTACT_SHEET_FRAMES) -> np.ndarray:
    """A contact sheet (BGR) of ``frames`` frames spread evenly over a data set written by
    ``vibrack simulate``, each with its labels drawn (green visible, orange occluded) and
    its sequence, time, phase and rack angle written on it.

    Reads ``DIR/ground_truth.jsonl`` and the images it names; raises FileNotFoundError
    naming the file when the folder is not such a data set."""
    import json
    from pathlib import Path

    root = Path(dataset_dir)
    gt_path = root / "ground_truth.jsonl"
    if not gt_path.is_file():
        raise FileNotFoundError(f"{gt_path}: not a data set of vibrack simulate")
    records = [json.loads(line) for line in gt_path.read_text().splitlines() if line.strip()]
    if not records:
        raise FileNotFoundError(f"{gt_path}: no frames")
    at = np.unique(np.linspace(0, len(records) - 1, frames).round().astype(int))
    annot = RackAnnotator()
    images = []
    for i in at:
        rec = records[i]
        image = cv2.imread(str(root / rec["image"]))
        if image is None:
            raise FileNotFoundError(f"{root / rec['image']}: image missing or unreadable")
        text = f"{rec['sequence']} t={rec['t']:.1f}s {rec['phase']} theta={rec['angle_deg']:.1f}"
        images.append(annot.annotate(image, rec["keypoints_2d"], rec["box_xyxy"], text))
    return contact_sheet(images)
