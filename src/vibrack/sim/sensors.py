"""The machine's sensors, exact and noisy (Ren et al. 2024, Eqs. 2 and 3).

* inclinometers on boom and stick: the angle of the line between the hinge points to
  the horizontal, atan(dz / sqrt(dx^2 + dy^2)) (Eq. 2), the run signed along the heading;
* machine heading: base yaw + swing (a dual-antenna GNSS or a compass);
* GNSS antenna on the upper structure: RTK-fixed (NMEA quality 4, ~1.5 cm) or, now
  and then, float (quality 5, decimetres: too coarse for R = 0.5 m, and flagged);
* the rack angle from two rod positions on one row and the heading (Eq. 3):
  theta = atan2(y2 - y1, x2 - x1) - (heading - 90 deg), wrapped into (-90, 90];
* dual laser range finders: rack bottom frame to the concrete surface, straight down.

``read_sensors(..., rng=None)`` gives the exact values; with a generator, each gets
seeded Gaussian noise of the scenario's size.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import mujoco
import numpy as np

from vibrack.angles import wrap_rack_angle_deg
from vibrack.sim.scenario import SensorNoise

FIX_RTK, FIX_FLOAT = 4, 5
#: geom group the laser range finders see (the concrete of the block)
CONCRETE_GROUP = 2


@dataclass
class SensorReading:
    """One reading of every sensor (angles in degrees, positions in metres, world frame)."""

    inclinometer_boom_deg: float
    inclinometer_stick_deg: float
    heading_deg: float
    gnss_m: list[float]
    gnss_fix: int
    rack_angle_deg: float
    rod_row_m: list[list[float]]
    laser_m: list[float]

    def to_record(self) -> dict:
        return asdict(self)


def _site(model, data, name) -> np.ndarray:
    return data.site_xpos[model.site(name).id].copy()


def incline_deg(p: np.ndarray, q: np.ndarray, heading_deg: float) -> float:
    """Eq. 2: angle of p -> q to the horizontal, degrees (positive up).

    The horizontal run is signed along the machine heading, as an inclinometer mounted
    in the arm plane reads it: beyond vertical (a stick folded back towards the cab) the
    paper's sqrt(dx^2 + dy^2) would lose the sign and fold the angle back.
    """
    d = q - p
    h = np.deg2rad(heading_deg)
    run = d[0] * np.cos(h) + d[1] * np.sin(h)
    return float(np.rad2deg(np.arctan2(d[2], run)))


def rack_angle_eq3_deg(rod_a_xy: np.ndarray, rod_b_xy: np.ndarray, heading_deg: float) -> float:
    """Eq. 3: rack angle from two rods on one row (a -> b along +x_r) and the heading."""
    row = np.rad2deg(np.arctan2(rod_b_xy[1] - rod_a_xy[1], rod_b_xy[0] - rod_a_xy[0]))
    return float(wrap_rack_angle_deg(row - (heading_deg - 90.0)))


def laser_ranges_m(model: mujoco.MjModel, data: mujoco.MjData) -> list[float]:
    """Distances (m) straight down from the two laser sites to the concrete (NaN: no hit)."""
    groups = np.zeros(6, dtype=np.uint8)
    groups[CONCRETE_GROUP] = 1
    out = []
    geomid = np.zeros(1, dtype=np.int32)
    for j in range(2):
        p = _site(model, data, f"laser_{j}")
        dist = mujoco.mj_ray(model, data, p, np.array([0.0, 0.0, -1.0]), groups, 1, -1, geomid)
        out.append(float(dist) if dist >= 0 else float("nan"))
    return out


def read_sensors(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    base_yaw_deg: float,
    noise: SensorNoise | None = None,
    rng: np.random.Generator | None = None,
) -> SensorReading:
    """All sensors at the current state; exact when ``rng`` is None."""
    noisy = rng is not None and noise is not None

    def n(sigma: float, size=None):
        return rng.normal(0.0, sigma, size) if noisy else (0.0 if size is None else np.zeros(size))

    swing = np.rad2deg(data.qpos[model.joint("swing").qposadr[0]])
    heading = float(base_yaw_deg + swing)
    boom = incline_deg(_site(model, data, "boom_foot"), _site(model, data, "stick_foot"), heading)
    stick = incline_deg(_site(model, data, "stick_foot"), _site(model, data, "stick_tip"), heading)
    fix = FIX_RTK
    gnss = _site(model, data, "gnss_antenna")
    if noisy:
        fix = FIX_FLOAT if rng.random() < noise.gnss_float_probability else FIX_RTK
        gnss = gnss + n(noise.gnss_float_m if fix == FIX_FLOAT else noise.gnss_m, 3)
    rods = np.array([_site(model, data, f"rod_tip_{i}") for i in (0, 2)])  # row -W/2, -x -> +x
    rods_measured = rods + (n(noise.rod_position_m, (2, 3)) if noisy else 0.0)
    heading_measured = heading + (n(noise.heading_deg) if noisy else 0.0)
    lasers = laser_ranges_m(model, data)
    return SensorReading(
        inclinometer_boom_deg=boom + (n(noise.inclinometer_deg) if noisy else 0.0),
        inclinometer_stick_deg=stick + (n(noise.inclinometer_deg) if noisy else 0.0),
        heading_deg=float(heading_measured),
        gnss_m=[float(v) for v in gnss],
        gnss_fix=fix,
        rack_angle_deg=rack_angle_eq3_deg(
            rods_measured[0, :2], rods_measured[1, :2], heading_measured
        ),
        rod_row_m=rods_measured.tolist(),
        laser_m=[float(v + (n(noise.laser_m) if noisy else 0.0)) for v in lasers],
    )
