"""What every patch network's training shares (refiner stages, visibility stage).

A patch network looks at a 64-px square around one keypoint (``detect.patches``) and
answers for the keypoint type it is asked about: an offset for a refiner stage, a
visibility logit for the visibility stage.  Training draws fresh patches every epoch
from a simulated data set's labels (``load_split``), moved by random errors
(``centre_errors``), jittered in light and noise (``photometric``) and mirrored with
``flip_idx``; ``fit_patch_net`` is the one loop (AdamW, one-cycle schedule), and
``export_patch_net`` the one ONNX export (the patch fraction in the file's metadata).

Needs torch (the ``[detect]`` extra and a pinned torch); the result runs in ONNX Runtime.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import yaml
from rich.progress import Progress

from vibrack.datasets.yolo import parse_label_line
from vibrack.detect.onnx_detector import DetectorError
from vibrack.detect.patches import PATCH_FRACTION, PATCH_FRACTION_KEY, PATCH_PX, to_blob
from vibrack.rack import NUM_KEYPOINTS

#: the share of patch-centre errors drawn from the Gaussian (the rest from the disc)
GAUSSIAN_SHARE = 0.7


def load_split(data_root: Path, split: str) -> list[tuple[np.ndarray, list]]:
    """[(image BGR, [(box (4,), keypoints (10, 3)), ...]), ...] of one split."""
    spec_path = Path(data_root) / "data.yaml"
    if not spec_path.is_file():
        raise DetectorError(
            "invalid_input", f"{spec_path}: no data.yaml (make one with vibrack simulate)"
        )
    spec = yaml.safe_load(spec_path.read_text())
    root = Path(spec.get("path") or data_root)
    frames = []
    for img_path in sorted((root / spec[split]).glob("*.jpg")):
        label = Path(str(img_path).replace("/images/", "/labels/")).with_suffix(".txt")
        lines = (
            [ln for ln in label.read_text().splitlines() if ln.strip()] if label.is_file() else []
        )
        if not lines:
            continue
        image = cv2.imread(str(img_path))
        if image is None:
            raise DetectorError("invalid_input", f"{img_path}: unreadable image")
        H, W = image.shape[:2]
        frames.append((image, [parse_label_line(ln, W, H) for ln in lines]))
    return frames


def centre_errors(rng: np.random.Generator, n: int, sigma: float, disc: float) -> np.ndarray:
    """(n, 2) random patch-centre errors: a Gaussian of ``sigma`` (GAUSSIAN_SHARE of them)
    or uniform in a disc of radius ``disc`` (same units as the two)."""
    gauss = rng.normal(0, sigma, (n, 2))
    r = disc * np.sqrt(rng.random(n))
    a = rng.uniform(0, 2 * np.pi, n)
    in_disc = np.column_stack([r * np.cos(a), r * np.sin(a)])
    return np.where((rng.random(n) < GAUSSIAN_SHARE)[:, None], gauss, in_disc)


def photometric(blob: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Random gain, contrast, colour, noise on a (n, 3, P, P) float batch in [0, 1]."""
    n = len(blob)
    mean = blob.mean(axis=(1, 2, 3), keepdims=True)
    contrast = rng.uniform(0.7, 1.3, (n, 1, 1, 1))
    gain = rng.uniform(0.7, 1.3, (n, 1, 1, 1)) * rng.uniform(0.9, 1.1, (n, 3, 1, 1))
    out = ((blob - mean) * contrast + mean) * gain + rng.uniform(-0.08, 0.08, (n, 1, 1, 1))
    out += rng.normal(0, 1, out.shape) * rng.uniform(0, 0.025, (n, 1, 1, 1))
    return np.clip(out, 0, 1).astype(np.float32)


