"""The rack detector at run time: an exported LSKA-YOLOv8-Pose model in ONNX Runtime.

No torch on the vehicle terminal: letterbox, inference, decoding, NMS and the mapping
of keypoints back to image pixels are done here with NumPy and OpenCV, reproducing
Ultralytics' own ``predict`` (tested against it on the same image and weights).

Output convention: keypoints (10, 3) as x, y in image pixels (RACK_GEOMETRY.md) and a
confidence in [0, 1]; the box (4,) xyxy pixels.  When several racks are detected the
closest one, i.e. the largest box, is kept (as the paper does) and ``racks_in_view``
says how many there were.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from vibrack.errors import VibrackError
from vibrack.rack import FLIP_IDX, NUM_KEYPOINTS

LETTERBOX_FILL = 114


class DetectorError(VibrackError):
    """A model file that cannot be used."""


@dataclass
class RackDetection:
    """The kept rack of one image.

    Attributes:
        box_xyxy: (4,) pixels.
        score: detection confidence in [0, 1].
        keypoints: (10, 3) x, y pixels and confidence.
        racks_in_view: detections after NMS (the largest box is this one).
    """

    box_xyxy: np.ndarray
    score: float
    keypoints: np.ndarray
    racks_in_view: int


def letterbox(image: np.ndarray, size: int) -> tuple[np.ndarray, float, tuple[int, int]]:
    """Resize keeping the aspect ratio and pad to size x size (Ultralytics' LetterBox).

    Returns (padded image, scale r, (left, top) padding in pixels).
    """
    h, w = image.shape[:2]
    r = min(size / h, size / w)
    new_w, new_h = int(round(w * r)), int(round(h * r))
    dw, dh = (size - new_w) / 2, (size - new_h) / 2
    if (w, h) != (new_w, new_h):
        image = cv2.resize(image, (new_w, new_h), interpolation=cv2.INTER_LINEAR)
    top, bottom = int(round(dh - 0.1)), int(round(dh + 0.1))
    left, right = int(round(dw - 0.1)), int(round(dw + 0.1))
    fill = (LETTERBOX_FILL,) * 3
    out = cv2.copyMakeBorder(image, top, bottom, left, right, cv2.BORDER_CONSTANT, value=fill)
    return out, r, (left, top)


def input_blob(square_bgr: np.ndarray) -> np.ndarray:
    """(S, S, 3) uint8 BGR -> the pose model's input (1, 3, S, S) float32 RGB in [0, 1]."""
    blob = square_bgr[:, :, ::-1].transpose(2, 0, 1)[None].astype(np.float32) / 255.0
    return np.ascontiguousarray(blob)


def open_session(path: Path, threads: int, spinning: bool = True):
    """An ONNX Runtime CPU session of ``path`` (checked to exist by the caller).

    ``spinning=False`` stops its threads spin-waiting after a run: every model of the
    run-time detector takes turns with Python code (decoding, patches, the solver) on
    the same cores, and a spinning pool takes a core from it (``POSE_SPINNING``).

    Raises:
        DetectorError: the file is not a model ONNX Runtime can load.
    """
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    if not spinning:
        opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
    try:
        return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
    except Exception as err:  # noqa: BLE001 - ORT raises its own exception types
        raise DetectorError("invalid_input", f"{path}: not a usable ONNX model ({err})") from None


def nms(boxes: np.ndarray, scores: np.ndarray, iou: float) -> np.ndarray:
    """Greedy non-maximum suppression; indices kept, best first."""
    order = np.argsort(-scores)
    keep = []
    area = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
    while len(order):
        i = order[0]
        keep.append(i)
        xx0 = np.maximum(boxes[i, 0], boxes[order[1:], 0])
        yy0 = np.maximum(boxes[i, 1], boxes[order[1:], 1])
        xx1 = np.minimum(boxes[i, 2], boxes[order[1:], 2])
        yy1 = np.minimum(boxes[i, 3], boxes[order[1:], 3])
        inter = np.clip(xx1 - xx0, 0, None) * np.clip(yy1 - yy0, 0, None)
        ious = inter / (area[i] + area[order[1:]] - inter + 1e-12)
        order = order[1:][ious <= iou]
    return np.array(keep, dtype=int)


#: whether the pose model's ONNX Runtime threads spin-wait after a run.  Off: the pipeline
#: frame by frame on 2 cores ran 26.3 and 32.9 against 22.2 and 29.3 frames/s spinning
#: (``benchmarks/ab_run_modes.py``, two runs, medians of five alternating passes of 300
#: frames), and with detection a frame ahead of the solver (``vibrack.pipeline.prefetch``)
#: 26.9 and 36.3 against 24.2 and 27.8: a spinning thread takes the core the Python code
#: runs on (docs/experiments/run-time-modes.md)
POSE_SPINNING = False


class OnnxRackDetector:
    """Rack keypoints from an ONNX export of a pose model.

    Args:
        path: the .onnx file (``vibrack export-model`` or Ultralytics ``export(format='onnx')``).
        conf: minimum detection confidence.
        iou: NMS IoU threshold.
        threads: ONNX Runtime intra-op threads (2 on the terminal's CPU).
        spinning: its threads spin-wait after a run (POSE_SPINNING).
    """

    def __init__(
        self,
        path: str | Path,
        conf: float = 0.25,
        iou: float = 0.7,
        threads: int = 2,
        spinning: bool = POSE_SPINNING,
    ):
        path = Path(path)
        if not path.is_file():
            raise DetectorError(
                "invalid_input",
                f"{path}: no such model file (export one with vibrack export-model)",
            )
        self.session = open_session(path, threads, spinning=spinning)
        inp = self.session.get_inputs()[0]
        self.input_name = inp.name
        self.size = int(inp.shape[2]) if isinstance(inp.shape[2], int) else 640
        out = self.session.get_outputs()[0].shape
        if isinstance(out[1], int) and out[1] != 5 + 3 * NUM_KEYPOINTS:
            raise DetectorError(
                "invalid_input",
                f"{path}: outputs {out[1]} channels, a 10-keypoint pose model gives {5 + 3 * NUM_KEYPOINTS}",
            )
        self.conf, self.iou = conf, iou

    def raw(self, image_bgr: np.ndarray) -> np.ndarray:
        """All detections after NMS, (n, 5 + 30): x0, y0, x1, y1, score, keypoints, image pixels."""
        padded, r, (left, top) = letterbox(image_bgr, self.size)
        (pred,) = self.session.run(None, {self.input_name: input_blob(padded)})
        p = pred[0].T  # (N, 35): cx, cy, w, h, score, kpts
        p = p[p[:, 4] >= self.conf]
        if len(p) == 0:
            return np.zeros((0, 5 + 3 * NUM_KEYPOINTS))
        boxes = np.column_stack(
            [
                p[:, 0] - p[:, 2] / 2,
                p[:, 1] - p[:, 3] / 2,
                p[:, 0] + p[:, 2] / 2,
                p[:, 1] + p[:, 3] / 2,
            ]
        )
        keep = nms(boxes, p[:, 4], self.iou)
        boxes, p = boxes[keep], p[keep]
        kp = p[:, 5:].reshape(-1, NUM_KEYPOINTS, 3).copy()
        offset = np.array([left, top])
        boxes = (boxes - np.tile(offset, 2)) / r
        kp[..., :2] = (kp[..., :2] - offset) / r
        h, w = image_bgr.shape[:2]
        boxes = np.clip(boxes, 0, [w, h, w, h])
        return np.column_stack([boxes, p[:, 4], kp.reshape(len(kp), -1)])

    def detect(self, image_bgr: np.ndarray) -> RackDetection | None:
        """The closest rack (largest box) of an image (H, W, 3) BGR, or None."""
        dets = self.raw(image_bgr)
        if len(dets) == 0:
            return None
        area = (dets[:, 2] - dets[:, 0]) * (dets[:, 3] - dets[:, 1])
        best = dets[int(np.argmax(area))]
        return RackDetection(
            box_xyxy=best[:4].copy(),
            score=float(best[4]),
            keypoints=best[5:].reshape(NUM_KEYPOINTS, 3).copy(),
            racks_in_view=len(dets),
        )

    def detect_mirrored(self, image_bgr: np.ndarray) -> RackDetection | None:
        """:meth:`detect` on the left-right mirror image, mapped back: x -> W - 1 - x
        (pixel centres at integers) and each keypoint read from its mirror partner
        (``FLIP_IDX``: mirrored, the near-left junction is the near-right one).

        A second look for a frame the geometry refused: seen end-on, the pose model
        sometimes pulls most cuboid points onto the wrong rods, and the mirror image
        is a different input that sometimes does not (see ``vibrack.pipeline``)."""
        det = self.detect(np.ascontiguousarray(image_bgr[:, ::-1]))
        if det is None:
            return None
        last = image_bgr.shape[1] - 1
        x0, y0, x1, y1 = det.box_xyxy
        det.box_xyxy = np.array([last - x1, y0, last - x0, y1])
        kp = det.keypoints[list(FLIP_IDX)]
        kp[:, 0] = last - kp[:, 0]
        det.keypoints = kp
        return det
