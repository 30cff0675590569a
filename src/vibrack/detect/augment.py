"""The look augmentation: what a site camera does to a picture, drawn afresh every sample.

The shipped models first learnt "orange tubes": trained on one look, they lost the rack
on greyscale IR frames, on other paints and under compression (docs/experiments/
look-benchmark.md).  This module takes those shortcuts away in training: every sample's
colour, light, sharpness, noise and compression are redrawn, so that what stays the
same across samples, and is all a model can key on, is the rack's shape.

Every transform here is **photometric**: it changes pixel values, never where anything
is, so keypoints, boxes and the left-right flip (Ultralytics' ``RandomFlip`` with
``flip_idx``, applied after these) are untouched (``tests/detect/test_augment.py``).
Rotations and up-down flips stay out on purpose: the image's vertical carries the
angle's sign (``detect/train.py``).

The pose model gets these through Ultralytics' ``augmentations`` argument (its
``Albumentations`` stage, before its own HSV jitter and flips); the patch networks'
loader (``detect/patch_training.py``) applies the same :func:`look_transform` to each
whole frame before cutting patches, so JPEG blocks and blur are a frame's, not a patch's.

The probabilities are one :class:`LookAugmentation`; ``NONE`` turns it all off (the
recipe of the models trained before it).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace

import numpy as np


@dataclass(frozen=True)
class LookAugmentation:
    """Probabilities (per sample, independent) and ranges of each camera effect.

    Colour: ``greyscale_p`` (an IR camera at night, or a monochrome one), ``hue_p`` (the
    hue turned by up to ``hue_deg`` either way: other paints, white balance),
    ``channel_shuffle_p`` (RGB channels permuted: blue, green, red racks from orange).
    Light: ``brightness_contrast_p`` (±``brightness``, ±``contrast``, fractions),
    ``gamma_p`` (gamma ``gamma_range`` percent).  Optics and sensor: ``blur_p`` (one of a
    Gaussian up to ``blur_px`` kernel, a motion streak up to ``motion_blur_px``, a defocus
    disc), ``noise_p`` (Gaussian, std ``noise_std`` of full scale), ``downscale_p`` (a
    smaller sensor scaled up, ``downscale``), ``jpeg_p`` (a stream's compression,
    ``jpeg_quality`` percent).
    """

    greyscale_p: float = 0.2
    hue_p: float = 0.5
    hue_deg: float = 180.0
    channel_shuffle_p: float = 0.15
    brightness_contrast_p: float = 0.5
    brightness: float = 0.3
    contrast: float = 0.3
    gamma_p: float = 0.3
    gamma_range: tuple[int, int] = (60, 160)
    blur_p: float = 0.3
    blur_px: int = 7
    motion_blur_px: int = 11
    noise_p: float = 0.3
    noise_std: tuple[float, float] = (0.01, 0.06)
    downscale_p: float = 0.15
    downscale: tuple[float, float] = (0.4, 0.8)
    jpeg_p: float = 0.4
    jpeg_quality: tuple[int, int] = (12, 90)

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.name.endswith("_p") and not 0.0 <= getattr(self, f.name) <= 1.0:
                raise ValueError(
                    f"look augmentation {f.name}={getattr(self, f.name)}: give a probability in [0, 1]"
                )
        lo, hi = self.jpeg_quality
        if not 1 <= lo <= hi <= 100:
            raise ValueError(
                f"look augmentation jpeg_quality={self.jpeg_quality}: give 1 <= lo <= hi <= 100"
            )

    @property
    def active(self) -> bool:
        """Whether any effect can be drawn."""
        return any(getattr(self, f.name) > 0 for f in fields(self) if f.name.endswith("_p"))

    def scaled(self, strength: float) -> LookAugmentation:
        """The same effects, each drawn ``strength`` times as often (0: none, 1: these).

        E.g. a last low-rate pass on plain frames at half strength
        (docs/experiments/look-augmentation-plain-pass.md).

        Raises:
            ValueError: ``strength`` outside [0, 1]."""
        if not 0.0 <= strength <= 1.0:
            raise ValueError(f"look strength {strength}: give a number in [0, 1]")
        probs = {
            f.name: getattr(self, f.name) * strength for f in fields(self) if f.name.endswith("_p")
        }
        return replace(self, **probs)

    def to_record(self) -> dict:
        """The settings as plain JSON values (model cards, training reports)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}


