"""The look of an episode: paints, materials, light, distractors that look like rack
edges, the camera's field of view, sensor and mount, and the site camera's effects.

Drawn from the scenario's ``look`` (``scenario.LookConfig``) with a generator of its
own, so the plain look draws nothing and leaves every other seeded choice of the
episode (its machine's path, its distractors) as it was. Paints are real equipment
colours (RGB ranges, linear-ish 0..1); lights are the conditions a cab camera works in,
from sun to night under floodlights (where an IR camera turns monochrome).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from vibrack.calibration import Lens
from vibrack.camera import Intrinsics
from vibrack.errors import VibrackError
from vibrack.sim.camera_effects import CameraLook, draw_camera_look
from vibrack.sim.lens import LensWarp
from vibrack.sim.scenario import Scenario

#: RGB ranges of real equipment paint and surfaces (low, high per channel)
PAINT_RGB = {
    "yellow": ((0.80, 0.62, 0.00), (0.95, 0.80, 0.15)),
    "orange": ((0.80, 0.35, 0.00), (0.95, 0.55, 0.10)),
    "red": ((0.55, 0.05, 0.03), (0.80, 0.15, 0.10)),
    "blue": ((0.05, 0.15, 0.45), (0.15, 0.35, 0.75)),
    "green": ((0.10, 0.35, 0.10), (0.25, 0.55, 0.20)),
    "grey": ((0.25, 0.25, 0.25), (0.55, 0.55, 0.55)),
    "steel": ((0.55, 0.56, 0.58), (0.75, 0.76, 0.78)),
    "rust": ((0.40, 0.18, 0.08), (0.60, 0.30, 0.15)),
    "mud": ((0.35, 0.28, 0.20), (0.50, 0.42, 0.32)),
    "purple": ((0.30, 0.08, 0.40), (0.50, 0.20, 0.60)),  # HELD_OUT_PAINTS: never drawn
}
#: the second stream of an episode's generator (``[seed, episode, LOOK_STREAM]``)
LOOK_STREAM = 7919
#: the widest pinhole the renderer is asked for (a lens whose rays need more is softened)
MAX_RENDER_FOVY_DEG = 130.0


@dataclass
class LookVariation:
    """One episode's drawn look (recorded with the data set)."""

    rack_paint: str
    machine_paint: str
    colours: dict[str, str]
    specular: float
    shininess: float
    light: str
    hoses: int
    rebar: bool
    scaffolding: bool
    near_machine: bool
    width: int
    height: int
    fovy_deg: float
    camera: CameraLook
    photo: str | None = None
    mount_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    mount_offset_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    hose_seed: int = 0
    lights: dict = field(default_factory=dict)
    #: {surface: "noise" or a photo path} of the textured surfaces (``sim.textures``)
    textures: dict = field(default_factory=dict)
    texture_seed: int = 0
    formwork_ties: bool = False

    @property
    def intrinsics(self) -> Intrinsics:
        return Intrinsics.from_fovy(self.width, self.height, self.fovy_deg)

    def lens_warp(self) -> LensWarp:
        return LensWarp(self.intrinsics, self.camera.lens, self.width, self.height)

    def to_record(self) -> dict:
        d = {
            k: getattr(self, k) for k in self.__dataclass_fields__ if k not in ("camera", "colours")
        }
        d["camera_effects"] = self.camera.to_record()
        return d


#: paints with no hue: one level for all three channels (drawn per channel, they tint)
NEUTRAL_PAINTS = ("grey", "steel")


def _rgb(rng, paint: str) -> str:
    lo, hi = PAINT_RGB[paint]
    rgb = rng.uniform(lo, hi)
    if paint in NEUTRAL_PAINTS:
        rgb = np.full(3, rgb.mean())
    return " ".join(f"{v:.3f}" for v in rgb)


