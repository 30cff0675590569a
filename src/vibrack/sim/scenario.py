"""The scenario file: everything about a simulated run that can be configured.

YAML, validated with pydantic; the defaults give the paper's set-up (a cab camera on
the right of the cab at 640 x 640, 2 fps, a vibration cycle every ~30 s at a dam pour
block, distractors wandering about).  Unknown keys are an error, so a typo does not
silently fall back to a default.
"""

from __future__ import annotations

from pathlib import Path

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from vibrack.errors import VibrackError
from vibrack.rack import RackDimensions


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class CameraConfig(_Strict):
    """The cab camera (position in the cab body frame: x forward, y left, z up)."""

    width: int = Field(640, ge=64, le=4096)
    height: int = Field(640, ge=64, le=4096)
    fovy_deg: float = Field(48.0, gt=5, lt=150)
    position_m: tuple[float, float, float] = (0.6, -0.5, 2.0)  # right front corner of the cab roof
    yaw_deg: float = -3.0  # positive turns left; negative looks towards the boom
    pitch_deg: float = -19.0  # negative looks down
    roll_deg: float = 0.0
    jitter_position_m: float = Field(0.04, ge=0)
    jitter_angle_deg: float = Field(1.0, ge=0)


class OverheadCameraConfig(_Strict):
    height_m: float = Field(25.0, gt=1)
    fovy_deg: float = Field(60.0, gt=5, lt=150)


class RackConfig(_Strict):
    length_m: float = Field(1.6, gt=0)
    width_m: float = Field(0.6, gt=0)
    height_m: float = Field(0.35, gt=0)
    ref_separation_m: float = Field(0.5, gt=0)
    ref_height_m: float = Field(0.3, gt=0)
    rod_diameter_m: float = Field(0.15, gt=0)
    rod_length_m: float = Field(1.0, gt=0)

    def dims(self) -> RackDimensions:
        return RackDimensions(
            length_m=self.length_m,
            width_m=self.width_m,
            height_m=self.height_m,
            ref_separation_m=self.ref_separation_m,
            ref_height_m=self.ref_height_m,
            rod_diameter_m=self.rod_diameter_m,
            rod_length_m=self.rod_length_m,
        )


class MachineConfig(_Strict):
    boom_m: float = Field(5.7, gt=0)
    stick_m: float = Field(2.9, gt=0)
    rotator_range_deg: tuple[float, float] = (-90.0, 90.0)
    max_joint_speed_deg_s: float = Field(12.0, gt=0)
    vertical_speed_m_s: float = Field(0.45, gt=0)


class BlockConfig(_Strict):
    """The pour block in front of the machine (machine frame: x forward, y left)."""

    near_m: float = Field(4.6, gt=0, description="near edge of the worked band from the swing axis")
    far_m: float = Field(8.2, gt=0)
    half_width_m: float = Field(3.0, gt=0)
    layer_m: float = Field(0.5, gt=0)
    previous_lift_m: float = Field(1.0, gt=0)

    @model_validator(mode="after")
    def _band(self) -> BlockConfig:
        if self.far_m <= self.near_m:
            raise ValueError("block far_m must be larger than near_m")
        return self


class VibrationConfig(_Strict):
    radius_m: float = Field(0.5, gt=0, description="radius of action R")
    spacing_factor: float = Field(1.5, gt=0, le=2.0)
    dwell_s: tuple[float, float] = (15.0, 25.0)
    depth_into_previous_m: float = Field(0.1, ge=0)
    travel_clearance_m: float = Field(0.6, gt=0)
    random_angles: bool = True
    #: with random_angles, insertion angles are drawn in this range (degrees) instead of
    #: the rotator's; training data for a part of the half-turn (e.g. end-on views)
    random_angle_range_deg: tuple[float, float] | None = None

    @model_validator(mode="after")
    def _angle_range(self) -> VibrationConfig:
        r = self.random_angle_range_deg
        if r is not None and not -90.0 <= r[0] < r[1] <= 90.0:
            raise ValueError(
                "vibration random_angle_range_deg must be [lo, hi] with -90 <= lo < hi <= 90"
            )
        return self