#: the recipe of the shipped models since the look augmentation
DEFAULT = LookAugmentation()
#: no camera effect at all
NONE = LookAugmentation(**{f.name: 0.0 for f in fields(LookAugmentation) if f.name.endswith("_p")})


def _odd(n: int) -> int:
    return max(3, n | 1)


def look_transforms(aug: LookAugmentation = DEFAULT) -> list:
    """The Albumentations transforms of ``aug`` (pixel-level only), in the order a camera
    applies them: scene colour and light, optics, sensor, then the stream's compression.
    Transforms of probability 0 are left out."""
    import os

    os.environ.setdefault("NO_ALBUMENTATIONS_UPDATE", "1")  # no network check at import
    import albumentations as A  # noqa: N812  (the library's own spelling)

    hue = int(round(aug.hue_deg))
    steps = [
        (aug.greyscale_p, lambda p: A.ToGray(num_output_channels=3, p=p)),
        (aug.channel_shuffle_p, lambda p: A.ChannelShuffle(p=p)),
        (
            aug.hue_p,
            lambda p: A.HueSaturationValue(
                hue_shift_limit=(-hue, hue), sat_shift_limit=(-40, 30), val_shift_limit=(0, 0), p=p
            ),
        ),
        (
            aug.brightness_contrast_p,
            lambda p: A.RandomBrightnessContrast(
                brightness_limit=(-aug.brightness, aug.brightness),
                contrast_limit=(-aug.contrast, aug.contrast),
                p=p,
            ),
        ),
        (aug.gamma_p, lambda p: A.RandomGamma(gamma_limit=aug.gamma_range, p=p)),
        (
            aug.blur_p,
            lambda p: A.OneOf(
                [
                    A.GaussianBlur(blur_limit=(3, _odd(aug.blur_px))),
                    A.MotionBlur(blur_limit=(3, _odd(aug.motion_blur_px))),
                    A.Defocus(radius=(1, 3)),
                ],
                p=p,
            ),
        ),
        (aug.downscale_p, lambda p: A.Downscale(scale_range=aug.downscale, p=p)),
        (aug.noise_p, lambda p: A.GaussNoise(std_range=aug.noise_std, p=p)),
        (aug.jpeg_p, lambda p: A.ImageCompression(quality_range=aug.jpeg_quality, p=p)),
    ]
    return [make(p) for p, make in steps if p > 0]


class LookTransform:
    """Callable ``(image (H, W, 3) uint8) -> image`` drawing fresh effects each call,
    reproducible from ``seed``.  Channel order is whatever it is given (BGR from OpenCV):
    every colour effect is symmetric in it (hue turns both ways, channels shuffle)."""

    def __init__(self, aug: LookAugmentation = DEFAULT, seed: int = 0) -> None:
        import albumentations as A  # noqa: N812

        self.aug = aug
        self._compose = A.Compose(look_transforms(aug), seed=seed) if aug.active else None

    def __call__(self, image: np.ndarray) -> np.ndarray:
        if self._compose is None:
            return image
        return self._compose(image=np.ascontiguousarray(image))["image"]


def look_transform(aug: LookAugmentation = DEFAULT, seed: int = 0) -> LookTransform:
    """The look augmentation as a callable on one image (see :class:`LookTransform`)."""
    return LookTransform(aug, seed)


def look_augmentation_from(record: dict | None) -> LookAugmentation:
    """A :class:`LookAugmentation` from a training report's record (``to_record``);
    ``None``: the default.

    Raises:
        ValueError: an unknown field (named)."""
    if record is None:
        return DEFAULT
    known = {f.name for f in fields(LookAugmentation)}
    for key in record:
        if key not in known:
            raise ValueError(
                f"look augmentation: no field {key!r}; known: {', '.join(sorted(known))}"
            )
    return LookAugmentation(
        **{k: tuple(v) if isinstance(v, list) else v for k, v in record.items()}
    )
