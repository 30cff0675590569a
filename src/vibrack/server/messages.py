"""Wire messages between terminal and server, validated with pydantic.

Every message carries ``message_id`` = ``<machine>:<seq>`` (the terminal outbox's), so
the server ignores a resend.  Unknown fields, wrong types, out-of-range values and
oversized lists are rejected with the field named (HTTP 422), and nothing is stored.
Times are seconds since the Unix epoch (UTC); positions plan metres.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, model_validator

MachineId = Annotated[str, Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.\-]+$")]
MessageId = Annotated[str, Field(min_length=3, max_length=96, pattern=r"^[A-Za-z0-9_.\-]+:[0-9]+$")]
Coordinate = Annotated[float, Field(ge=-1e7, le=1e7, allow_inf_nan=False)]
Seconds = Annotated[float, Field(ge=0, le=1e11, allow_inf_nan=False)]
MAX_RODS = 24


class _Message(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=False)

    message_id: MessageId
    machine: MachineId
    seq: int = Field(ge=1)

    @model_validator(mode="after")
    def _id_matches(self):
        if self.message_id != f"{self.machine}:{self.seq}":
            raise ValueError(f"message_id must be '<machine>:<seq>' = '{self.machine}:{self.seq}'")
        return self


class Telemetry(_Message):
    """A terminal's status of one second."""

    t_s: Seconds
    position_m: tuple[Coordinate, Coordinate, Coordinate] | None  # None: no GNSS fix
    gnss_fix: int = Field(ge=0, le=9)
    # None: the sensor's reading is missing or stale (the terminal places no rods then)
    heading_deg: float | None = Field(ge=-360, le=720, allow_inf_nan=False)
    boom_deg: float | None = Field(ge=-180, le=180, allow_inf_nan=False)
    stick_deg: float | None = Field(ge=-180, le=180, allow_inf_nan=False)
    rack_angle_deg: float | None = Field(default=None, gt=-90, le=90, allow_inf_nan=False)
    angle_quality: float | None = Field(default=None, ge=0, allow_inf_nan=False)
    rods_xy_m: list[tuple[Coordinate, Coordinate]] = Field(
        default_factory=list, max_length=MAX_RODS
    )
    depth_m: float | None = Field(default=None, ge=-50, le=50, allow_inf_nan=False)
    phase: str | None = Field(default=None, max_length=32)
    #: a simulated machine accepts operator commands from the dashboard's panel
    simulated: bool = False


class InsertionMessage(_Message):
    """One finished insertion."""

    block_id: str = Field(min_length=1, max_length=64)
    start_s: Seconds
    end_s: Seconds
    dwell_s: float = Field(ge=0, le=3600, allow_inf_nan=False)
    rods_xy_m: list[tuple[Coordinate, Coordinate]] = Field(min_length=1, max_length=MAX_RODS)
    depth_ok: list[bool] = Field(min_length=1, max_length=MAX_RODS)
    max_depth_m: float = Field(ge=-50, le=50, allow_inf_nan=False)
    rack_angle_deg: float | None = Field(default=None, gt=-90, le=90, allow_inf_nan=False)
    angle_quality: float | None = Field(default=None, ge=0, allow_inf_nan=False)

    @model_validator(mode="after")
    def _consistent(self):
        if len(self.depth_ok) != len(self.rods_xy_m):
            raise ValueError(f"{len(self.rods_xy_m)} rods but {len(self.depth_ok)} depth_ok flags")
        if self.end_s < self.start_s:
            raise ValueError("end_s is before start_s")
        if self.dwell_s > self.end_s - self.start_s + 1.0:
            raise ValueError("dwell_s is longer than the insertion")
        return self