class SensorNoise(_Strict):
    inclinometer_deg: float = Field(0.1, ge=0)
    heading_deg: float = Field(0.2, ge=0)
    gnss_m: float = Field(0.015, ge=0)
    gnss_float_probability: float = Field(0.02, ge=0, le=1)
    gnss_float_m: float = Field(0.4, ge=0)
    rod_position_m: float = Field(0.02, ge=0, description="noise of the rod positions of Eq. 3")
    laser_m: float = Field(0.01, ge=0)


class DistractorConfig(_Strict):
    people: int = Field(2, ge=0, le=20)
    machines: int = Field(1, ge=0, le=5)
    buckets: int = Field(1, ge=0, le=5)
    speed_m_s: tuple[float, float] = (0.4, 1.4)


class RandomizationConfig(_Strict):
    light: bool = True
    colours: bool = True
    camera_jitter: bool = True


Range = tuple[float, float]


class CameraEffectsConfig(_Strict):
    """What the site camera does to the picture (``sim.camera_effects``, ``sim.lens``):
    ranges drawn once per camera (an episode), probabilities per camera.  The defaults
    are a perfect pinhole camera (the plain look)."""

    distortion_k1: Range = (0.0, 0.0)  # normalised; < 0 barrel (wide cab lenses)
    distortion_k2: Range = (0.0, 0.0)
    tangential_std: float = Field(0.0, ge=0, le=0.01)
    haze_probability: float = Field(0.0, ge=0, le=1)
    haze_per_m: Range = (0.0, 0.0)  # extinction (1/m): 0.02 haze, 0.1 fog
    dust_probability: float = Field(0.0, ge=0, le=1)  # a hazy camera's air is brown dust
    rain_probability: float = Field(0.0, ge=0, le=1)
    rain_streaks: Range = (0.0, 0.0)  # per 10 000 px
    defocus_px: Range = (0.0, 0.0)  # Gaussian sigma
    motion_blur_px: Range = (0.0, 0.0)  # shake while driving and lifting (blur length)
    vibration_blur_px: Range = (0.0, 0.0)  # ... while the rack vibrates
    vignetting: Range = (0.0, 0.0)  # light lost at the corners
    exposure_ev: Range = (0.0, 0.0)
    white_balance_std: float = Field(0.0, ge=0, le=1)  # of the log channel gains
    noise_sigma: Range = (0.0, 0.0)  # 8-bit levels
    gamma: Range = (2.2, 2.2)
    ir_night_probability: float = Field(0.0, ge=0, le=1)
    hue_shift_deg: Range = (0.0, 0.0)
    jpeg_quality: Range | None = None  # None: the scenario's jpeg_quality only

    @model_validator(mode="after")
    def _ranges(self) -> CameraEffectsConfig:
        for name, value in self:
            if isinstance(value, tuple) and len(value) == 2 and value[0] > value[1]:
                raise ValueError(f"camera_effects {name}: give [low, high] with low <= high")
        if (
            self.jpeg_quality is not None
            and not 5 <= self.jpeg_quality[0] <= self.jpeg_quality[1] <= 100
        ):
            raise ValueError("camera_effects jpeg_quality: give [low, high] within 5..100")
        if not (self.vignetting[0] >= 0 and self.vignetting[1] < 1):
            raise ValueError("camera_effects vignetting: give fractions in [0, 1)")
        if self.gamma[0] < 1.0:
            raise ValueError("camera_effects gamma: give values >= 1")
        return self


PAINTS = ("yellow", "orange", "red", "blue", "green", "grey", "steel", "rust", "mud")
#: paints no preset draws: a look that no training data shows (the adaptation curve,
#: benchmarks/adapt_curve.py); a scenario may still name them
HELD_OUT_PAINTS = ("purple",)
LIGHTS = ("sun", "overcast", "dawn", "dusk", "night")


