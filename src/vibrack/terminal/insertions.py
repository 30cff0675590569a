"""Insertion detection on the vehicle terminal: depth crosses in, dwell, depth crosses out.

Fed one sample per reading (time, rod depth below the surface from the lasers, rod
positions, rack angle and its quality), :class:`InsertionDetector` emits one
:class:`InsertionRecord` per finished insertion.  Hysteresis keeps laser noise from
splitting an insertion: it starts when the rods go ``enter_m`` into the concrete and
ends when they come back above ``exit_m``.  The dwell is the time the rods spent deep
enough to reach the previous layer (layer thickness + the minimum into the previous
lift, DOMAIN.md); the rods' position is the median over that time.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vibrack.angles import circular_mean_rack_angle_deg


@dataclass
class InsertionRecord:
    """One finished insertion (times in seconds, positions in plan metres)."""

    start_s: float
    end_s: float
    dwell_s: float
    max_depth_m: float
    depth_ok: bool
    rods_xy_m: np.ndarray
    rack_angle_deg: float | None
    angle_quality: float | None
    samples: int

    def to_record(self) -> dict:
        return {
            "start_s": self.start_s,
            "end_s": self.end_s,
            "dwell_s": self.dwell_s,
            "max_depth_m": self.max_depth_m,
            "depth_ok": self.depth_ok,
            "rods_xy_m": np.round(self.rods_xy_m, 4).tolist(),
            "rack_angle_deg": self.rack_angle_deg,
            "angle_quality": self.angle_quality,
            "samples": self.samples,
        }


@dataclass
class InsertionDetector:
    """State machine over depth samples.

    Args:
        required_depth_m: depth that reaches the previous layer (layer + minimum into it).
        enter_m / exit_m: hysteresis thresholds of the rods' depth below the surface.
    """

    required_depth_m: float = 0.55
    enter_m: float = 0.05
    exit_m: float = 0.02
    _active: bool = False
    _samples: list = field(default_factory=list)

    def update(
        self,
        t_s: float,
        depth_m: float,
        rods_xy_m,
        rack_angle_deg: float | None = None,
        angle_quality: float | None = None,
    ) -> InsertionRecord | None:
        """Feed one sample; returns a record when an insertion has just ended."""
        if not np.isfinite(depth_m):
            return None  # a laser drop-out: neither in nor out
        if not self._active:
            if depth_m >= self.enter_m:
                self._active = True
                self._samples = [
                    (t_s, depth_m, np.asarray(rods_xy_m, float), rack_angle_deg, angle_quality)
                ]
            return None
        if depth_m > self.exit_m:
            self._samples.append(
                (t_s, depth_m, np.asarray(rods_xy_m, float), rack_angle_deg, angle_quality)
            )
            return None
        self._active = False
        return self._finish(end_s=t_s)

    def _finish(self, end_s: float) -> InsertionRecord:
        s = self._samples
        t = np.array([x[0] for x in s])
        depth = np.array([x[1] for x in s])
        deep = depth >= self.required_depth_m
        if deep.any():
            dwell = float(t[deep][-1] - t[deep][0])
            if len(t) > 1:  # count the last deep sample's own interval too
                dwell += float(np.median(np.diff(t)))
            use = deep
        else:
            dwell, use = 0.0, np.ones(len(s), bool)
        rods = np.median(np.stack([x[2] for x in s])[use], axis=0)
        angles = [x[3] for x, u in zip(s, use, strict=True) if u and x[3] is not None]
        quals = [x[4] for x, u in zip(s, use, strict=True) if u and x[4] is not None]
        angle = circular_mean_rack_angle_deg(np.array(angles))[0] if angles else None
        return InsertionRecord(
            start_s=float(t[0]),
            end_s=float(end_s),
            dwell_s=dwell,
            max_depth_m=float(depth.max()),
            depth_ok=bool(deep.any()),
            rods_xy_m=rods,
            rack_angle_deg=angle,
            angle_quality=float(np.median(quals)) if quals else None,
            samples=len(s),
        )
