"""The pose model in 8-bit integers: the same trained weights, run about a third faster.

ONNX Runtime runs a convolution network's 8-bit form (``QLinearConv``, 8-bit weights and
activations) faster than its float form on a CPU, and most of a frame's time is the pose
model (docs/experiments/run-time-modes.md).  :func:`quantize_pose_model` makes that form of an
exported model (``vibrack export-model``) with ONNX Runtime's static quantization:

- weights int8 per output channel, activations uint8 per tensor, their ranges taken from
  calibration inputs made as the run-time detector makes them (``calibration_inputs``:
  the square crop around the rack that track-and-crop feeds the model, and the whole
  frame letterboxed that it feeds when it has no track);
- the detect head's (``/model.23/``, the last layer of the yolov8-pose YAML) last
  convolution of each branch and its decoding left in float (``float_head_nodes``): its
  one output tensor holds box coordinates in pixels (0-256) beside scores in [0, 1], and
  one 8-bit scale over both rounds every score to 0 (tried: the whole graph quantized
  found no rack on the held-out set); the branches' last convolutions quantized too
  left the boxes looser (AP50-95 0.90 -> 0.81, pose model alone) and the keypoints
  farther (4.9 -> 5.9 px).  The head's inner convolutions (each followed by its SiLU)
  are quantized: the same held-out errors as with the whole head in float, and faster.

The refiner's stages (``vibrack.detect.refine``, ``visibility``) have their 8-bit form
too (:func:`quantize_refiner_stages`): each stage calibrated on the patches it is given
when the run-time detector (the 8-bit pose model and the float stages before it) runs
over the calibration frames, its last layer (the offsets, or the visibility logits)
left in float, its metadata (patch fraction, stage kind) kept.

Which model is the default is decided by measurement, not here: the held-out keypoint
errors and the angles of fresh seeds with both (docs/experiments/pose-model-8bit.md).
Conventions: inputs (1, 3, S, S) float32 RGB in [0, 1] (``onnx_detector.input_blob``);
a stage's (n, 3, 64, 64), one row per keypoint patch (``refine.to_blob``).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import cv2
import numpy as np

from vibrack.datasets.crops import CROP_SCALE, cut, square_crop
from vibrack.datasets.yolo import parse_label_line
from vibrack.detect.onnx_detector import DetectorError, input_blob, letterbox

#: the name prefix of the detect head's nodes (Ultralytics' export: layer 23 of the YAML)
HEAD_PREFIX = "/model.23/"
#: every this many calibration frames is also given whole (the detector without a track)
WHOLE_FRAME_EVERY = 4


def labelled_frames(data: Path) -> list[tuple[Path, Path]]:
    """(image, label) pairs of a ``vibrack simulate`` folder (``images/<split>/*.jpg`` with
    ``labels/<split>/*.txt``), in name order; frames without a label file are left out.

    Raises:
        DetectorError: no labelled frame in the folder.
    """
    data = Path(data)
    pairs = []
    for image in sorted(data.glob("images/*/*.jpg")):
        label = data / "labels" / image.parent.name / (image.stem + ".txt")
        if label.is_file():
            pairs.append((image, label))
    if not pairs:
        raise DetectorError(
            "invalid_input",
            f"{data}: no labelled frames (images/<split>/*.jpg with labels/<split>/*.txt); "
            "make some with vibrack simulate",
        )
    return pairs


def calibration_inputs(pairs: list[tuple[Path, Path]], size: int) -> Iterator[np.ndarray]:
    """The model's inputs (1, 3, size, size) for each labelled frame: its rack's square
    crop at the tracker's mean scale, and every ``WHOLE_FRAME_EVERY``-th frame also whole
    (letterboxed).  A frame whose image cannot be read is skipped (said by the caller's
    count: ``quantize_pose_model`` returns how many inputs were used)."""
    crop_scale = float(np.mean(CROP_SCALE))
    for i, (image_path, label_path) in enumerate(pairs):
        image = cv2.imread(str(image_path))
        if image is None:
            continue
        h, w = image.shape[:2]
        for line in label_path.read_text().splitlines():
            if line.strip():
                box, _ = parse_label_line(line, w, h)
                yield input_blob(cut(image, square_crop(box, crop_scale), size))
                break  # the first rack: the one the tracker follows in a simulated frame
        if i % WHOLE_FRAME_EVERY == 0:
            yield input_blob(letterbox(image, size)[0])


def is_quantized(path: Path) -> bool:
    """True when the ONNX model at ``path`` has 8-bit convolutions (QuantizeLinear nodes)."""
    import onnx

    return any(n.op_type == "QuantizeLinear" for n in onnx.load(str(path)).graph.node)


def float_head_nodes(graph) -> list[str]:
    """Names of the nodes of an ONNX graph left in float: every detect-head node but its
    inner convolutions, i.e. those whose output goes only to their SiLU (Sigmoid, Mul)."""
    consumers: dict[str, list] = {}
    for node in graph.node:
        for name in node.input:
            consumers.setdefault(name, []).append(node)
    names = []
    for node in graph.node:
        if not node.name.startswith(HEAD_PREFIX):
            continue
        after = consumers.get(node.output[0], [])
        inner_conv = (
            node.op_type == "Conv" and after and all(c.op_type in ("Sigmoid", "Mul") for c in after)
        )
        if not inner_conv:
            names.append(node.name)
    return names


def spread_frames(pairs: list, frames: int) -> list:
    """At most ``frames`` of ``pairs`` spread evenly over them (over a folder's
    sequences, not its first one)."""
    step = max(len(pairs) // max(frames, 1), 1)
    return pairs[::step][:frames]


def _quantize_qdq(
    model: Path,
    out: Path,
    inputs: Iterator[dict],
    left_in_float: Callable[[object], list[str]],
) -> list[str]:
    """ONNX Runtime's static quantization of ``model`` to ``out``, the way every 8-bit
    model here is made: QDQ, weights int8 per output channel, activations uint8, their
    ranges from ``inputs`` (feeds, in turn); ``left_in_float(graph)`` names the nodes of
    the prepared graph to leave in float.  Returns those names."""
    import onnx
    from onnxruntime.quantization import (
        CalibrationDataReader,
        QuantFormat,
        QuantType,
        quant_pre_process,
        quantize_static,
    )

    class Reader(CalibrationDataReader):
        def get_next(self):
            return next(inputs, None)

    out.parent.mkdir(parents=True, exist_ok=True)
    prepared = out.with_suffix(".prepared.onnx")
    try:
        quant_pre_process(str(model), str(prepared))  # shapes inferred, graph folded
        kept = left_in_float(onnx.load(str(prepared)).graph)
        quantize_static(
            str(prepared),
            str(out),
            Reader(),
            quant_format=QuantFormat.QDQ,
            per_channel=True,
            activation_type=QuantType.QUInt8,
            weight_type=QuantType.QInt8,
            nodes_to_exclude=kept,
        )
    finally:
        prepared.unlink(missing_ok=True)
    return kept


def quantize_pose_model(
    model: Path,
    data: Path,
    out: Path,
    frames: int = 64,
    progress: Callable[[int, int], None] | None = None,
) -> dict:
    """Write the 8-bit form of the pose model ``model`` (.onnx) to ``out``, calibrated on
    the first ``frames`` labelled frames of ``data`` spread over the whole folder.

    Returns {"model", "out", "calibration_inputs", "frames", "head_nodes_in_float"}.
    ``progress`` is called with each calibration input's number and how many there are
    at most (a frame that cannot be read gives none; for a progress bar).

    Raises:
        DetectorError: the model is missing or not ONNX, or ``data`` has no labelled frames.
    """
    import onnx

    model, out = Path(model), Path(out)
    if not model.is_file() or model.suffix != ".onnx":
        raise DetectorError("invalid_input", f"{model}: give an exported .onnx pose model")
    pairs = spread_frames(labelled_frames(data), frames)
    graph = onnx.load(str(model))
    size = int(graph.graph.input[0].type.tensor_type.shape.dim[2].dim_value)
    input_name = graph.graph.input[0].name
    most = len(pairs) + -(-len(pairs) // WHOLE_FRAME_EVERY)  # crops + whole frames
    used = 0

    def feeds():
        nonlocal used
        for blob in calibration_inputs(pairs, size):
            used += 1
            if progress is not None:
                progress(used, most)
            yield {input_name: blob}

    head = _quantize_qdq(model, out, feeds(), float_head_nodes)
    return {
        "model": str(model),
        "out": str(out),
        "calibration_inputs": used,
        "frames": len(pairs),
        "head_nodes_in_float": len(head),
    }


class _RecordingSession:
    """An ONNX Runtime session that keeps every input it is run on (calibration)."""

    def __init__(self, session, inputs: list):
        self._session, self._inputs = session, inputs

    def run(self, output_names, feed):
        self._inputs.append(next(iter(feed.values())))
        return self._session.run(output_names, feed)

    def __getattr__(self, name):
        return getattr(self._session, name)


def refiner_calibration_inputs(
    pairs: list[tuple[Path, Path]],
    pose: Path,
    stages: tuple[Path, ...],
    progress: Callable[[int, int], None] | None = None,
) -> list[list[np.ndarray]]:
    """Each stage's inputs ((n, 3, 64, 64) batches, in order) when the run-time detector
    (``pose`` whole-frame, then ``stages`` in float, mirror averaging on) detects the rack
    of each labelled frame; a frame that cannot be read gives none."""
    from vibrack.detect.runtime import rack_detector

    detector = rack_detector(pose, stages, track=False)
    inputs: list[list[np.ndarray]] = [[] for _ in stages]
    for stage, kept in zip(detector.refiner.stages, inputs, strict=True):
        stage.session = _RecordingSession(stage.session, kept)
    for i, (image_path, _) in enumerate(pairs):
        image = cv2.imread(str(image_path))
        if image is not None:
            detector.detect(image)
        if progress is not None:
            progress(i + 1, len(pairs))
    return inputs


def quantize_refiner_stages(
    stages: tuple[Path, ...],
    data: Path,
    out_dir: Path,
    pose: Path,
    frames: int = 64,
    progress: Callable[[int, int], None] | None = None,
) -> list[dict]:
    """Write the 8-bit form of each refiner stage file in ``stages`` (in their run-time
    order) to ``out_dir/<name>_int8.onnx``, calibrated on the patches the run-time
    detector gives each stage on the first ``frames`` labelled frames of ``data`` spread
    over the folder; each stage's last Gemm (its output layer) stays in float.

    Returns one {"stage", "out", "calibration_batches", "frames"} per stage.

    Raises:
        DetectorError: a stage or the pose model is missing, or ``data`` has no
            labelled frames, or the detector found no rack to calibrate on.
    """
    import onnx

    def output_layer(graph) -> list[str]:  # the offsets / logits stay in float
        return [n.name for n in graph.node if n.op_type == "Gemm"][-1:]

    for path in (*stages, pose):
        if not Path(path).is_file() or Path(path).suffix != ".onnx":
            raise DetectorError("invalid_input", f"{path}: no such .onnx model file")
    pairs = spread_frames(labelled_frames(data), frames)
    inputs = refiner_calibration_inputs(pairs, Path(pose), tuple(stages), progress)
    if not inputs[0]:
        raise DetectorError("invalid_input", f"{data}: no rack detected to calibrate on")
    done = []
    for path, batches in zip(stages, inputs, strict=True):
        path = Path(path)
        out = Path(out_dir) / f"{path.stem}_int8.onnx"
        _quantize_qdq(path, out, ({"patches": b} for b in batches), output_layer)
        model = onnx.load(str(out))
        del model.metadata_props[:]  # the stage's own: patch fraction, stage kind
        model.metadata_props.extend(onnx.load(str(path)).metadata_props)
        onnx.save(model, str(out))
        done.append(
            {
                "stage": str(path),
                "out": str(out),
                "calibration_batches": len(batches),
                "frames": len(pairs),
            }
        )
    return done
