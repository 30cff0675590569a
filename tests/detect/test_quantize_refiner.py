"""The refiner stages' 8-bit forms (``detect/quantize.py``, ``quantize_refiner_stages``):
calibrated on the patches the run-time detector gives each stage, they move the pose
model's points where the float stages do to a fraction of a pixel and call the same
points seen; each keeps its metadata and its output layer in float; bad input is one
clear error."""

import cv2
import numpy as np
import pytest

from vibrack.detect.onnx_detector import DetectorError
from vibrack.detect.quantize import labelled_frames, quantize_refiner_stages
from vibrack.detect.runtime import DEFAULT_REFINER, INT8_WEIGHTS, rack_detector

pytestmark = pytest.mark.skipif(
    not all(p.is_file() for p in (*DEFAULT_REFINER, INT8_WEIGHTS)), reason="no shipped weights"
)


@pytest.fixture(scope="module")
def int8_stages(tiny_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("int8_stages")
    seen = []
    done = quantize_refiner_stages(
        DEFAULT_REFINER,
        tiny_dataset.parent,
        out,
        INT8_WEIGHTS,
        frames=8,
        progress=lambda i, most: seen.append((i, most)),
    )
    return [a["out"] for a in done], done, seen


def test_int8_stages_refine_as_the_float_ones_do(int8_stages, tiny_dataset):
    """Through the whole detector (the same 8-bit pose model before both cascades), the
    refined points of every labelled frame lie within a fraction of a pixel of the float
    cascade's, and the visibility stage calls the same points seen (320-px frames)."""
    stages, _, _ = int8_stages
    fp32 = rack_detector(INT8_WEIGHTS, DEFAULT_REFINER, track=False)
    int8 = rack_detector(INT8_WEIGHTS, stages, track=False)
    gaps, agree, points = [], 0, 0
    for image_path, _ in labelled_frames(tiny_dataset.parent):
        image = cv2.imread(str(image_path))
        a, b = fp32.detect(image), int8.detect(image)
        assert (a is None) == (b is None), image_path.name
        if a is None:
            continue
        gaps.append(np.linalg.norm(a.keypoints[:, :2] - b.keypoints[:, :2], axis=1))
        agree += int(((a.keypoints[:, 2] >= 0.3) == (b.keypoints[:, 2] >= 0.3)).sum())
        points += len(a.keypoints)
    assert gaps, "no frame with a rack"
    gaps = np.concatenate(gaps)
    assert np.median(gaps) < 0.15 and np.percentile(gaps, 90) < 0.6, gaps.round(2)
    assert agree >= 0.95 * points


def test_int8_stages_keep_their_metadata_and_output_layer_in_float(int8_stages):
    import onnx

    stages, done, seen = int8_stages
    for float_path, int8_path in zip(DEFAULT_REFINER, stages, strict=True):
        model = onnx.load(int8_path)
        meta = {p.key: p.value for p in model.metadata_props}
        assert meta == {p.key: p.value for p in onnx.load(str(float_path)).metadata_props}
        dequantized = {n.output[0] for n in model.graph.node if n.op_type == "DequantizeLinear"}
        convs = [n for n in model.graph.node if n.op_type == "Conv"]
        gemms = [n for n in model.graph.node if n.op_type == "Gemm"]
        assert convs and all(n.input[1] in dequantized for n in convs)  # 8-bit weights
        assert gemms[-1].input[1] not in dequantized  # the output layer in float
    assert all(d["calibration_batches"] > 0 for d in done)
    assert [i for i, _ in seen] == list(range(1, len(seen) + 1))


def test_quantize_refiner_refuses_bad_input(tmp_path, tiny_dataset):
    with pytest.raises(DetectorError, match="no labelled frames"):
        quantize_refiner_stages(DEFAULT_REFINER, tmp_path, tmp_path / "q", INT8_WEIGHTS)
    with pytest.raises(DetectorError, match="no such .onnx"):
        quantize_refiner_stages(
            (tmp_path / "missing.onnx",), tiny_dataset.parent, tmp_path / "q", INT8_WEIGHTS
        )


def test_the_command_writes_every_stage_and_refuses_no_stages(tiny_dataset, tmp_path):
    from typer.testing import CliRunner

    from vibrack.cli import app

    runner = CliRunner()
    refiner = ",".join(str(p) for p in DEFAULT_REFINER)
    args = ["quantize-refiner", "--data", str(tiny_dataset.parent), "--out-dir", str(tmp_path)]
    res = runner.invoke(
        app, [*args, "--refiner", refiner, "--pose", str(INT8_WEIGHTS), "--frames", "4"]
    )
    assert res.exit_code == 0, res.output
    for stage in DEFAULT_REFINER:
        assert (tmp_path / f"{stage.stem}_int8.onnx").is_file()
        assert f"{stage.stem}_int8.onnx: calibrated on" in res.output
    res = runner.invoke(app, [*args, "--refiner", "none"])
    assert res.exit_code != 0 and "give the stage files" in res.output