def build_net(width: int = 16, outputs: int = 2 * NUM_KEYPOINTS):
    """The refiner network: five 3x3 conv layers, three of stride 2 (64 -> 8 px, ~8 M
    multiply-adds a patch), then a dense head with one (dx, dy) per keypoint type.
    Input (n, 3, 64, 64) RGB in [0, 1]; output (n, 20) = (n, 10, 2) half-patch units
    (``outputs``: the head's width; the visibility stage's is one logit per type, 10)."""
    import torch.nn as nn

    def cbr(c_in, c_out, stride=1):
        return [
            nn.Conv2d(c_in, c_out, 3, stride, 1, bias=False),
            nn.BatchNorm2d(c_out),
            nn.ReLU(inplace=True),
        ]

    w = width
    layers = (
        cbr(3, w, 2)
        + cbr(w, 2 * w, 2)
        + cbr(2 * w, 2 * w)
        + cbr(2 * w, 4 * w, 2)
        + cbr(4 * w, 4 * w)
    )
    side = PATCH_PX // 8
    head = [
        nn.Flatten(),
        nn.Linear(4 * w * side * side, 128),
        nn.ReLU(inplace=True),
        nn.Linear(128, outputs),
    ]
    return nn.Sequential(*layers, *head)


def patch_net_from_onnx(path: Path, calibration_blob, patch_fraction: float | None = None):
    """A trainable copy of a shipped patch network (fine-tuning a stage from its ONNX file).

    The export folded each BatchNorm into its convolution, so the file holds only the
    fused weights W, b.  Each BatchNorm is rebuilt to be the identity on
    ``calibration_blob`` ((n, 3, P, P) float patches, the data it will be tuned on): its
    running mean mu and variance sigma^2 are the statistics of W x there, its scale sigma
    and shift mu + b; in eval mode the net is then the file's function exactly, and in
    train mode (batch statistics) it is close to it on batches like the calibration one.
    ``patch_fraction``: the stage's, checked against the file's metadata.

    Raises:
        DetectorError: ``invalid_input`` for a file that is not this network, or one cut
            for other patches."""
    import onnx
    import torch
    from onnx import numpy_helper

    if not Path(path).is_file():
        raise DetectorError("invalid_input", f"{path}: no such stage file to fine-tune")
    model = onnx.load(str(path))
    meta = {p.key: p.value for p in model.metadata_props}
    stored = float(meta.get(PATCH_FRACTION_KEY, PATCH_FRACTION))  # as the run time reads it
    if patch_fraction is not None and abs(stored - patch_fraction) > 1e-6:
        raise DetectorError(
            "invalid_input",
            f"{path}: cut for patches of {stored} x the box, this stage's are "
            f"{patch_fraction}: give the file of the same stage",
        )
    init = {i.name: numpy_helper.to_array(i) for i in model.graph.initializer}
    conv_inputs = [n.input[1:] for n in model.graph.node if n.op_type == "Conv"]
    gemm_inputs = [n.input[1:] for n in model.graph.node if n.op_type == "Gemm"]
    if len(conv_inputs) != 5 or len(gemm_inputs) != 2:
        raise DetectorError(
            "invalid_input", f"{path}: not a vibrack patch network (5 conv, 2 dense)"
        )
    width = int(init[conv_inputs[0][0]].shape[0])
    outputs = int(init[gemm_inputs[1][0]].shape[0])
    net = build_net(width, outputs)
    convs = [m for m in net if isinstance(m, torch.nn.Conv2d)]
    norms = [m for m in net if isinstance(m, torch.nn.BatchNorm2d)]
    dense = [m for m in net if isinstance(m, torch.nn.Linear)]
    net.eval()
    with torch.no_grad():
        x = calibration_blob
        for conv, bn, (w_name, b_name) in zip(convs, norms, conv_inputs, strict=True):
            conv.weight.copy_(torch.from_numpy(np.array(init[w_name])))
            y = conv(x)
            mu = y.mean(dim=(0, 2, 3))
            sigma = y.var(dim=(0, 2, 3)).clamp_min(1e-4).sqrt()
            bn.running_mean.copy_(mu)
            bn.running_var.copy_(sigma**2 - bn.eps)
            bn.weight.copy_(sigma)
            bn.bias.copy_(mu + torch.from_numpy(np.array(init[b_name])))
            x = torch.relu(bn(y))
        for layer, (w_name, b_name) in zip(dense, gemm_inputs, strict=True):
            layer.weight.copy_(torch.from_numpy(np.array(init[w_name])))
            layer.bias.copy_(torch.from_numpy(np.array(init[b_name])))
    return net


