"""What a real site camera does to the picture, applied to every rendered frame.

In the order light meets them: haze and fog by each pixel's depth (Koschmieder's law,
``I = J t + A (1 - t)``, ``t = exp(-beta d)``), rain streaks, defocus, motion blur (the
camera's own shake, stronger while the rack vibrates), vignetting, exposure and white
balance (in linear light), sensor noise (shot + read), the camera's gamma, a
monochrome IR night mode or a hue shift, then JPEG compression at the stream's quality.

Every effect is photometric or a centred, symmetric blur, so the keypoint labels stay
where the geometry puts them; the lens (``sim.lens``) is the one effect that moves
pixels, and its labels are projected through it. Per camera (an episode) the settings
are drawn once (:func:`draw_camera_look`); per frame only the noise, the shake and the
rain are new, from the episode's generator, so a seed gives the same frames.

Shapes: images (H, W, 3) uint8 RGB; depth (H, W) metres along the optical axis.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache

import cv2
import numpy as np

from vibrack.calibration import Lens
from vibrack.sim.scenario import CameraEffectsConfig

#: depth (m) beyond which a pixel is sky (the renderer's far plane is 200 m)
SKY_DEPTH_M = 150.0


@dataclass(frozen=True)
class CameraLook:
    """One camera's drawn settings (recorded in the ground truth)."""

    lens: Lens
    haze_per_m: float  # extinction beta (1/m); 0: clear air
    haze_rgb: tuple[float, float, float]  # airlight colour, linear 0..1
    rain: float  # streaks per 10 000 px; 0: dry
    defocus_px: float  # Gaussian sigma
    shake_px: float  # motion-blur length (px) while driving or lifting
    vibration_shake_px: float  # ... while the rack vibrates
    vignetting: float  # fraction of light lost at the corners
    exposure_ev: float
    white_balance: tuple[float, float, float]  # per-channel gains, linear
    noise_sigma: float  # read noise, 8-bit levels at mid grey
    gamma: float  # display gamma the camera encodes with (2.2: sRGB-like)
    ir_night: bool
    ir_mix: tuple[float, float, float]  # channel weights of the IR mono image
    hue_shift_deg: float
    jpeg_quality: int | None

    def to_record(self) -> dict:
        d = {k: getattr(self, k) for k in self.__dataclass_fields__ if k != "lens"}
        d["lens"] = self.lens.coefficients.tolist()
        return d


def _uniform(rng: np.random.Generator, lo_hi) -> float:
    lo, hi = lo_hi
    return float(lo if hi <= lo else rng.uniform(lo, hi))