def _size(aspect: str, scenario: Scenario) -> tuple[int, int]:
    w = scenario.camera.width
    if aspect == "4:3":
        return w, int(round(w * 3 / 4 / 2)) * 2
    if aspect == "16:9":
        return w, int(round(w * 9 / 16 / 2)) * 2
    return w, scenario.camera.height


def _light(name: str, rng) -> dict:
    """Sun direction and colour, ambient, sky and floodlights of a light condition."""
    az = rng.uniform(0, 2 * np.pi)
    el = {
        "sun": (25, 75),
        "overcast": (40, 80),
        "dawn": (3, 12),
        "dusk": (3, 12),
        "night": (20, 60),
    }[name]
    el = np.deg2rad(rng.uniform(*el))
    sun = (-np.cos(el) * np.cos(az), -np.cos(el) * np.sin(az), -np.sin(el))
    if name == "sun":
        d = rng.uniform(0.5, 0.9)
        rgb, ambient, sky, shadow = (
            (d, d, d * 0.97),
            rng.uniform(0.25, 0.45),
            (0.5, 0.68, 0.9),
            True,
        )
    elif name == "overcast":
        d = rng.uniform(0.1, 0.3)
        rgb, ambient, sky, shadow = (d, d, d), rng.uniform(0.5, 0.7), (0.7, 0.72, 0.74), False
    elif name in ("dawn", "dusk"):
        d = rng.uniform(0.4, 0.7)
        rgb, ambient, sky, shadow = (
            (d, d * 0.6, d * 0.35),
            rng.uniform(0.12, 0.25),
            (0.85, 0.5, 0.3),
            True,
        )
    else:  # night: moonless, the block under floodlights on one or two masts
        d = 0.02
        rgb, ambient, sky, shadow = (d, d, d), rng.uniform(0.02, 0.06), (0.02, 0.02, 0.04), False
    floods = []
    if name == "night":
        for _ in range(int(rng.integers(1, 3))):
            pos = (rng.uniform(2, 12), rng.uniform(-10, 10), rng.uniform(8, 14))
            floods.append({"pos": pos, "power": float(rng.uniform(0.6, 1.0))})
    return {"sun_dir": tuple(float(v) for v in sun), "sun_rgb": tuple(float(v) for v in rgb),
            "ambient": float(ambient), "sky": sky, "shadow": shadow, "floods": floods}  # fmt: skip


