"""Temporal fusion of per-frame rack angles (per-second means, filters)."""

from vibrack.track.smoothing import (
    FILTERS,
    AngleKalmanFilter,
    OneEuroAngleFilter,
    PerSecondAngle,
    per_second_mean,
    subsample_to_fps,
)

__all__ = [
    "FILTERS",
    "AngleKalmanFilter",
    "OneEuroAngleFilter",
    "PerSecondAngle",
    "per_second_mean",
    "subsample_to_fps",
]
