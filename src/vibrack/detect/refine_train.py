"""Training the keypoint refiner (``vibrack train-refiner``) on a simulated data set.

Samples: for every labelled rack and every keypoint with v > 0, patches centred on the
ground-truth point moved by a random error drawn like the errors the stage will see (the
coarse stage: the pose model's, a Gaussian of 5 % of the box side mixed with a uniform
disc of 12 %; the fine stage: the coarse stage's, 1 % and 4 %, in a patch half as wide;
``STAGES``), with the box side jittered ±10 % (at run time it is the detector's box).
The target is the true point's offset in half-patch units.  Fresh errors every epoch,
so a few thousand frames give an endless supply.

Augmentation: brightness, contrast and colour gains and sensor noise (the
held-out scenes have light the training never saw); left-right mirror with the data
set's ``flip_idx`` (the mirror of keypoint k looks like keypoint flip_idx[k], as in the
pose model's training).  No rotations: the image's vertical carries the angle's sign.

Needs torch (the ``[test]``/training extra); the result is an ONNX file for
:class:`vibrack.detect.refine.KeypointRefiner`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import yaml
from rich.progress import Progress

from vibrack.datasets.yolo import parse_label_line
from vibrack.detect.onnx_detector import DetectorError
from vibrack.detect.refine import (
    PATCH_FRACTION,
    PATCH_FRACTION_KEY,
    PATCH_PX,
    cut_patches,
    patch_side_px,
    to_blob,
)
from vibrack.rack import NUM_KEYPOINTS

ERROR_SIGMA = 0.05  # of the box side
ERROR_DISC = 0.12
GAUSSIAN_SHARE = 0.7


@dataclass(frozen=True)
class StageRecipe:
    """What one refiner stage sees: its patch side and the errors it starts from, as
    fractions of the rack box's larger side (Gaussian sigma, disc radius)."""

    patch_fraction: float
    error_sigma: float
    error_disc: float


#: the shipped stages: coarse after the pose model, fine after the coarse stage (whose
#: visible points are ~0.85 px off, median, p90 ~2.7 px, on 640-px frames)
STAGES = {
    "coarse": StageRecipe(PATCH_FRACTION, ERROR_SIGMA, ERROR_DISC),
    "fine": StageRecipe(0.16, 0.01, 0.04),
}
SAMPLES_PER_POINT = 4
#: epochs of the shipped coarse stage (the shipped fine stage: 30 at 3 patches a point; README)
EPOCHS = 24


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


def make_samples(
    frames,
    rng: np.random.Generator,
    per_point: int,
    flip_idx: np.ndarray,
    augment: bool,
    recipe: StageRecipe = STAGES["coarse"],
):
    """(patches (n, P, P, 3) uint8, kp index (n,), target offsets (n, 2) half-patch units,
    half-patch sides (n,) image pixels) for a stage's ``recipe``."""
    patches, idx, targets, halves = [], [], [], []
    for image, racks in frames:
        for box, kp in racks:
            ks = np.repeat(np.flatnonzero(kp[:, 2] > 0), per_point)
            if len(ks) == 0:
                continue
            side = patch_side_px(box, recipe.patch_fraction)
            side *= rng.uniform(0.9, 1.1) if augment else 1.0
            err = centre_errors(rng, len(ks), recipe.error_sigma, recipe.error_disc)
            err *= side / recipe.patch_fraction  # the errors are fractions of the box side
            centres = kp[ks, :2] + err
            p = cut_patches(image, centres, side)
            t = -err / (side / 2)  # the true point relative to the centre
            ok = np.all(np.abs(t) < 0.98, axis=1)
            patches.append(p[ok])
            idx.append(ks[ok])
            targets.append(t[ok])
            halves.append(np.full(ok.sum(), side / 2))
    P, K, T = np.concatenate(patches), np.concatenate(idx), np.concatenate(targets)
    if augment:
        flip = rng.random(len(P)) < 0.5
        P[flip] = P[flip][:, :, ::-1]
        K[flip] = flip_idx[K[flip]]
        T[flip, 0] *= -1
    return P, K, T, np.concatenate(halves)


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