def draw_look(
    scenario: Scenario, episode: int, photos: list[str] | None = None
) -> LookVariation | None:
    """The episode's look, or None for the plain look (nothing drawn, nothing changed)."""
    look = scenario.look
    if look.preset == "plain" and look == type(look)(preset="plain"):
        return None
    rng = np.random.default_rng([scenario.seed, episode, LOOK_STREAM])
    machine_paint = str(rng.choice(look.machine_paints))
    same = (
        rng.random() < look.rack_same_as_machine_probability and machine_paint in look.rack_paints
    )
    rack_paint = machine_paint if same else str(rng.choice(look.rack_paints))
    colours = {
        "rack_rgba": _rgb(rng, rack_paint) + " 1",
        "machine_rgba": _rgb(rng, machine_paint) + " 1",
    }
    light_name = str(rng.choice(look.lights))
    light = _light(light_name, rng)
    w, h = _size(str(rng.choice(look.aspect)), scenario)
    fovy = float(rng.uniform(*look.fovy_deg)) if look.fovy_deg else scenario.camera.fovy_deg
    cam_look = draw_camera_look(look.camera_effects, rng)
    if light_name == "night" and rng.random() < look.ir_at_night:
        cam_look = replace(
            cam_look, ir_night=True, ir_mix=tuple(float(v) for v in rng.dirichlet([4.0, 3.0, 2.0]))
        )
    intr = Intrinsics.from_fovy(w, h, fovy)
    for _ in range(8):  # a lens whose rays the renderer cannot reach is softened
        warp = LensWarp(intr, cam_look.lens, w, h)
        if warp.render_fovy_deg <= MAX_RENDER_FOVY_DEG and _monotonic(cam_look.lens, intr, w, h):
            break
        lens = cam_look.lens
        cam_look = replace(
            cam_look, lens=Lens(lens.k1 / 2, lens.k2 / 2, lens.p1, lens.p2, lens.k3 / 2)
        )
    else:
        cam_look = replace(cam_look, lens=Lens())
    jm = look.mount_jitter_m if look.mount_jitter_m is not None else 0.0
    jd = look.mount_jitter_deg if look.mount_jitter_deg is not None else 0.0
    photo = None
    if photos and rng.random() < look.photo_backgrounds:
        photo = str(photos[int(rng.integers(len(photos)))])
    lo, hi = look.hoses_on_rack
    textures = {}
    if rng.random() < look.textures:
        textures = {"ground": "noise", "concrete": "noise", "formwork": "noise"}
        if photos and rng.random() < 0.5:  # boards covered by printed sheeting, posters...
            textures["formwork"] = str(photos[int(rng.integers(len(photos)))])
    return LookVariation(
        rack_paint=rack_paint,
        machine_paint=machine_paint,
        colours=colours,
        specular=float(rng.uniform(*look.specular)),
        shininess=float(rng.uniform(*look.shininess)),
        light=light_name,
        hoses=int(rng.integers(lo, hi + 1)),
        rebar=bool(rng.random() < look.rebar),
        scaffolding=bool(rng.random() < look.scaffolding),
        near_machine=bool(rng.random() < look.near_machine),
        width=w,
        height=h,
        fovy_deg=fovy,
        camera=cam_look,
        photo=photo,
        mount_offset_m=tuple(float(v) for v in rng.normal(0, jm, 3)) if jm else (0.0, 0.0, 0.0),
        mount_offset_deg=tuple(float(v) for v in rng.normal(0, jd, 3)) if jd else (0.0, 0.0, 0.0),
        hose_seed=int(rng.integers(2**31)),
        lights=light,
        textures=textures,
        texture_seed=int(rng.integers(2**31)),
        formwork_ties=bool(look.formwork_ties > 0 and rng.random() < look.formwork_ties),
    )


def _monotonic(lens: Lens, intr: Intrinsics, w: int, h: int) -> bool:
    """Whether the lens maps the frame one-to-one (its radial model has not folded over
    inside the image): distort(undistort(x)) = x at the frame's corners."""
    if lens.is_pinhole:
        return True
    corners = (
        np.array([[0, 0], [w - 1, 0], [0, h - 1], [w - 1, h - 1]], float) - [intr.cx, intr.cy]
    ) / intr.focal_px
    xu = lens.undistort(corners)
    radial = np.linalg.norm(xu, axis=1)
    r = np.linspace(0, radial.max() * 1.02, 200)
    rd = np.linalg.norm(lens.distort(np.column_stack([r, np.zeros_like(r)])), axis=1)
    return bool(np.all(np.diff(rd) > 0) and np.allclose(lens.distort(xu), corners, atol=1e-9))


#: image files a look may take real photographs from
PHOTO_SUFFIXES = (".jpg", ".jpeg", ".png")


def look_photos(scenario: Scenario) -> list[str]:
    """The photographs of ``look.photos_dir`` (sorted; none when it is unset or nothing
    would use them: no photo backgrounds and no textures).

    Raises:
        VibrackError: ``invalid_input`` for a photos_dir that is not a folder."""
    from pathlib import Path

    d = scenario.look.photos_dir
    if not d or (scenario.look.photo_backgrounds <= 0 and scenario.look.textures <= 0):
        return []
    folder = Path(d).expanduser()
    if not folder.is_dir():
        raise VibrackError("invalid_input", f"look photos_dir {d}: no such folder")
    return sorted(str(p) for p in folder.iterdir() if p.suffix.lower() in PHOTO_SUFFIXES)
