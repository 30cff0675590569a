"""A pose model to ONNX, and one graph rewrite that makes ONNX Runtime run it faster.

Ultralytics exports the box head's distribution decoding (DFL: ``Reshape`` to
(1, 4, 16, A), ``Transpose`` to (1, 16, 4, A), ``Softmax`` over axis 1, a 1 x 1
``Conv`` with the bin indices 0..15 as weights, ``Reshape`` to (1, 4, A)).  ONNX Runtime
computes a softmax over any axis but the last by transposing around it, and on the
2-core terminal that one node took 1.5 ms of the 256-px model's 26-30 ms (its own
profiler, ``SessionOptions.enable_profiling``; the heaviest node of the graph).

:func:`rewrite_dfl_softmax_last` puts the bins last instead: ``Transpose`` to
(1, 4, A, 16), ``Softmax`` over the last axis, ``MatMul`` with the bins as a (16, 1)
column, then the same ``Reshape``.  The expectation is the same sum of the same
products; on the shipped model and a simulated frame the outputs came out identical to
the bit (``tests/detect/test_onnx_export.py`` holds the rewrite to 1e-6 on random
inputs), and the model ran in 23.4-25.6 ms against 26.7-27.1 (ONNX Runtime, 2 threads,
AMD EPYC).  ``vibrack export-model`` applies it to every model it writes, and to an ``.onnx``
given to it (in place).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vibrack.detect.onnx_detector import DetectorError

#: the name of the bins' column the rewrite adds
DFL_BINS = "dfl_bins_column"


def rewrite_dfl_softmax_last(path: Path) -> bool:
    """Rewrite the DFL of the ONNX model at ``path`` in place (see the module text).

    Returns True if rewritten, False if the model has no Ultralytics DFL in the
    exported form (e.g. already rewritten: the call is idempotent).

    Raises:
        DetectorError: the file is not an ONNX model.
    """
    import onnx
    from onnx import helper, numpy_helper

    path = Path(path)
    try:
        model = onnx.load(str(path))
    except Exception as err:  # noqa: BLE001 - onnx raises its own exception types
        raise DetectorError("invalid_input", f"{path}: not an ONNX model ({err})") from None
    graph = model.graph
    nodes = list(graph.node)
    by_output = {out: n for n in nodes for out in n.output}
    conv = next(
        (n for n in nodes if n.op_type == "Conv" and by_output.get(n.input[0]) is not None
         and by_output[n.input[0]].op_type == "Softmax" and "dfl" in n.name),
        None,
    )  # fmt: skip
    if conv is None:
        return False
    softmax = by_output[conv.input[0]]
    transpose = by_output.get(softmax.input[0])
    if transpose is None or transpose.op_type != "Transpose":
        return False
    weight = next((t for t in graph.initializer if t.name == conv.input[1]), None)
    if weight is None:
        return False
    bins = numpy_helper.to_array(weight).astype(np.float32).reshape(-1, 1)  # (16, 1)
    for attr in transpose.attribute:
        if attr.name == "perm":
            attr.ints[:] = [0, 1, 3, 2]  # (1, 4, 16, A) -> (1, 4, A, 16)
    for attr in softmax.attribute:
        if attr.name == "axis":
            attr.i = 3
    matmul = helper.make_node(
        "MatMul", [softmax.output[0], DFL_BINS], list(conv.output), name=conv.name + "_as_matmul"
    )
    graph.node.insert(nodes.index(conv), matmul)
    graph.node.remove(conv)
    graph.initializer.remove(weight)
    graph.initializer.append(numpy_helper.from_array(bins, DFL_BINS))
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return True


def to_onnx(weights: Path, imgsz: int) -> Path:
    """An ONNX file for ``weights``: a .pt exported beside itself (Ultralytics) with the
    DFL rewritten; an .onnx used as it is.

    Raises:
        DetectorError: neither a .pt nor an .onnx.
    """
    weights = Path(weights)
    if weights.suffix == ".onnx":
        return weights
    if weights.suffix != ".pt":
        raise DetectorError("invalid_input", f"{weights}: give a .onnx or an Ultralytics .pt file")
    from vibrack.detect.register import offline_ultralytics, register

    offline_ultralytics()
    register()
    from ultralytics import YOLO

    out = Path(YOLO(str(weights)).export(format="onnx", imgsz=imgsz, simplify=False, dynamic=False))
    rewrite_dfl_softmax_last(out)
    return out
