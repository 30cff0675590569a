"""Wire messages between terminal and server, validated with pydantic in strict mode.

Every message carries ``message_id`` = ``<machine>:<outbox_id>:<seq>``: the machine, the
identity of the terminal outbox that made it (a random 128-bit hex id kept in the
outbox file) and its sequence number there.  A resend has the same id and is stored
once; a terminal started on a fresh outbox numbers from 1 again under a new
``outbox_id``, so its messages are never mistaken for resends of the old ones; and no
id can be taken in advance for another outbox's future messages.  The same id with
other content is a conflict (``store.Store.store_batch``), refused and counted.

Strict: no type is coerced (``"20"`` is not a number, ``true`` is not a coordinate);
unknown fields, out-of-range values and oversized lists are rejected with the field
named (HTTP 422) and nothing is stored.  Times are seconds since the Unix epoch (UTC);
positions plan metres.  Checks that need the server's state (the clock, the block's
outline) are ``vibrack.server.ingest_rules``.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, model_validator

#: a machine's or a block's id: a slug, safe in an MQTT topic, a URL path and a file name
SLUG = r"^[A-Za-z0-9._-]{1,64}$"
MachineId = Annotated[str, Field(min_length=1, max_length=64, pattern=SLUG)]
BlockId = Annotated[str, Field(min_length=1, max_length=64, pattern=SLUG)]
OutboxId = Annotated[str, Field(pattern=r"^[0-9a-f]{32}$")]
MessageId = Annotated[
    str, Field(min_length=36, max_length=128, pattern=r"^[A-Za-z0-9._-]+:[0-9a-f]{32}:[0-9]+$")
]
#: sequence numbers are 64-bit end to end (the store's column is BIGINT)
MAX_SEQ = 2**63 - 1
Coordinate = Annotated[float, Field(ge=-1e7, le=1e7, allow_inf_nan=False)]
Point2 = Annotated[list[Coordinate], Field(min_length=2, max_length=2)]
Point3 = Annotated[list[Coordinate], Field(min_length=3, max_length=3)]
Seconds = Annotated[float, Field(ge=0, le=1e11, allow_inf_nan=False)]
MAX_RODS = 24


class _Message(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)

    message_id: MessageId
    machine: MachineId
    outbox_id: OutboxId
    seq: int = Field(ge=1, le=MAX_SEQ)

    @model_validator(mode="after")
    def _id_matches(self):
        expected = f"{self.machine}:{self.outbox_id}:{self.seq}"
        if self.message_id != expected:
            raise ValueError(f"message_id must be '<machine>:<outbox_id>:<seq>' = '{expected}'")
        return self


class Telemetry(_Message):
    """A terminal's status of one second."""

    t_s: Seconds
    position_m: Point3 | None  # None: no GNSS fix
    gnss_fix: int = Field(ge=0, le=9)
    # None: the sensor's reading is missing or stale (the terminal places no rods then)
    heading_deg: float | None = Field(ge=-360, le=720, allow_inf_nan=False)
    boom_deg: float | None = Field(ge=-180, le=180, allow_inf_nan=False)
    stick_deg: float | None = Field(ge=-180, le=180, allow_inf_nan=False)
    rack_angle_deg: float | None = Field(default=None, gt=-90, le=90, allow_inf_nan=False)
    angle_quality: float | None = Field(default=None, ge=0, allow_inf_nan=False)
    rods_xy_m: list[Point2] = Field(default_factory=list, max_length=MAX_RODS)
    depth_m: float | None = Field(default=None, ge=-50, le=50, allow_inf_nan=False)
    phase: str | None = Field(default=None, max_length=32)
    #: a simulated machine accepts operator commands from the dashboard's panel
    simulated: bool = False
    #: messages the server refused for good, kept in the terminal's outbox
    dead_letters: int = Field(default=0, ge=0)


class InsertionMessage(_Message):
    """One finished insertion."""

    block_id: BlockId
    start_s: Seconds
    end_s: Seconds
    dwell_s: float = Field(ge=0, le=3600, allow_inf_nan=False)
    rods_xy_m: list[Point2] = Field(min_length=1, max_length=MAX_RODS)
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


def message_times_s(msg: _Message) -> list[float]:
    """The times a message states (telemetry: ``t_s``; an insertion: start and end)."""
    if isinstance(msg, InsertionMessage):
        return [msg.start_s, msg.end_s]
    return [msg.t_s]