def train_refiner(
    data: Path,
    out: Path,
    epochs: int = EPOCHS,
    batch: int = 256,
    lr: float = 2e-3,
    seed: int = 0,
    threads: int = 2,
    quiet: bool = False,
    samples_per_point: int = SAMPLES_PER_POINT,
    width: int = 16,
    stage: str = "coarse",
) -> dict:
    """Train on ``data``'s train split, score on its val split each epoch, export ``out``
    (.onnx); ``stage``: a key of ``STAGES`` (the patch and starting errors).

    Returns {"epochs", "stage", "train_samples_per_epoch", "val_err_px_start", "val_err_px",
    "hours"}: the val errors are the mean distance in image pixels between the true point
    and the patch centre before, and the refined point after, one refinement pass.
    """
    if stage not in STAGES:
        raise DetectorError(
            "invalid_input", f"unknown refiner stage {stage!r}: choose one of {', '.join(STAGES)}"
        )
    recipe = STAGES[stage]
    import torch

    torch.manual_seed(seed)
    torch.set_num_threads(threads)
    rng = np.random.default_rng(seed)
    train, val = load_split(data, "train"), load_split(data, "val")  # checks data.yaml
    spec = yaml.safe_load((Path(data) / "data.yaml").read_text())
    flip_idx = np.array(spec.get("flip_idx", list(range(NUM_KEYPOINTS))))
    if not train:
        raise DetectorError("invalid_input", f"{data}: no labelled training images")
    val = val or train[: max(1, len(train) // 10)]
    vP, vK, vT, v_half = make_samples(
        val, np.random.default_rng(seed + 1), 1, flip_idx, augment=False, recipe=recipe
    )
    v_blob = torch.from_numpy(to_blob(vP))
    net = build_net(width)
    opt = torch.optim.AdamW(net.parameters(), lr=lr, weight_decay=1e-4)
    steps = epochs * int(np.ceil(len(train) * NUM_KEYPOINTS * samples_per_point / batch))
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=steps, pct_start=0.15)
    t0, n_train, val_err = time.perf_counter(), 0, float("nan")
    start_err = float(np.mean(np.linalg.norm(vT, axis=1) * v_half))
    with Progress(disable=quiet) as progress:
        task = progress.add_task("training refiner", total=epochs)
        for epoch in range(epochs):
            P, K, T, _ = make_samples(
                train, rng, samples_per_point, flip_idx, augment=True, recipe=recipe
            )
            n_train = len(P)
            order = rng.permutation(len(P))
            net.train()
            for s in range(0, len(P), batch):
                b = order[s : s + batch]
                if len(b) < 2:
                    continue
                x = torch.from_numpy(photometric(to_blob(P[b]), rng))
                pred = net(x).view(len(b), NUM_KEYPOINTS, 2)[
                    torch.arange(len(b)), torch.from_numpy(K[b])
                ]
                loss = torch.nn.functional.smooth_l1_loss(
                    pred, torch.from_numpy(T[b]).float(), beta=0.02
                )
                opt.zero_grad()
                loss.backward()
                opt.step()
                if sched.last_epoch + 1 < steps:
                    sched.step()
            val_err = _val_error(net, v_blob, vK, vT, v_half)
            progress.update(
                task, advance=1, description=f"refiner epoch {epoch + 1}: val {val_err:.2f} px"
            )
    export_refiner(net, out, recipe.patch_fraction)
    return {
        "epochs": epochs,
        "stage": stage,
        "patch_fraction": recipe.patch_fraction,
        "train_samples_per_epoch": n_train,
        "val_err_px_start": start_err,
        "val_err_px": val_err,
        "hours": (time.perf_counter() - t0) / 3600,
    }


def _val_error(net, blob, K, T, half_px) -> float:
    """Mean image-pixel distance between refined and true points (one pass)."""
    import torch

    net.eval()
    with torch.no_grad():
        pred = torch.cat([net(blob[s : s + 512]) for s in range(0, len(blob), 512)]).numpy()
    pred = pred.reshape(len(K), NUM_KEYPOINTS, 2)[np.arange(len(K)), K]
    return float(np.mean(np.linalg.norm(pred - T, axis=1) * half_px))


def export_refiner(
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
