"""The vehicle terminal's loop: camera + sensors in, telemetry and insertions out.

Per camera frame: the pipeline's rack angle (``vibrack.pipeline``); per reading: rods
placed by the kinematic chain with that angle (``rods.py``), depth from the lasers, the
insertion detector; once a second a telemetry message; each finished insertion a
record.  Every message goes into the durable outbox first and is sent by the
transport (MQTT or HTTP) when the link allows, so a dropped link loses nothing.
GNSS readings without an RTK fix (NMEA quality 4) are flagged in the telemetry and not
used to place rods.

Each frame goes to the pipeline with the mount pin's reach and height from the boom and
stick inclinometers read with it (``frame.meta["arm_m"]``, ``RackObservation.arm_m``): the
angle solver takes the mount's steps between frames as measured.

Sources: the simulator (``SimulatedMachine``: its camera frames and its sensors) or, on a
real machine, a camera with the serial sensor readers (``terminal.serial_readers``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from vibrack.pipeline import AnglePipeline
from vibrack.pipeline.sources import Frame
from vibrack.terminal.insertions import InsertionDetector
from vibrack.terminal.outbox import Outbox
from vibrack.terminal.rods import MachineGeometry, mount_pin_in_arm_plane, place_rods, rod_depth_m

RTK_FIXED = 4


@dataclass
class TerminalConfig:
    machine: str
    block_id: str
    geometry: MachineGeometry
    required_depth_m: float = 0.55
    telemetry_period_s: float = 1.0
    #: a simulated machine (its telemetry says so: the dashboard offers the operator panel)
    simulated: bool = False
    #: the wall-clock time (s since the epoch) of frame time 0: messages are stamped
    #: ``clock_origin_s + frame.t_s``, the frames' times being from their source's start
    #: (None: the loop's start)
    clock_origin_s: float | None = None


def _finite(v: float, missing=None):
    """A float for a message, or ``missing`` for a NaN (a missing or stale reading)."""
    return float(v) if math.isfinite(v) else missing


class TerminalLoop:
    """Turns (frame, sensor reading) pairs into outbox messages."""

    def __init__(self, config: TerminalConfig, pipeline: AnglePipeline, outbox: Outbox):
        self.cfg = config
        self.pipeline = pipeline
        self.outbox = outbox
        self.detector = InsertionDetector(required_depth_m=config.required_depth_m)
        self.clock_origin_s = (
            time.time() if config.clock_origin_s is None else config.clock_origin_s
        )
        self.next_telemetry_s = 0.0
        self.last_rods: np.ndarray | None = None
        self.stats = {
            "frames": 0,
            "insertions": 0,
            "telemetry": 0,
            "no_angle": 0,
            "no_rtk": 0,
            "no_sensors": 0,
        }

    def step(self, frame: Frame, sensors, phase: str | None = None) -> None:
        """One camera frame with the sensor reading taken with it (``SensorReading``);
        ``phase``: what the machine is doing, where it knows (the simulator does)."""
        # the arm's inclinometers tell the sequence estimator how the mount moved
        frame.meta["arm_m"] = mount_pin_in_arm_plane(
            self.cfg.geometry, sensors.inclinometer_boom_deg, sensors.inclinometer_stick_deg
        )
        est = self.pipeline.process(frame)
        self.stats["frames"] += 1
        angle = est.filtered_deg if est.filtered_deg is not None else None
        quality = est.result.angle_std_deg if est.result.ok else None
        if angle is None:
            self.stats["no_angle"] += 1
        rtk = sensors.gnss_fix == RTK_FIXED
        if not rtk:
            self.stats["no_rtk"] += 1
        rods_xy = None
        chain = (sensors.heading_deg, sensors.inclinometer_boom_deg, sensors.inclinometer_stick_deg)
        chain_ok = all(math.isfinite(v) for v in chain) and all(
            math.isfinite(v) for v in sensors.gnss_m
        )
        if not chain_ok:
            self.stats["no_sensors"] += 1
        if angle is not None and rtk and chain_ok:
            rp = place_rods(
                self.cfg.geometry,
                sensors.gnss_m,
                sensors.heading_deg,
                sensors.inclinometer_boom_deg,
                sensors.inclinometer_stick_deg,
                angle,
            )
            rods_xy = rp.rod_tips_m[:, :2]
            self.last_rods = rods_xy
        lasers = [rod_depth_m(self.cfg.geometry, r) for r in sensors.laser_m if math.isfinite(r)]
        depth = min(lasers) if lasers else float("nan")
        rec = self.detector.update(
            frame.t_s,
            depth,
            rods_xy if rods_xy is not None else self._rods_or_nan(),
            angle,
            quality,
        )
        if rec is not None and np.all(np.isfinite(rec.rods_xy_m)):
            self.outbox.put(
                "insertion",
                {
                    "block_id": self.cfg.block_id,
                    "start_s": self.clock_origin_s + rec.start_s,
                    "end_s": self.clock_origin_s + rec.end_s,
                    "dwell_s": rec.dwell_s,
                    "rods_xy_m": np.round(rec.rods_xy_m, 4).tolist(),
                    "depth_ok": [rec.depth_ok] * len(rec.rods_xy_m),
                    "max_depth_m": rec.max_depth_m,
                    "rack_angle_deg": rec.rack_angle_deg,
                    "angle_quality": rec.angle_quality,
                },
            )
            self.stats["insertions"] += 1
        if frame.t_s >= self.next_telemetry_s:
            self.next_telemetry_s = frame.t_s + self.cfg.telemetry_period_s
            self.outbox.put(
                "telemetry",
                {
                    "t_s": self.clock_origin_s + frame.t_s,
                    "dead_letters": self.outbox.dead_count(),
                    "position_m": (
                        [float(v) for v in sensors.gnss_m]
                        if all(math.isfinite(v) for v in sensors.gnss_m)
                        else None
                    ),
                    "gnss_fix": int(sensors.gnss_fix),
                    "heading_deg": _finite(sensors.heading_deg),
                    "boom_deg": _finite(sensors.inclinometer_boom_deg),
                    "stick_deg": _finite(sensors.inclinometer_stick_deg),
                    "rack_angle_deg": angle,
                    "angle_quality": quality,
                    "rods_xy_m": [] if rods_xy is None else np.round(rods_xy, 3).tolist(),
                    "depth_m": None if not math.isfinite(depth) else float(depth),
                    "phase": phase,
                    "simulated": self.cfg.simulated,
                },
            )
            self.stats["telemetry"] += 1

    def _rods_or_nan(self) -> np.ndarray:
        n = 2 * self.cfg.geometry.rack.rods_per_row
        return self.last_rods if self.last_rods is not None else np.full((n, 2), np.nan)
