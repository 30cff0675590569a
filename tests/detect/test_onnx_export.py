"""The DFL rewrite of an exported pose model (``detect/onnx_export.py``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

onnx = pytest.importorskip("onnx")
ort = pytest.importorskip("onnxruntime")

from onnx import TensorProto, helper, numpy_helper  # noqa: E402

from vibrack.detect.onnx_detector import DetectorError  # noqa: E402
from vibrack.detect.onnx_export import rewrite_dfl_softmax_last  # noqa: E402
from vibrack.detect.runtime import FLOAT_WEIGHTS  # noqa: E402

ANCHORS = 84


def _ultralytics_dfl(path: Path) -> Path:
    """A graph with Ultralytics' exported DFL: (1, 64, A) -> (1, 4, A)."""
    bins = np.arange(16, dtype=np.float32).reshape(1, 16, 1, 1)
    nodes = [
        helper.make_node("Reshape", ["x", "shape4"], ["r"], name="/model.23/dfl/Reshape"),
        helper.make_node("Transpose", ["r"], ["tr"], perm=[0, 2, 1, 3], name="/model.23/dfl/Transpose"),
        helper.make_node("Softmax", ["tr"], ["sm"], axis=1, name="/model.23/dfl/Softmax"),
        helper.make_node("Conv", ["sm", "w"], ["cv"], kernel_shape=[1, 1], name="/model.23/dfl/conv/Conv"),
        helper.make_node("Reshape", ["cv", "shape3"], ["y"], name="/model.23/dfl/Reshape_1"),
    ]  # fmt: skip
    graph = helper.make_graph(
        nodes,
        "dfl",
        [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 64, ANCHORS])],
        [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, 4, ANCHORS])],
        initializer=[
            numpy_helper.from_array(bins, "w"),
            numpy_helper.from_array(np.array([1, 4, 16, ANCHORS], np.int64), "shape4"),
            numpy_helper.from_array(np.array([1, 4, ANCHORS], np.int64), "shape3"),
        ],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18)])
    model.ir_version = 9
    onnx.save(model, str(path))
    return path


def _run(path: Path, x: np.ndarray) -> np.ndarray:
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    return sess.run(None, {"x": x})[0]


def test_the_rewrite_gives_the_same_box_distances(tmp_path):
    path = _ultralytics_dfl(tmp_path / "dfl.onnx")
    x = np.random.default_rng(0).normal(0, 3, (1, 64, ANCHORS)).astype(np.float32)
    before = _run(path, x)
    assert rewrite_dfl_softmax_last(path) is True
    after = _run(path, x)
    np.testing.assert_allclose(after, before, atol=1e-5, rtol=1e-6)
    ops = [n.op_type for n in onnx.load(str(path)).graph.node]
    assert "Conv" not in ops and "MatMul" in ops
    softmax = next(n for n in onnx.load(str(path)).graph.node if n.op_type == "Softmax")
    assert softmax.attribute[0].i == 3  # the bins are the last axis now


def test_the_rewrite_is_idempotent(tmp_path):
    path = _ultralytics_dfl(tmp_path / "dfl.onnx")
    assert rewrite_dfl_softmax_last(path) is True
    once = path.read_bytes()
    assert rewrite_dfl_softmax_last(path) is False
    assert path.read_bytes() == once


def test_the_shipped_pose_model_is_rewritten():
    nodes = onnx.load(str(FLOAT_WEIGHTS)).graph.node
    dfl = [n for n in nodes if "dfl" in n.name]
    assert dfl, "the shipped model has no DFL nodes"
    assert not [n for n in dfl if n.op_type == "Conv"]
    assert next(n for n in dfl if n.op_type == "Softmax").attribute[0].i == 3


def test_a_file_that_is_not_onnx_is_one_clear_error(tmp_path):
    bad = tmp_path / "model.onnx"
    bad.write_text("not a model")
    with pytest.raises(DetectorError, match="not an ONNX model"):
        rewrite_dfl_softmax_last(bad)
