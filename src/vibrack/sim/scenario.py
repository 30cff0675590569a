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


class ScenarioError(VibrackError):
    """A scenario file that cannot be used."""


def load_scenario(path: Path | None, **overrides) -> Scenario:
    """Read a scenario YAML (None = the defaults) and apply top-level overrides.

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
    try:
        return Scenario.model_validate(data)
    except ValidationError as err:
        first = err.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "scenario"
        raise ScenarioError("invalid_input", f"scenario field {where}: {first['msg']}") from None