def flip_indices(data_root: Path) -> np.ndarray:
    """The data set's ``flip_idx`` (10,) from its data.yaml (identity when it has none)."""
    spec = yaml.safe_load((Path(data_root) / "data.yaml").read_text())
    return np.array(spec.get("flip_idx", list(range(NUM_KEYPOINTS))))


def fit_patch_net(
    net,
    sample_epoch: Callable[[], tuple],
    batch_loss: Callable,
    score: Callable[[object], object],
    describe: Callable[[int, object], str],
    rng: np.random.Generator,
    epochs: int,
    batch: int,
    lr: float,
    total_steps: int,
    label: str,
    quiet: bool = False,
) -> tuple[object, int]:
    """Train ``net`` in place; returns (the last epoch's ``score(net)``, samples an epoch).

    Each epoch ``sample_epoch()`` gives ``(patches (n, P, P, 3) uint8, keypoint types (n,),
    targets (n, ...))``; they are shuffled with ``rng``, each batch jittered by
    ``photometric`` and ``batch_loss(net_output, types, targets)`` minimised with AdamW
    (weight decay 1e-4) under a one-cycle schedule of ``total_steps`` (it stops at its
    last step rather than run out).  A rich progress bar shows ``describe(epoch, score)``.
    """
    import torch

    opt = torch.optim.AdamW(net.parameters(), lr=lr, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.OneCycleLR(
        opt, max_lr=lr, total_steps=total_steps, pct_start=0.15
    )
    result, n_samples = None, 0
    with Progress(disable=quiet) as progress:
        task = progress.add_task(label, total=epochs)
        for epoch in range(epochs):
            P, K, T = sample_epoch()
            n_samples = len(P)
            order = rng.permutation(len(P))
            net.train()
            for s in range(0, len(P), batch):
                b = order[s : s + batch]
                if len(b) < 2:  # BatchNorm needs two
                    continue
                x = torch.from_numpy(photometric(to_blob(P[b]), rng))
                loss = batch_loss(net(x), torch.from_numpy(K[b]), torch.from_numpy(T[b]))
                opt.zero_grad()
                loss.backward()
                opt.step()
                if sched.last_epoch + 1 < total_steps:
                    sched.step()
            result = score(net)
            progress.update(task, advance=1, description=describe(epoch, result))
    return result, n_samples


def batched_logits(net, blob, rows: int = 512) -> np.ndarray:
    """``net`` in eval mode over a (n, 3, P, P) tensor in chunks of ``rows``: (n, outputs)."""
    import torch

    net.eval()
    with torch.no_grad():
        return torch.cat([net(blob[s : s + rows]) for s in range(0, len(blob), rows)]).numpy()


def export_patch_net(
    net,
    out: Path,
    patch_fraction: float = PATCH_FRACTION,
    output_name: str = "offsets",
    metadata: dict[str, str] | None = None,
) -> Path:
    """ONNX export with a dynamic batch (one row per keypoint patch) and the stage's
    patch fraction in the model's metadata (``refine.PATCH_FRACTION_KEY``), with
    ``metadata`` besides (the visibility stage's ``stage`` key)."""
    import onnx
    import torch

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    net.eval()
    torch.onnx.export(
        net,
        torch.zeros(NUM_KEYPOINTS, 3, PATCH_PX, PATCH_PX),
        str(out),
        input_names=["patches"],
        output_names=[output_name],
        dynamic_axes={"patches": {0: "n"}, output_name: {0: "n"}},
        opset_version=17,
        dynamo=False,
    )
    model = onnx.load(str(out))
    props = {PATCH_FRACTION_KEY: repr(float(patch_fraction)), **(metadata or {})}
    onnx.helper.set_model_props(model, props)
    onnx.save(model, str(out))
    return out
