"""Rack keypoint observations and the keypoints-file format (JSON Lines).

One line per detection (ARCHITECTURE.md)::

    {"id": "...", "image_size": [W, H], "keypoints": [[x, y, c], ... 10 rows],
     "sequence": "cam-1", "t": 12.5}

``x, y`` in pixels (RACK_GEOMETRY.md convention), rows in index order 0..9 = paper
points 1..10, ``c`` a confidence or visibility in [0, 1] (0 = missing).  ``sequence``
and ``t`` (seconds) are optional: lines sharing a ``sequence`` come from one fixed
camera, in time order.  Any other fields are kept and passed through.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from vibrack.errors import InputFormatError
from vibrack.rack import NUM_KEYPOINTS


@dataclass
class RackObservation:
    """The 10 keypoints of one rack in one image.

    Attributes:
        xy: (10, 2) pixel coordinates.
        confidence: (10,) in [0, 1]; a point with 0 is missing and its xy is ignored.
        image_size: (W, H) pixels.
        id: the caller's identifier, echoed in results.
        sequence: camera/sequence key; None = an isolated frame.
        t: time in seconds within the sequence, or None.
        extra: any other fields of the input record.
        guessed: (10,) bool, the points taken as guesses (placed by the pose model but
            called hidden: ``vibrack.pipeline.looks.guessed_point_weights``), or None when none
            was; a camera's start-up frames are answered again without them.
        arm_m: (2,) the mount pin's reach and height in the arm plane (metres) from the
            boom and stick inclinometers taken with the frame (``terminal.rods``), or
            None; NaN where a reading is missing.  The sequence estimator uses the
            steps between frames (``geometry.motion_prior``).
    """

    xy: np.ndarray
    confidence: np.ndarray
    image_size: tuple[int, int]
    id: Any = None
    sequence: str | None = None
    t: float | None = None
    extra: dict = field(default_factory=dict)
    guessed: np.ndarray | None = None
    arm_m: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.xy = np.asarray(self.xy, dtype=float)
        if self.arm_m is not None:
            self.arm_m = np.asarray(self.arm_m, dtype=float)
            if self.arm_m.shape != (2,):
                raise InputFormatError(
                    "invalid_input",
                    f"arm_m must be [reach, height] in metres, got {self.arm_m.tolist()}",
                )
        self.confidence = np.asarray(self.confidence, dtype=float)
        if self.guessed is not None:
            self.guessed = np.asarray(self.guessed, dtype=bool).reshape(NUM_KEYPOINTS)
        if self.xy.shape != (NUM_KEYPOINTS, 2):
            raise InputFormatError(
                "invalid_input", f"xy must have shape ({NUM_KEYPOINTS}, 2), got {self.xy.shape}"
            )
        if self.confidence.shape != (NUM_KEYPOINTS,):
            raise InputFormatError(
                "invalid_input",
                f"confidence must have shape ({NUM_KEYPOINTS},), got {self.confidence.shape}",
            )
        visible = self.confidence > 0
        if not np.all(np.isfinite(self.xy[visible])) or not np.all(np.isfinite(self.confidence)):
            raise InputFormatError("invalid_input", "keypoints contain NaN or infinity")
        # a missing point's coordinates are ignored; a null read as NaN must not reach
        # the weighted fits, where 0 x NaN is NaN
        self.xy = np.where(visible[:, None] | np.isfinite(self.xy), self.xy, 0.0)
        if np.any(self.confidence < 0) or np.any(self.confidence > 1):
            raise InputFormatError("invalid_input", "keypoint confidences must lie in [0, 1]")
        w, h = self.image_size
        if not (w > 0 and h > 0):
            raise InputFormatError("invalid_input", f"image_size must be positive, got {w}x{h}")

    @property
    def visible(self) -> np.ndarray:
        """(10,) bool mask of the keypoints present."""
        return self.confidence > 0


def parse_keypoints_record(record: Any) -> RackObservation:
    """One decoded JSON object -> RackObservation.

    Raises:
        InputFormatError: with reason ``invalid_input`` and a message naming the fault.
    """
    if not isinstance(record, dict):
        raise InputFormatError("invalid_input", "each line must be a JSON object")
    try:
        size = record["image_size"]
        rows = record["keypoints"]
    except KeyError as err:
        raise InputFormatError("invalid_input", f"missing field {err.args[0]!r}") from None
    if not (isinstance(size, list | tuple) and len(size) == 2 and all(_is_number(v) for v in size)):
        raise InputFormatError("invalid_input", "image_size must be [W, H]")
    if not (isinstance(rows, list) and len(rows) == NUM_KEYPOINTS):
        got = len(rows) if isinstance(rows, list) else type(rows).__name__
        raise InputFormatError(
            "invalid_input", f"keypoints must be {NUM_KEYPOINTS} rows, got {got}"
        )
    if not all(isinstance(r, list | tuple) and len(r) in (2, 3) for r in rows):
        raise InputFormatError("invalid_input", "each keypoint must be [x, y, c] (or [x, y])")
    if not all(_is_number(v) or v is None for r in rows for v in r):
        raise InputFormatError("invalid_input", "keypoint values must be numbers")
    arr = np.array(
        [[_num(r[0]), _num(r[1]), 1.0 if len(r) == 2 else _num(r[2])] for r in rows], dtype=float
    )
    # A point whose coordinates are null is missing, whatever its confidence says.
    arr[np.isnan(arr[:, 0]) & np.isnan(arr[:, 1]) & ~np.isnan(arr[:, 2]), 2] = 0.0
    seq = record.get("sequence")
    t = record.get("t")
    if t is not None and not _is_number(t):
        raise InputFormatError("invalid_input", "t must be a number (seconds)")
    arm = record.get("arm_m")
    if arm is not None and not (
        isinstance(arm, list | tuple)
        and len(arm) == 2
        and all(_is_number(v) or v is None for v in arm)
    ):
        raise InputFormatError("invalid_input", "arm_m must be [reach, height] in metres")
    known = {"id", "image_size", "keypoints", "sequence", "t", "arm_m"}
    return RackObservation(
        xy=arr[:, :2],
        confidence=arr[:, 2],
        image_size=(int(size[0]), int(size[1])),
        id=record.get("id"),
        sequence=None if seq is None else str(seq),
        t=None if t is None else float(t),
        extra={k: v for k, v in record.items() if k not in known},
        arm_m=None if arm is None else [_num(v) for v in arm],
    )


def parse_keypoints_line(line: str) -> RackObservation:
    """One JSON Lines text line -> RackObservation (InputFormatError if malformed)."""
    try:
        record = json.loads(line)
    except json.JSONDecodeError as err:
        raise InputFormatError(
            "invalid_input", f"not JSON ({err.msg} at column {err.colno})"
        ) from None
    return parse_keypoints_record(record)


def observation_to_record(obs: RackObservation) -> dict:
    """RackObservation -> JSON-ready dict in the keypoints-file format."""
    rec: dict[str, Any] = {"id": obs.id, "image_size": list(obs.image_size)}
    rec["keypoints"] = [
        [float(x), float(y), float(c)] for (x, y), c in zip(obs.xy, obs.confidence, strict=True)
    ]
    if obs.sequence is not None:
        rec["sequence"] = obs.sequence
    if obs.t is not None:
        rec["t"] = obs.t
    if obs.arm_m is not None:
        rec["arm_m"] = [float(v) if math.isfinite(v) else None for v in obs.arm_m]
    rec.update(obs.extra)
    return rec


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _num(v: Any) -> float:
    return math.nan if v is None else float(v)
