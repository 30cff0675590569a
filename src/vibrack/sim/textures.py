"""Textures of a look: procedural fractal noise for the ground, the concrete and the
formwork boards, and crops of real photographs (``look.photos_dir``) on the formwork.

Fractal value noise (octaves of a seeded random grid, bicubically upsampled, each half
the amplitude of the one before) is fast enough to make per episode with numpy alone;
the images reach MuJoCo as PNG assets of the model (``MjModel.from_xml_string(xml,
assets)``), so nothing is written to disk.
"""

from __future__ import annotations

import cv2
import numpy as np

#: texture side (px)
SIDE_PX = 256
#: colour ranges (RGB 0..1) of each textured surface: (dark, light)
SURFACE_RGB = {
    "ground": ((0.22, 0.2, 0.17), (0.5, 0.45, 0.38)),
    "concrete": ((0.38, 0.38, 0.37), (0.72, 0.72, 0.7)),
    "formwork": ((0.3, 0.2, 0.1), (0.62, 0.45, 0.25)),
}


def fractal_noise(rng: np.random.Generator, side: int = SIDE_PX, octaves: int = 5) -> np.ndarray:
    """(side, side) float32 in [0, 1]: fractal value noise (tileable enough for texrepeat)."""
    out = np.zeros((side, side), np.float32)
    amplitude, total = 1.0, 0.0
    for k in range(octaves):
        cells = 4 * 2**k
        grid = rng.random((cells, cells)).astype(np.float32)
        grid = np.pad(grid, ((0, 1), (0, 1)), mode="wrap")  # the edges meet when repeated
        up = cv2.resize(
            grid, (side + side // cells, side + side // cells), interpolation=cv2.INTER_CUBIC
        )
        out += amplitude * up[:side, :side]
        total += amplitude
        amplitude /= 2
    out /= total
    return (out - out.min()) / max(float(out.max() - out.min()), 1e-6)


def surface_texture(name: str, rng: np.random.Generator) -> np.ndarray:
    """(SIDE_PX, SIDE_PX, 3) uint8 RGB of a surface: noise between its colour range's ends,
    boards' grain for the formwork."""
    lo, hi = (np.asarray(c, np.float32) for c in SURFACE_RGB[name])
    shift = rng.uniform(-0.06, 0.06, 3).astype(np.float32)
    t = fractal_noise(rng)
    if name == "formwork":  # grain along the boards and the joints between them
        grain = cv2.resize(
            fractal_noise(rng)[:, :8], (SIDE_PX, SIDE_PX), interpolation=cv2.INTER_LINEAR
        )
        t = 0.5 * t + 0.5 * grain
        t[:: SIDE_PX // 4, :] = 0.0
    rgb = lo + (hi - lo) * t[..., None] + shift
    return (np.clip(rgb, 0, 1) * 255).astype(np.uint8)


def photo_texture(path: str, rng: np.random.Generator) -> np.ndarray:
    """A random square crop of a photograph, (SIDE_PX, SIDE_PX, 3) uint8 RGB."""
    img = cv2.imread(path, cv2.IMREAD_COLOR)
    if img is None:
        from vibrack.errors import VibrackError

        raise VibrackError("invalid_input", f"cannot read photo {path}")
    h, w = img.shape[:2]
    s = int(min(h, w) * rng.uniform(0.4, 1.0))
    y, x = int(rng.integers(0, h - s + 1)), int(rng.integers(0, w - s + 1))
    crop = cv2.resize(img[y : y + s, x : x + s], (SIDE_PX, SIDE_PX), interpolation=cv2.INTER_AREA)
    return cv2.cvtColor(crop, cv2.COLOR_BGR2RGB)


def texture_assets(textures: dict[str, str], seed: int) -> dict[str, bytes]:
    """{``<surface>.png``: PNG bytes} of a look's textures ({surface: "noise" or a photo
    path}), drawn from ``seed``."""
    rng = np.random.default_rng(seed)
    assets = {}
    for name, kind in sorted(textures.items()):
        rgb = surface_texture(name, rng) if kind == "noise" else photo_texture(kind, rng)
        ok, buf = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        assets[f"{name}.png"] = buf.tobytes()
    return assets