class LookConfig(_Strict):
    """How the scene looks (``sim.look``): paints, materials, light, distractors that
    look like rack edges, the camera's field of view, mount and sensor, and what the
    camera does to the picture.  ``preset`` fills every field not given: ``plain`` is
    the original look (orange racks, one sun, a fixed 48 deg camera), ``randomised``
    draws from all of it (``vibrack simulate``'s default)."""

    preset: str = "plain"
    rack_paints: tuple[str, ...] = ("yellow", "orange")
    machine_paints: tuple[str, ...] = ("yellow",)
    rack_same_as_machine_probability: float = Field(0.0, ge=0, le=1)
    specular: Range = (0.5, 0.5)  # MuJoCo material specular of paint (its default 0.5)
    shininess: Range = (0.5, 0.5)
    lights: tuple[str, ...] = ("sun",)
    #: share of night cameras that switch to monochrome IR (as most site cameras do)
    ir_at_night: float = Field(0.7, ge=0, le=1)
    hoses_on_rack: tuple[int, int] = (0, 0)
    rebar: float = Field(0.0, ge=0, le=1, description="probability of a rebar mesh on the layer")
    scaffolding: float = Field(
        0.0, ge=0, le=1, description="probability of scaffolding at the block"
    )
    near_machine: float = Field(
        0.0, ge=0, le=1, description="probability of a second machine close by"
    )
    formwork_ties: float = Field(
        0.0, ge=0, le=1, description="probability of tie rods through the formwork's top"
    )
    fovy_deg: Range | None = None  # None: camera.fovy_deg
    aspect: tuple[str, ...] = ("scenario",)  # "scenario" (camera.width x height), "4:3", "16:9"
    mount_jitter_m: float | None = Field(None, ge=0)  # None: camera.jitter_position_m
    mount_jitter_deg: float | None = Field(None, ge=0)  # None: camera.jitter_angle_deg
    #: probability of procedural textures on ground, concrete and formwork (photographs
    #: on the formwork where ``photos_dir`` is given)
    textures: float = Field(0.0, ge=0, le=1)
    #: a folder of real photographs for the far background (e.g. York Urban's images)
    photos_dir: str | None = None
    photo_backgrounds: float = Field(
        0.0, ge=0, le=1, description="probability of a real photo as the far background"
    )
    camera_effects: CameraEffectsConfig = CameraEffectsConfig()

    @model_validator(mode="before")
    @classmethod
    def _preset(cls, data):
        if not isinstance(data, dict):
            return data
        preset = data.get("preset", "plain")
        if preset not in LOOK_PRESETS:
            raise ValueError(f"look preset {preset!r}: give one of {sorted(LOOK_PRESETS)}")
        merged = {**LOOK_PRESETS[preset], **data}
        effects = {
            **LOOK_PRESETS[preset].get("camera_effects", {}),
            **data.get("camera_effects", {}),
        }
        merged["camera_effects"] = effects
        return merged

    @model_validator(mode="after")
    def _choices(self) -> LookConfig:
        paints = PAINTS + HELD_OUT_PAINTS
        for name, allowed in (("rack_paints", paints), ("machine_paints", paints), ("lights", LIGHTS),
                              ("aspect", ("scenario", "4:3", "16:9"))):  # fmt: skip
            values = getattr(self, name)
            bad = [v for v in values if v not in allowed]
            if not values or bad:
                raise ValueError(f"look {name}: {bad or 'none'}; choose from {', '.join(allowed)}")
        if self.fovy_deg is not None and not 20 <= self.fovy_deg[0] <= self.fovy_deg[1] <= 120:
            raise ValueError("look fovy_deg: give [low, high] within 20..120")
        return self


