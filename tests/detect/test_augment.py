"""The look augmentation moves no keypoint, keeps flips consistent, and trains.

Every effect is photometric (``detect/augment.py``): it must change pixels and nothing
else; the left-right flip that Ultralytics applies after it must still swap left and
right points by ``flip_idx``; and a patch stage must fine-tune from its shipped ONNX file.
"""

import numpy as np
import pytest

from vibrack.detect.augment import (
    DEFAULT,
    NONE,
    LookAugmentation,
    look_augmentation_from,
    look_transform,
    look_transforms,
)
from vibrack.rack import FLIP_IDX, NUM_KEYPOINTS

A = pytest.importorskip("albumentations")


def test_every_effect_is_pixel_level_only():
    """No transform may move a point: none is a spatial (dual) transform."""
    for t in look_transforms(DEFAULT):
        inner = getattr(t, "transforms", [t])
        for x in inner:
            assert isinstance(x, A.ImageOnlyTransform), type(x).__name__


def test_keypoints_pass_through_unchanged_and_pixels_change():
    rng = np.random.default_rng(0)
    image = rng.integers(0, 255, (120, 160, 3), dtype=np.uint8)
    kp = [(float(x), float(y)) for x, y in rng.uniform(5, 110, (NUM_KEYPOINTS, 2))]
    every = LookAugmentation(**{k: 1.0 for k in DEFAULT.to_record() if k.endswith("_p")})
    compose = A.Compose(
        look_transforms(every), keypoint_params=A.KeypointParams(format="xy"), seed=1
    )
    out = compose(image=image, keypoints=kp)
    np.testing.assert_allclose(np.asarray(out["keypoints"]), np.asarray(kp), atol=1e-4)
    assert out["image"].shape == image.shape
    assert np.abs(out["image"].astype(int) - image).mean() > 5


def test_greyscale_effect_gives_grey_images_and_none_is_identity():
    rng = np.random.default_rng(1)
    image = rng.integers(0, 255, (64, 64, 3), dtype=np.uint8)
    grey = look_transform(LookAugmentation(**{**NONE.to_record(), "greyscale_p": 1.0}), seed=2)
    g = grey(image)
    assert np.array_equal(g[..., 0], g[..., 1]) and np.array_equal(g[..., 1], g[..., 2])
    assert look_transform(NONE)(image) is image
    assert not NONE.active and DEFAULT.active


def test_same_seed_same_draws():
    image = np.random.default_rng(3).integers(0, 255, (48, 64, 3), dtype=np.uint8)
    a, b = look_transform(seed=7), look_transform(seed=7)
    for _ in range(5):
        np.testing.assert_array_equal(a(image), b(image))


def test_flip_after_augmentation_swaps_points_by_flip_idx():
    """Ultralytics' training order: Albumentations (ours), HSV, then RandomFlip with
    flip_idx.  A point k of the flipped sample sits at the mirror of point flip_idx[k]."""
    from ultralytics.data.augment import Albumentations, RandomFlip
    from ultralytics.utils.instance import Instances

    W, H = 160, 120
    rng = np.random.default_rng(4)
    pts = np.concatenate([rng.uniform(10, 100, (1, NUM_KEYPOINTS, 2)), np.full((1, 10, 1), 2.0)], 2)
    labels = {
        "img": rng.integers(0, 255, (H, W, 3), dtype=np.uint8),
        "cls": np.zeros((1, 1)),
        "instances": Instances(
            np.array([[5.0, 5.0, 120.0, 110.0]]),
            keypoints=pts.copy(),
            bbox_format="xyxy",
            normalized=False,
        ),
    }
    labels = Albumentations(p=1.0, transforms=look_transforms(DEFAULT), flip_idx=list(FLIP_IDX))(
        labels
    )
    np.testing.assert_array_equal(labels["instances"].keypoints, pts)
    flipped = RandomFlip(direction="horizontal", p=1.0, flip_idx=list(FLIP_IDX))(labels)
    got = flipped["instances"].keypoints[0]
    want = pts[0][list(FLIP_IDX)].copy()
    want[:, 0] = W - want[:, 0]
    np.testing.assert_allclose(got[:, :2], want[:, :2], atol=1e-4)


def test_bad_settings_are_named():
    with pytest.raises(ValueError, match="greyscale_p"):
        LookAugmentation(greyscale_p=1.5)
    with pytest.raises(ValueError, match="no field 'hue'"):
        look_augmentation_from({"hue": 0.3})
    assert look_augmentation_from(DEFAULT.to_record()) == DEFAULT
    with pytest.raises(ValueError, match="look strength 1.5"):
        DEFAULT.scaled(1.5)


def test_scaled_strength_scales_every_probability_and_keeps_ranges():
    half = DEFAULT.scaled(0.5)
    assert half.greyscale_p == pytest.approx(DEFAULT.greyscale_p / 2)
    assert half.jpeg_p == pytest.approx(DEFAULT.jpeg_p / 2)
    assert half.jpeg_quality == DEFAULT.jpeg_quality and half.hue_deg == DEFAULT.hue_deg
    assert DEFAULT.scaled(1.0) == DEFAULT and not DEFAULT.scaled(0.0).active


def test_a_patch_stage_fine_tunes_from_its_onnx_file():
    """The export folded BatchNorm into the convolutions; the rebuilt net must be the
    file's function exactly in eval mode, and close to it in train mode."""
    import onnxruntime as ort
    import torch

    from vibrack.detect.patch_training import patch_net_from_onnx
    from vibrack.detect.refine_train import STAGES

    x = torch.rand(64, 3, 64, 64)
    path = "weights/rack_refine.onnx"
    net = patch_net_from_onnx(path, x, STAGES["coarse"].patch_fraction)
    sess = ort.InferenceSession(path)
    want = sess.run(None, {sess.get_inputs()[0].name: x.numpy()})[0]
    net.eval()
    with torch.no_grad():
        np.testing.assert_allclose(net(x).numpy(), want, atol=1e-4)
        net.train()
        np.testing.assert_allclose(net(x).numpy(), want, atol=5e-3)
    from vibrack.detect.onnx_detector import DetectorError

    with pytest.raises(DetectorError, match="same stage"):
        patch_net_from_onnx(path, x, STAGES["fine"].patch_fraction)