def draw_camera_look(cfg: CameraEffectsConfig, rng: np.random.Generator) -> CameraLook:
    """One camera's settings from the scenario's ranges (a range [a, a] is fixed)."""
    lens = Lens(
        k1=_uniform(rng, cfg.distortion_k1),
        k2=_uniform(rng, cfg.distortion_k2),
        p1=float(rng.normal(0, cfg.tangential_std)) if cfg.tangential_std else 0.0,
        p2=float(rng.normal(0, cfg.tangential_std)) if cfg.tangential_std else 0.0,
    )
    hazy = rng.random() < cfg.haze_probability
    wet = rng.random() < cfg.rain_probability
    ir = bool(rng.random() < cfg.ir_night_probability)
    grey = _uniform(rng, (0.55, 0.85))
    wb = np.exp(rng.normal(0, cfg.white_balance_std, 3)) if cfg.white_balance_std else np.ones(3)
    mix = rng.dirichlet([4.0, 3.0, 2.0]) if ir else np.array([0.299, 0.587, 0.114])
    jpeg = None
    if cfg.jpeg_quality is not None:
        jpeg = int(round(_uniform(rng, cfg.jpeg_quality)))
    look = CameraLook(
        lens=lens,
        haze_per_m=_uniform(rng, cfg.haze_per_m) if hazy else 0.0,
        haze_rgb=tuple(float(v) for v in np.clip(grey + rng.normal(0, 0.03, 3), 0, 1)),
        rain=_uniform(rng, cfg.rain_streaks) if wet else 0.0,
        defocus_px=_uniform(rng, cfg.defocus_px),
        shake_px=_uniform(rng, cfg.motion_blur_px),
        vibration_shake_px=_uniform(rng, cfg.vibration_blur_px),
        vignetting=_uniform(rng, cfg.vignetting),
        exposure_ev=_uniform(rng, cfg.exposure_ev),
        white_balance=tuple(float(v) for v in wb),
        noise_sigma=_uniform(rng, cfg.noise_sigma),
        gamma=_uniform(rng, cfg.gamma),
        ir_night=ir,
        ir_mix=tuple(float(v) for v in mix),
        hue_shift_deg=_uniform(rng, cfg.hue_shift_deg),
        jpeg_quality=jpeg,
    )
    if hazy and cfg.dust_probability > 0 and rng.random() < cfg.dust_probability:
        # brown dust for air (drawn after the rest, so the other settings stay as drawn)
        dust = rng.uniform((0.5, 0.4, 0.28), (0.72, 0.6, 0.45))
        look = replace(look, haze_rgb=tuple(float(v) for v in dust))
    return look


def _line_kernel(length_px: float, angle_rad: float) -> np.ndarray | None:
    """A centred, normalised line kernel (motion blur) of ``length_px``."""
    if length_px < 1.0:
        return None
    n = int(np.ceil(length_px)) | 1
    k = np.zeros((n, n), np.float32)
    c = n // 2
    d = np.array([np.cos(angle_rad), np.sin(angle_rad)]) * (length_px - 1) / 2
    cv2.line(
        k,
        (round(c - d[0]), round(c - d[1])),
        (round(c + d[0]), round(c + d[1])),
        1.0,
        1,
        cv2.LINE_AA,
    )
    k = (k + k[::-1, ::-1]) / 2  # symmetric: the blur moves no centroid
    return k / k.sum()


#: 8-bit render value -> linear light (the render taken as sRGB-like gamma 2.2)
_TO_LINEAR = ((np.arange(256, dtype=np.float32) / 255.0) ** 2.2).astype(np.float32)
#: linear light is quantised to this many levels before the camera's gamma encodes it
ENCODE_LEVELS = 4096


@lru_cache(maxsize=32)
def _encoder(gamma: float) -> np.ndarray:
    """(ENCODE_LEVELS,) uint8: quantised linear light -> the camera's 8-bit output."""
    x = np.linspace(0.0, 1.0, ENCODE_LEVELS)
    return (x ** (1.0 / gamma) * 255.0 + 0.5).astype(np.uint8)


_NOISE_POOL: dict[tuple, np.ndarray] = {}
NOISE_POOL_SEED = 20_250


def _noise_field(shape: tuple, rng: np.random.Generator) -> np.ndarray:
    """Unit Gaussian noise of ``shape``: a window, at an offset drawn from the episode's
    generator, of a pool drawn once per shape from a fixed seed (a fresh draw per frame
    costs more than the rest of the camera together; a fixed pool keeps a seed's frames
    the same whatever ran before in the process)."""
    h, w, c = shape
    pool = _NOISE_POOL.get(shape)
    if pool is None:
        pool = np.random.default_rng(NOISE_POOL_SEED).standard_normal(
            (2 * h, 2 * w, c), dtype=np.float32
        )
        _NOISE_POOL[shape] = pool
    y, x = int(rng.integers(h)), int(rng.integers(w))
    return pool[y : y + h, x : x + w]


