"""The pose model's 8-bit form (``detect/quantize.py``): calibrated on simulated frames,
it finds the same racks as the float model, its keypoints a few pixels from the float
model's, its detect head left in float; bad input is one clear error."""

import cv2
import numpy as np
import pytest

from vibrack.detect.onnx_detector import DetectorError, OnnxRackDetector
from vibrack.detect.quantize import float_head_nodes, labelled_frames, quantize_pose_model
from vibrack.detect.runtime import FLOAT_WEIGHTS, INT8_WEIGHTS

FLOAT_POSE = FLOAT_WEIGHTS
pytestmark = pytest.mark.skipif(not FLOAT_POSE.is_file(), reason="no shipped weights")


@pytest.fixture(scope="module")
def int8_model(tiny_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("int8") / "pose_int8.onnx"
    seen = []
    done = quantize_pose_model(
        FLOAT_POSE,
        tiny_dataset.parent,
        out,
        frames=8,
        progress=lambda i, most: seen.append((i, most)),
    )
    return out, done, seen


@pytest.mark.parametrize("which", ["made here", "shipped"])
def test_quantized_model_finds_the_float_models_racks(int8_model, tiny_dataset, which):
    """On every labelled frame both models find a rack or neither does, and the
    keypoints of the 8-bit model (made here from a few frames, or the shipped
    ``weights/rack_pose_int8.onnx``) lie within 3 px (median within 1.5 px) of the float
    model's: the same trained weights, rounded (320-px frames, model input 256 px)."""
    out = int8_model[0] if which == "made here" else INT8_WEIGHTS
    fp32, int8 = OnnxRackDetector(FLOAT_POSE), OnnxRackDetector(out)
    gaps = []
    for image_path, _ in labelled_frames(tiny_dataset.parent):
        image = cv2.imread(str(image_path))
        a, b = fp32.detect(image), int8.detect(image)
        assert (a is None) == (b is None), image_path.name
        if a is not None:
            gaps.append(np.linalg.norm(a.keypoints[:, :2] - b.keypoints[:, :2], axis=1))
    assert gaps, "no frame with a rack"
    gaps = np.concatenate(gaps)
    assert np.median(gaps) < 1.5 and np.percentile(gaps, 90) < 3.0, gaps.round(2)


def test_quantized_model_keeps_its_head_in_float(int8_model):
    """The convolutions are 8-bit (QDQ pairs around them) but the detect head's last
    ones, whose outputs (pixels beside scores) one 8-bit scale cannot hold."""
    import onnx

    out, done, seen = int8_model
    graph = onnx.load(str(out)).graph
    dequantized = {n.output[0] for n in graph.node if n.op_type == "DequantizeLinear"}
    convs = [n for n in graph.node if n.op_type == "Conv"]
    kept = set(float_head_nodes(onnx.load(str(FLOAT_POSE)).graph))
    last = [n for n in convs if n.name in kept]
    others = [n for n in convs if n.name not in kept]
    assert len(last) == 9 and len(others) == 73  # 3 branches x 3 scales; the rest
    assert all(n.input[1] in dequantized for n in others)  # 8-bit weights
    assert not any(n.input[1] in dequantized for n in last)  # float weights
    assert done["head_nodes_in_float"] > 0 and done["calibration_inputs"] == len(seen) > 0
    assert [i for i, _ in seen] == list(range(1, len(seen) + 1))
    assert all(i <= most for i, most in seen)


def test_quantize_refuses_bad_input(tmp_path):
    with pytest.raises(DetectorError, match="no labelled frames"):
        quantize_pose_model(FLOAT_POSE, tmp_path, tmp_path / "q.onnx")
    with pytest.raises(DetectorError, match="exported .onnx"):
        quantize_pose_model(tmp_path / "missing.onnx", tmp_path, tmp_path / "q.onnx")
