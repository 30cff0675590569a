"""Rack-angle geometry: vanishing points, calibration and angle solvers (pure NumPy).

Public API::

    from vibrack.geometry import AngleEstimator, estimate_angles, calibrate, SegmentGroups
"""

from vibrack.angles import (
    circular_mean_rack_angle_deg,
    rack_angle_error_deg,
    wrap_rack_angle_deg,
)
from vibrack.geometry.calibration import Calibration, SegmentGroups, calibrate
from vibrack.geometry.camera import CameraPlacement, Intrinsics
from vibrack.geometry.result import AngleResult
from vibrack.geometry.solver_config import SolverConfig, load_solver_config
from vibrack.geometry.solvers import METHODS, AngleEstimator, estimate_angles

__all__ = [
    "METHODS",
    "AngleEstimator",
    "AngleResult",
    "Calibration",
    "CameraPlacement",
    "Intrinsics",
    "SegmentGroups",
    "SolverConfig",
    "calibrate",
    "circular_mean_rack_angle_deg",
    "estimate_angles",
    "load_solver_config",
    "rack_angle_error_deg",
    "wrap_rack_angle_deg",
]