@lru_cache(maxsize=8)
def _vignette(h: int, w: int, amount: float) -> np.ndarray:
    y, x = np.mgrid[0:h, 0:w].astype(np.float32)
    r2 = ((x - (w - 1) / 2) ** 2 + (y - (h - 1) / 2) ** 2) / (
        ((w - 1) / 2) ** 2 + ((h - 1) / 2) ** 2
    )
    return (1.0 - amount * r2**1.5)[..., None]


def _rain(img: np.ndarray, density: float, rng: np.random.Generator) -> np.ndarray:
    """Bright, thin, slanted streaks (drops close to the lens, out of focus)."""
    h, w = img.shape[:2]
    n = int(density * h * w / 10_000)
    if n == 0:
        return img
    layer = np.zeros((h, w), np.float32)
    slant = rng.normal(0.15, 0.05)
    for x, y, length in zip(
        rng.uniform(0, w, n), rng.uniform(0, h, n), rng.uniform(6, 24, n), strict=True
    ):
        cv2.line(
            layer, (int(x), int(y)), (int(x + slant * length), int(y + length)), 1.0, 1, cv2.LINE_AA
        )
    layer = cv2.GaussianBlur(layer, (0, 0), 0.8)[..., None]
    return img * (1 - 0.35 * layer) + 0.8 * 0.35 * layer


def apply_camera(
    image: np.ndarray,
    depth_m: np.ndarray | None,
    look: CameraLook,
    vibrating: bool,
    rng: np.random.Generator,
) -> np.ndarray:
    """The frame as the site camera records it (see the module text); (H, W, 3) uint8."""
    lin = _TO_LINEAR[image]  # the render as linear light
    h, w = lin.shape[:2]
    if look.haze_per_m > 0 and depth_m is not None:
        d = np.where(depth_m > SKY_DEPTH_M, 1e4, depth_m).astype(np.float32)
        t = np.exp(-look.haze_per_m * d)[..., None]
        lin = lin * t + np.asarray(look.haze_rgb, np.float32) ** 2.2 * (1 - t)
    if look.rain > 0:
        lin = _rain(lin, look.rain, rng)
    if look.defocus_px > 0.3:
        lin = cv2.GaussianBlur(lin, (0, 0), look.defocus_px)
    shake = look.vibration_shake_px if vibrating else look.shake_px
    kernel = _line_kernel(shake * rng.uniform(0.5, 1.0), rng.uniform(0, np.pi))
    if kernel is not None:
        lin = cv2.filter2D(lin, -1, kernel, borderType=cv2.BORDER_REPLICATE)
    if look.vignetting > 0:
        lin = lin * _vignette(h, w, look.vignetting)
    lin = lin * (2.0**look.exposure_ev) * np.asarray(look.white_balance, np.float32)
    if look.noise_sigma > 0:  # shot noise grows with the signal, read noise does not
        sigma = look.noise_sigma / 255.0 * np.sqrt(0.3 + 2.0 * np.clip(lin, 0, 1))
        lin = lin + _noise_field(lin.shape, rng) * sigma
    if look.ir_night:  # the sensor's mono channel: a mix of what R, G and B see
        lin = np.repeat((lin @ np.asarray(look.ir_mix, np.float32))[..., None], 3, axis=2)
    codes = (np.clip(lin, 0, 1) * (ENCODE_LEVELS - 1) + 0.5).astype(np.uint16)
    out = _encoder(look.gamma)[codes]
    if abs(look.hue_shift_deg) > 0.5 and not look.ir_night:
        hsv = cv2.cvtColor(out, cv2.COLOR_RGB2HSV)  # OpenCV hue: 0..179 for 0..358 deg
        hsv[..., 0] = ((hsv[..., 0].astype(int) + round(look.hue_shift_deg / 2)) % 180).astype(
            np.uint8
        )
        out = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)
    if look.jpeg_quality is not None:
        ok, buf = cv2.imencode(".jpg", out, [int(cv2.IMWRITE_JPEG_QUALITY), look.jpeg_quality])
        out = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED) if ok else out
    return out
