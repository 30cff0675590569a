"""Training the keypoint refiner (``vibrack train-refiner``) on a simulated data set.

Samples: for every labelled rack and every keypoint with v > 0, patches centred on the
ground-truth point moved by a random error drawn like the errors the stage will see (the
coarse stage: the pose model's, a Gaussian of 5 % of the box side mixed with a uniform
disc of 12 %; the fine stage: the coarse stage's, 1 % and 4 %, in a patch half as wide;
``STAGES``), with the box side jittered ±10 % (at run time it is the detector's box).
The target is the true point's offset in half-patch units.  Fresh errors every epoch,
so a few thousand frames give an endless supply.

Augmentation: the look augmentation on each whole frame (``detect/augment.py``, the
pose model's: greyscale, hue, light, blur, noise, JPEG), then brightness, contrast and
colour gains and sensor noise on each patch; left-right mirror with the data set's
``flip_idx`` (the mirror of keypoint k looks like keypoint flip_idx[k], as in the
pose model's training).  No rotations: the image's vertical carries the angle's sign.

Needs torch (the ``[test]``/training extra); the result is an ONNX file for
:class:`vibrack.detect.refine.KeypointRefiner`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vibrack.detect.augment import DEFAULT, LookAugmentation, look_transform
from vibrack.detect.onnx_detector import DetectorError
from vibrack.detect.patch_training import (  # noqa: F401  (build_net, photometric: public here too)
    batched_logits,
    build_net,
    centre_errors,
    export_patch_net,
    fit_patch_net,
    flip_indices,
    load_split,
    patch_net_from_onnx,
    photometric,
)
from vibrack.detect.patches import PATCH_FRACTION, cut_patches, patch_side_px, to_blob
from vibrack.rack import NUM_KEYPOINTS

ERROR_SIGMA = 0.05  # of the box side
ERROR_DISC = 0.12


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
#: epochs of the shipped coarse stage (the shipped fine stage: 30 at 3 patches a point;
#: docs/detector.md)
EPOCHS = 24


def make_samples(
    frames,
    rng: np.random.Generator,
    per_point: int,
    flip_idx: np.ndarray,
    augment: bool,
    recipe: StageRecipe = STAGES["coarse"],
    look=None,
):
    """(patches (n, P, P, 3) uint8, kp index (n,), target offsets (n, 2) half-patch units,
    half-patch sides (n,) image pixels) for a stage's ``recipe``; ``look``: a
    ``LookTransform`` applied to each frame first (training only)."""
    patches, idx, targets, halves = [], [], [], []
    for image, racks in frames:
        image = image if look is None else look(image)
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
    look: LookAugmentation = DEFAULT,
    init: Path | None = None,
) -> dict:
    """Train on ``data``'s train split, score on its val split each epoch, export ``out``
    (.onnx); ``stage``: a key of ``STAGES`` (the patch and starting errors); ``look``: the
    look augmentation of the training frames; ``init``: fine-tune this stage's ONNX file
    instead of starting from random weights (``width`` is then the file's).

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
    flip_idx = flip_indices(data)
    if not train:
        raise DetectorError("invalid_input", f"{data}: no labelled training images")
    val = val or train[: max(1, len(train) // 10)]
    vP, vK, vT, v_half = make_samples(
        val, np.random.default_rng(seed + 1), 1, flip_idx, augment=False, recipe=recipe
    )
    v_blob = torch.from_numpy(to_blob(vP))
    net = (
        build_net(width)
        if init is None
        else patch_net_from_onnx(init, v_blob[:2048], recipe.patch_fraction)
    )
    look_fn = look_transform(look, seed) if look.active else None
    steps = epochs * int(np.ceil(len(train) * NUM_KEYPOINTS * samples_per_point / batch))
    start_err = float(np.mean(np.linalg.norm(vT, axis=1) * v_half))

    def sample_epoch():
        P, K, T, _ = make_samples(
            train, rng, samples_per_point, flip_idx, augment=True, recipe=recipe, look=look_fn
        )
        return P, K, T

    def batch_loss(out, K, T):
        pred = out.view(len(K), NUM_KEYPOINTS, 2)[torch.arange(len(K)), K]
        return torch.nn.functional.smooth_l1_loss(pred, T.float(), beta=0.02)

    def val_error(net) -> float:
        """Mean image-pixel distance between refined and true points (one pass)."""
        pred = batched_logits(net, v_blob).reshape(len(vK), NUM_KEYPOINTS, 2)
        return float(np.mean(np.linalg.norm(pred[np.arange(len(vK)), vK] - vT, axis=1) * v_half))

    t0 = time.perf_counter()
    val_err, n_train = fit_patch_net(
        net,
        sample_epoch,
        batch_loss,
        val_error,
        lambda epoch, err: f"refiner epoch {epoch + 1}: val {err:.2f} px",
        rng,
        epochs,
        batch,
        lr,
        steps,
        "training refiner",
        quiet,
    )
    export_refiner(net, out, recipe.patch_fraction)
    return {
        "epochs": epochs,
        "stage": stage,
        "look_augmentation": look.to_record(),
        "init": None if init is None else str(init),
        "patch_fraction": recipe.patch_fraction,
        "train_samples_per_epoch": n_train,
        "val_err_px_start": start_err,
        "val_err_px": val_err,
        "hours": (time.perf_counter() - t0) / 3600,
    }


def export_refiner(net, out: Path, patch_fraction: float = PATCH_FRACTION) -> Path:
    """A refiner stage's ONNX file: patches (n, 3, 64, 64) -> offsets (n, 20), its patch
    fraction in the metadata."""
    return export_patch_net(net, out, patch_fraction, output_name="offsets")
