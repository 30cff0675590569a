"""Training the keypoint visibility stage (``vibrack train-refiner --stage visibility``).

The pose model gives a hidden junction (behind the machine, a passer-by or the rack's
own rods) the same high confidence as a visible one: Ultralytics trains its keypoint
confidence to say "labelled", and our labels mark occluded points v = 1, labelled.  So
a rack with most of its junctions hidden came out with all ten points guessed and sure,
and the solver answered it many degrees off.  This stage looks at each refined point's
patch, as the fine refiner stage does, and says whether the junction there is seen
(:mod:`vibrack.detect.visibility`).

Samples: every labelled point with v > 0 (a point outside the image has no label
coordinates), its patch of ``PATCH_FRACTION`` x the box side centred on the true point
moved by an error like the fine stage's output (a Gaussian of 1.5 % of the box side
mixed with a disc of 5 %); target 1 for v = 2 (visible), 0 for v = 1 (occluded).
Occluded points are a minority, so each is sampled ``OCCLUDED_REPEAT`` times as often.
Augmentation as the refiner's (the look augmentation on each frame, then
``patch_training.photometric``, left-right mirror with ``flip_idx``).  Scored each epoch on the val split at its natural mix: the share of
visible points called visible and of occluded points called occluded, at p = 0.5.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from vibrack.detect.augment import DEFAULT, LookAugmentation, look_transform
from vibrack.detect.onnx_detector import DetectorError
from vibrack.detect.patch_training import (
    batched_logits,
    build_net,
    centre_errors,
    export_patch_net,
    fit_patch_net,
    flip_indices,
    load_split,
    patch_net_from_onnx,
)
from vibrack.detect.patches import cut_patches, patch_side_px, to_blob
from vibrack.detect.visibility import STAGE_KEY, VISIBILITY_STAGE
from vibrack.rack import NUM_KEYPOINTS

#: the stage's patch: the fine refiner stage's (0.16 x the box side)
PATCH_FRACTION = 0.16
ERROR_SIGMA = 0.015  # of the box side
ERROR_DISC = 0.05
#: occluded points are sampled this many times as often as visible ones
OCCLUDED_REPEAT = 4
SAMPLES_PER_POINT = 2
EPOCHS = 12


def make_visibility_samples(
    frames,
    rng: np.random.Generator,
    per_point: int,
    flip_idx: np.ndarray,
    augment: bool,
    look=None,
):
    """(patches (n, P, P, 3) uint8, kp index (n,), visible (n,) 0/1 float32); ``look``: a
    ``LookTransform`` applied to each frame first (training only)."""
    patches, idx, labels = [], [], []
    for image, racks in frames:
        image = image if look is None else look(image)
        for box, kp in racks:
            v = kp[:, 2]
            repeat = np.where(v == 1, OCCLUDED_REPEAT * per_point, per_point) * (v > 0)
            ks = np.repeat(np.arange(NUM_KEYPOINTS), repeat.astype(int))
            if len(ks) == 0:
                continue
            side = patch_side_px(box, PATCH_FRACTION)
            side *= rng.uniform(0.9, 1.1) if augment else 1.0
            err = centre_errors(rng, len(ks), ERROR_SIGMA, ERROR_DISC) * side / PATCH_FRACTION
            patches.append(cut_patches(image, kp[ks, :2] + err, side))
            idx.append(ks)
            labels.append((v[ks] == 2).astype(np.float32))
    P, K, Y = np.concatenate(patches), np.concatenate(idx), np.concatenate(labels)
    if augment:
        flip = rng.random(len(P)) < 0.5
        P[flip] = P[flip][:, :, ::-1]
        K[flip] = flip_idx[K[flip]]
    return P, K, Y


def train_visibility(
    data: Path,
    out: Path,
    epochs: int = EPOCHS,
    batch: int = 256,
    lr: float = 2e-3,
    seed: int = 0,
    threads: int = 2,
    quiet: bool = False,
    samples_per_point: int = SAMPLES_PER_POINT,
    look: LookAugmentation = DEFAULT,
    init: Path | None = None,
) -> dict:
    """Train on ``data``'s train split, score on its val split each epoch, export ``out``;
    ``look``: the look augmentation of the training frames; ``init``: fine-tune this
    stage's ONNX file instead of starting from random weights.

    Returns {"epochs", "stage", "patch_fraction", "train_samples_per_epoch",
    "val_visible_points", "val_occluded_points", "val_visible_called_visible",
    "val_occluded_called_occluded", "hours"} (the two shares at p = 0.5, val split, one
    patch per point at its natural mix).
    """
    import torch

    torch.manual_seed(seed)
    torch.set_num_threads(threads)
    rng = np.random.default_rng(seed)
    train, val = load_split(data, "train"), load_split(data, "val")  # checks data.yaml
    if not train:
        raise DetectorError("invalid_input", f"{data}: no labelled training images")
    flip_idx = flip_indices(data)
    val = val or train[: max(1, len(train) // 10)]
    vrng = np.random.default_rng(seed + 1)
    vP, vK, vY = make_visibility_samples(val, vrng, 1, flip_idx, augment=False)
    # the val split at its natural mix: one patch per occluded point, not OCCLUDED_REPEAT
    keep = (vY == 1) | (np.arange(len(vY)) % OCCLUDED_REPEAT == 0)
    vP, vK, vY = vP[keep], vK[keep], vY[keep]
    v_blob = torch.from_numpy(to_blob(vP))
    net = (
        build_net(outputs=NUM_KEYPOINTS)
        if init is None
        else patch_net_from_onnx(init, v_blob[:2048], PATCH_FRACTION)
    )
    look_fn = look_transform(look, seed) if look.active else None
    # the schedule's length estimated from the first 50 frames' patches, with 10 steps an
    # epoch to spare (the schedule must not run out); it draws from ``rng``, so the
    # shipped stage's command gives the shipped stage only with it left as it is
    P0, *_ = make_visibility_samples(
        train[:50], rng, samples_per_point, flip_idx, augment=True, look=look_fn
    )
    steps_per_epoch = int(np.ceil(len(P0) * len(train) / 50 / batch)) + 10

    def batch_loss(out, K, Y):
        logit = out[torch.arange(len(K)), K]
        return torch.nn.functional.binary_cross_entropy_with_logits(logit, Y)

    def val_scores(net) -> tuple[float, float]:
        """(share of visible points with p >= 0.5, share of occluded points with p < 0.5)."""
        seen = batched_logits(net, v_blob)[np.arange(len(vK)), vK] >= 0
        return float(seen[vY == 1].mean()), float((~seen[vY == 0]).mean())

    t0 = time.perf_counter()
    scores, n_train = fit_patch_net(
        net,
        lambda: make_visibility_samples(train, rng, samples_per_point, flip_idx, True, look_fn),
        batch_loss,
        val_scores,
        lambda epoch, sc: (
            f"visibility epoch {epoch + 1}: visible {sc[0]:.3f}, occluded {sc[1]:.3f}"
        ),
        rng,
        epochs,
        batch,
        lr,
        epochs * steps_per_epoch,
        "training visibility stage",
        quiet,
    )
    export_visibility(net, out)
    return {
        "epochs": epochs,
        "stage": "visibility",
        "look_augmentation": look.to_record(),
        "init": None if init is None else str(init),
        "patch_fraction": PATCH_FRACTION,
        "train_samples_per_epoch": n_train,
        "val_visible_points": int(vY.sum()),
        "val_occluded_points": int((vY == 0).sum()),
        "val_visible_called_visible": scores[0],
        "val_occluded_called_occluded": scores[1],
        "hours": (time.perf_counter() - t0) / 3600,
    }


def export_visibility(net, out: Path) -> Path:
    """ONNX export: patches (n, 3, 64, 64) -> logits (n, 10), with the patch fraction and
    ``stage: visibility`` in the model's metadata."""
    return export_patch_net(
        net,
        out,
        PATCH_FRACTION,
        output_name="visible_logits",
        metadata={STAGE_KEY: VISIBILITY_STAGE},
    )
