"""Temporal smoothing of rack angles on the 180-degree circle.

* :func:`per_second_mean` - the paper's rule: the angle of each second is the mean of
  that second's frames (Ren et al. 2024, sec. 4.3), here the axial mean of 2 theta so a
  second that straddles +-90 deg is averaged correctly.
* :class:`AngleKalmanFilter` - constant-velocity Kalman filter on the unwrapped angle
  with wrapped innovations and outlier gating (Bar-Shalom et al., *Estimation with
  Applications to Tracking and Navigation*, 2001, sec. 6.3).
* :class:`OneEuroAngleFilter` - the 1-euro filter (Casiez, Roussel & Vogel, CHI 2012),
  on the unwrapped angle.

All are causal.  Defaults were tuned on seeded synthetic cab sequences (a seed the
benchmark does not use); ``benchmarks/bench_geometry.py`` compares them.

A frame without an angle (refused, or no rack) gets the filter's last value carried
only while that is still good: within MAX_CARRY_S of the last measured frame and while
the rack's filtered speed times that age stays within MAX_CARRY_DRIFT_DEG.  In a turn
the carried value goes stale at the rotator's speed (12 deg/s: 13.6 deg off 1 s after
the last answer: docs/experiments/solver-rules.md) and the rods would be placed with
it, so there the frame has no filtered angle either (None).
Convention: angles in degrees, outputs in (-90, 90], times in seconds.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from vibrack.angles import circular_mean_rack_angle_deg, wrap_rack_angle_deg


@dataclass(frozen=True)
class PerSecondAngle:
    """The mean angle of one second: ``second`` (floor of t), its mean, frame count and
    resultant length R (1 = frames agree; low = spread, e.g. the rack turning)."""

    second: int
    angle_deg: float
    frames: int
    resultant: float


#: a frame without an angle carries the filter's last value at most this long after the
#: last measured frame (s) ...
MAX_CARRY_S = 2.0
#: ... and only while |filtered speed| x that age is at most this (deg): a held rack
#: (speed noise ~0.1-0.5 deg/s) keeps its angle through a refused frame, a turning one
#: does not
MAX_CARRY_DRIFT_DEG = 1.0


def carried_deg(
    value_deg: float | None, rate_deg_s: float, last_t_s: float | None, t_s: float
) -> float | None:
    """The filter's ``value_deg`` for a frame at ``t_s`` without a measurement, or None
    when it is too old or the rack was turning (MAX_CARRY_S, MAX_CARRY_DRIFT_DEG)."""
    if value_deg is None or last_t_s is None:
        return None
    age_s = t_s - last_t_s
    if not 0.0 <= age_s <= MAX_CARRY_S or abs(rate_deg_s) * age_s > MAX_CARRY_DRIFT_DEG:
        return None
    return value_deg


def per_second_mean(
    times_s: Iterable[float], angles_deg: Iterable[float | None]
) -> list[PerSecondAngle]:
    """Axial mean of the angles of each whole second; failed frames (None/NaN) are skipped.

    A second whose frames all failed is reported with ``frames=0`` and a NaN angle, so
    gaps stay visible.
    """
    t = np.asarray(list(times_s), dtype=float)
    a = np.array([np.nan if v is None else v for v in angles_deg], dtype=float)
    if len(t) != len(a):
        raise ValueError(f"{len(t)} times but {len(a)} angles")
    if len(t) == 0:
        return []
    seconds = np.floor(t).astype(int)
    out = []
    for sec in range(seconds.min(), seconds.max() + 1):
        sel = (seconds == sec) & np.isfinite(a)
        if not np.any(seconds == sec):
            continue
        mean, R = circular_mean_rack_angle_deg(a[sel])
        out.append(PerSecondAngle(sec, mean, int(sel.sum()), R))
    return out


def subsample_to_fps(times_s: np.ndarray, fps: float) -> np.ndarray:
    """Indices of the frames a camera sampled at ``fps`` would keep: the first frame at
    or after each tick k / fps.  (Site cameras feed the estimator at 4 fps.)"""
    t = np.asarray(times_s, dtype=float)
    if fps <= 0:
        raise ValueError(f"fps must be positive, got {fps}")
    if len(t) == 0:
        return np.zeros(0, dtype=int)
    ticks = np.arange(np.ceil(t[0] * fps - 1e-9), np.floor(t[-1] * fps + 1e-9) + 1) / fps
    idx = np.searchsorted(t, ticks - 1e-9)
    return np.unique(idx[idx < len(t)])


class AngleKalmanFilter:
    """Constant-velocity Kalman filter for the rack angle.

    Args:
        process_accel_deg_s2: std of the angular acceleration (white noise), deg/s^2.
        measurement_std_deg: default per-frame measurement std (deg).
        gate_sigma: innovations beyond this many sigmas are rejected as outliers;
            after ``max_rejections`` in a row the filter re-initialises on the
            measurement (the rack really turned).
    """

    def __init__(
        self,
        process_accel_deg_s2: float = 20.0,
        measurement_std_deg: float = 2.0,
        gate_sigma: float = 4.0,
        max_rejections: int = 3,
    ):
        self.q = process_accel_deg_s2**2
        self.r_default = measurement_std_deg**2
        self.gate = gate_sigma
        self.max_rejections = max_rejections
        self.x: np.ndarray | None = None  # [angle (unwrapped), rate] deg, deg/s
        self.P = np.eye(2)
        self.t: float | None = None
        self.t_measured: float | None = None  # the last frame with an angle (s)
        self.rejections = 0

    def update(
        self, t_s: float, angle_deg: float | None, std_deg: float | None = None
    ) -> float | None:
        """Feed one frame (angle None = failed frame) and return the filtered angle (for a
        failed frame the prediction, while ``carried_deg`` allows it, else None)."""
        if self.x is not None and self.t is not None:
            self._predict(t_s - self.t)
        self.t = t_s
        if angle_deg is None or not math.isfinite(angle_deg):
            rate = 0.0 if self.x is None else float(self.x[1])
            return carried_deg(self.value, rate, self.t_measured, t_s)
        self.t_measured = t_s
        r = self.r_default if std_deg is None else max(std_deg**2, 1e-4)
        if self.x is None:
            self._reset(angle_deg, r)
            return self.value
        z = self.x[0] + float(wrap_rack_angle_deg(angle_deg - self.x[0]))
        innov = z - self.x[0]
        S = self.P[0, 0] + r
        if innov**2 > self.gate**2 * S:
            self.rejections += 1
            if self.rejections >= self.max_rejections:
                self._reset(angle_deg, r)
            return self.value
        self.rejections = 0
        K = self.P[:, 0] / S
        self.x = self.x + K * innov
        self.P = self.P - np.outer(K, self.P[0, :])
        return self.value

    @property
    def value(self) -> float | None:
        return None if self.x is None else float(wrap_rack_angle_deg(self.x[0]))

    def _reset(self, angle_deg: float, r: float) -> None:
        self.x = np.array([float(angle_deg), 0.0])
        self.P = np.diag([r, 30.0**2])
        self.rejections = 0

    def _predict(self, dt: float) -> None:
        dt = max(dt, 0.0)
        F = np.array([[1.0, dt], [0.0, 1.0]])
        Q = self.q * np.array([[dt**4 / 4, dt**3 / 2], [dt**3 / 2, dt**2]])
        self.x = F @ self.x
        self.P = F @ self.P @ F.T + Q


class OneEuroAngleFilter:
    """1-euro filter on the unwrapped rack angle.

    Args:
        min_cutoff_hz: cutoff at rest (lower = smoother holds).
        beta: cutoff increase per deg/s of speed (higher = less lag in turns).
        d_cutoff_hz: cutoff of the speed estimate.
    """

    def __init__(self, min_cutoff_hz: float = 0.1, beta: float = 0.2, d_cutoff_hz: float = 1.0):
        self.min_cutoff = min_cutoff_hz
        self.beta = beta
        self.d_cutoff = d_cutoff_hz
        self.x: float | None = None
        self.dx = 0.0
        self.t: float | None = None

    @staticmethod
    def _alpha(cutoff_hz: float, dt: float) -> float:
        tau = 1.0 / (2 * math.pi * cutoff_hz)
        return 1.0 / (1.0 + tau / max(dt, 1e-6))

    def update(
        self, t_s: float, angle_deg: float | None, std_deg: float | None = None
    ) -> float | None:
        """Feed one frame (None = failed) and return the filtered angle (for a failed
        frame the last one, while ``carried_deg`` allows it, else None)."""
        if angle_deg is None or not math.isfinite(angle_deg):
            return carried_deg(self.value, self.dx, self.t, t_s)
        if self.x is None or self.t is None:
            self.x, self.t = float(angle_deg), t_s
            return self.value
        dt = t_s - self.t
        self.t = t_s
        z = self.x + float(wrap_rack_angle_deg(angle_deg - self.x))
        dx = (z - self.x) / max(dt, 1e-6)
        self.dx += self._alpha(self.d_cutoff, dt) * (dx - self.dx)
        cutoff = self.min_cutoff + self.beta * abs(self.dx)
        self.x += self._alpha(cutoff, dt) * (z - self.x)
        return self.value

    @property
    def value(self) -> float | None:
        return None if self.x is None else float(wrap_rack_angle_deg(self.x))


#: name -> filter factory (the pipeline picks one by name)
FILTERS = {"kalman": AngleKalmanFilter, "one_euro": OneEuroAngleFilter}