#: the looks a scenario starts from (``look.preset``); fields given override them
LOOK_PRESETS: dict[str, dict] = {
    "plain": {},
    "randomised": {
        "rack_paints": PAINTS,
        "machine_paints": PAINTS,
        "rack_same_as_machine_probability": 0.25,
        "specular": (0.0, 0.8),
        "shininess": (0.1, 0.9),
        "lights": LIGHTS,
        "hoses_on_rack": (0, 3),
        "rebar": 0.4,
        "scaffolding": 0.4,
        "near_machine": 0.3,
        "formwork_ties": 0.5,
        "fovy_deg": (40.0, 95.0),
        "aspect": ("scenario", "4:3", "16:9"),
        "mount_jitter_m": 0.15,
        "mount_jitter_deg": 6.0,
        "photo_backgrounds": 0.5,
        "textures": 0.8,
        "camera_effects": {
            "distortion_k1": (-0.3, 0.05),
            "distortion_k2": (0.0, 0.05),
            "tangential_std": 0.001,
            "haze_probability": 0.3,
            "haze_per_m": (0.01, 0.12),
            "dust_probability": 0.35,
            "rain_probability": 0.15,
            "rain_streaks": (2.0, 12.0),
            "defocus_px": (0.0, 1.5),
            "motion_blur_px": (0.0, 4.0),
            "vibration_blur_px": (0.0, 9.0),
            "vignetting": (0.0, 0.5),
            "exposure_ev": (-1.0, 0.7),
            "white_balance_std": 0.12,
            "noise_sigma": (0.5, 6.0),
            "gamma": (1.8, 2.6),
            "ir_night_probability": 0.0,  # set by the night light (``sim.look``)
            "jpeg_quality": (10.0, 60.0),
        },
    },
}


class Scenario(_Strict):
    """A simulated run.  ``frames`` at ``fps`` from the cab camera; ``val_fraction`` of
    the sequences go to the validation split."""

    seed: int = 0
    fps: float = Field(2.0, gt=0, le=60)
    frames: int = Field(120, ge=1)
    sequences: int = Field(1, ge=1, description="independent episodes (new randomisation each)")
    val_fraction: float = Field(0.2, ge=0, le=1)
    physics_timestep_s: float = Field(0.004, gt=0, le=0.02)
    jpeg_quality: int = Field(92, ge=10, le=100)
    camera: CameraConfig = CameraConfig()
    overhead: OverheadCameraConfig = OverheadCameraConfig()
    rack: RackConfig = RackConfig()
    machine: MachineConfig = MachineConfig()
    block: BlockConfig = BlockConfig()
    vibration: VibrationConfig = VibrationConfig()
    noise: SensorNoise = SensorNoise()
    distractors: DistractorConfig = DistractorConfig()
    randomization: RandomizationConfig = RandomizationConfig()
    look: LookConfig = LookConfig()
    #: "mujoco" (rasterised, 6-8 frames/s) or "cycles" (Blender's path tracer through
    #: ``bpy``: physically based, seconds a frame; ``sim.cycles``)
    renderer: str = Field("mujoco", pattern="^(mujoco|cycles)$")
    cycles_samples: int = Field(16, ge=1, le=4096)


class ScenarioError(VibrackError):
    """A scenario file that cannot be used."""


def load_scenario(
    path: Path | None, look: str | None = None, photos: Path | None = None, **overrides
) -> Scenario:
    """Read a scenario YAML (None = the defaults) and apply top-level overrides;
    ``look``: the look's preset (the file's other look fields kept), ``photos``: its
    ``photos_dir``.

    Raises:
        ScenarioError: unreadable file, bad YAML, or a value pydantic rejects; the
            message names the field.
    """
    data: dict = {}
    if path is not None:
        try:
            data = yaml.safe_load(Path(path).read_text(encoding="utf-8")) or {}
        except OSError as err:
            raise ScenarioError(
                "invalid_input", f"cannot read scenario {path}: {err.strerror}"
            ) from None
        except yaml.YAMLError as err:
            raise ScenarioError(
                "invalid_input", f"scenario {path} is not valid YAML: {err}"
            ) from None
        if not isinstance(data, dict):
            raise ScenarioError("invalid_input", f"scenario {path} must be a mapping of settings")
    data.update({k: v for k, v in overrides.items() if v is not None})
    if look is not None or photos is not None:
        given = data.get("look") or {}
        if not isinstance(given, dict):
            raise ScenarioError("invalid_input", "scenario field look: give a mapping of settings")
        data["look"] = {**given, **({"preset": look} if look else {})}
        if photos is not None:
            data["look"]["photos_dir"] = str(photos)
    try:
        return Scenario.model_validate(data)
    except ValidationError as err:
        first = err.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "scenario"
        raise ScenarioError("invalid_input", f"scenario field {where}: {first['msg']}") from None
