"""Where the rods are: the kinematic chain of DOMAIN.md from the machine's sensors.

    O    GNSS antenna on the upper structure (plan metres, RTK fixed only)
    psi  machine heading (deg; 0 = +x, counter-clockwise positive)
    P    boom foot = swing axis + foot offset along psi
    Q    mount pin = P + boom (length, inclinometer pitch) + stick (length, pitch) along psi
    rod_i = Q + Rz(psi - 90 deg + theta) (x_i, y_i)          theta = the rack angle
    depth_i = the rods' reach below the laser minus the laser's range to the concrete

The mount axis x_m points to the machine's right (heading psi - 90 deg), so the rows turn
with psi - 90 deg + theta (RACK_GEOMETRY.md).  Defaults are the simulator's machine
(``vibrack.sim.model``); a real machine sets its own measured offsets.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vibrack.rack import DEFAULT_RACK, RackDimensions


@dataclass(frozen=True)
class MachineGeometry:
    """Measured offsets of one machine (metres; upper-structure frame: x forward, y left, z up).

    antenna_m: GNSS antenna relative to the swing axis at ground level.
    boom_foot_m: (forward, height) of the boom foot relative to the same point.
    laser_below_frame_m: the range finders' height under the rack's lower frame.
    """

    boom_m: float = 5.7
    stick_m: float = 2.9
    antenna_m: tuple[float, float, float] = (-0.2, 1.25, 3.35)
    boom_foot_m: tuple[float, float] = (0.7, 2.05)
    mount_drop_m: float = 0.65  # mount pin to the rack's top face
    laser_below_frame_m: float = 0.05
    rack: RackDimensions = field(default_factory=lambda: DEFAULT_RACK)


@dataclass
class RodPlacement:
    """Rods of one reading: tips (n, 3) plan metres, mount pin (3,), rack row heading (deg)."""

    rod_tips_m: np.ndarray
    pin_m: np.ndarray
    rows_heading_deg: float


def mount_pin_in_arm_plane(geom: MachineGeometry, boom_pitch_deg: float, stick_pitch_deg: float):
    """(reach, height) m of the mount pin from the swing axis at ground level, in the arm
    plane, from the boom and stick inclinometers (pitches to the horizontal, the
    stick's absolute)."""
    a, s = np.deg2rad(boom_pitch_deg), np.deg2rad(stick_pitch_deg)
    reach = geom.boom_foot_m[0] + geom.boom_m * np.cos(a) + geom.stick_m * np.cos(s)
    height = geom.boom_foot_m[1] + geom.boom_m * np.sin(a) + geom.stick_m * np.sin(s)
    return float(reach), float(height)


def place_rods(
    geom: MachineGeometry,
    antenna_xyz_m,
    heading_deg: float,
    boom_pitch_deg: float,
    stick_pitch_deg: float,
    rack_angle_deg: float,
) -> RodPlacement:
    """Rod tip positions from one set of sensor values (inclinometer pitches are angles
    to the horizontal, as Eq. 2 measures them; the stick's is absolute, not relative)."""
    psi = np.deg2rad(heading_deg)
    fwd = np.array([np.cos(psi), np.sin(psi)])
    left = np.array([-np.sin(psi), np.cos(psi)])
    ax, ay, az = geom.antenna_m
    axis_xy = np.asarray(antenna_xyz_m[:2], float) - ax * fwd - ay * left
    ground_z = float(antenna_xyz_m[2]) - az
    reach, height = mount_pin_in_arm_plane(geom, boom_pitch_deg, stick_pitch_deg)
    pin = np.array([*(axis_xy + reach * fwd), ground_z + height])
    rows = psi - np.pi / 2 + np.deg2rad(rack_angle_deg)
    c, sn = np.cos(rows), np.sin(rows)
    offsets = geom.rack.rod_offsets_rack()
    xy = pin[:2] + offsets @ np.array([[c, sn], [-sn, c]])
    tip_z = pin[2] - geom.mount_drop_m - geom.rack.height_m - geom.rack.rod_length_m
    tips = np.column_stack([xy, np.full(len(xy), tip_z)])
    return RodPlacement(tips, pin, float(np.rad2deg(rows)))


def rod_depth_m(geom: MachineGeometry, laser_range_m: float) -> float:
    """How far the rod tips reach below the concrete surface, from a laser's range (m);
    negative = above the surface."""
    return geom.rack.rod_length_m - geom.laser_below_frame_m - laser_range_m
