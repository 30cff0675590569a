"""Forward and inverse kinematics of the machine, in its own frame.

Machine frame: origin on the swing axis at ground level, x forward, y left, z up,
metres.  Joints (MJCF ``assets/vibrator_site.xml``): swing phi about z; boom pitch
alpha and stick pitch beta about -y (positive raises), relative; mount pitch gamma
holds the mount level, gamma = -(alpha + beta); rack rotation theta about z.

The mount pin P is at swing-axis distance r and height z:
    r = r0 + L1 cos(alpha) + L2 cos(alpha + beta),  z = z0 + L1 sin(alpha) + L2 sin(alpha + beta)
with the boom foot at (r0, z0).  Inverse: the two-link solution with the stick folded
down (beta < 0), as a vibrator works.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vibrack.angles import wrap_rack_angle_deg
from vibrack.errors import VibrackError
from vibrack.sim.model import BOOM_FOOT_X_M, BOOM_FOOT_Z_M, RACK_DROP_M, UPPER_Z_M

JOINTS = ("swing", "boom_pitch", "stick_pitch", "mount_pitch", "rack_rotate")


class Unreachable(VibrackError):
    """A target outside the arm's reach."""


@dataclass(frozen=True)
class Arm:
    """Boom and stick lengths (m) and the boom foot (swing-axis distance, height)."""

    boom_m: float
    stick_m: float
    foot_r_m: float = BOOM_FOOT_X_M
    foot_z_m: float = UPPER_Z_M + BOOM_FOOT_Z_M

    def pin(self, q: np.ndarray) -> np.ndarray:
        """Mount pin position (3,) in the machine frame for joints q (5,) radians."""
        phi, a, b = q[0], q[1], q[2]
        r = self.foot_r_m + self.boom_m * np.cos(a) + self.stick_m * np.cos(a + b)
        z = self.foot_z_m + self.boom_m * np.sin(a) + self.stick_m * np.sin(a + b)
        return np.array([r * np.cos(phi), r * np.sin(phi), z])

    def solve(self, pin: np.ndarray, rack_angle_deg: float) -> np.ndarray:
        """Joints (5,) radians putting the mount pin at ``pin`` (machine frame), level,
        with the rack at ``rack_angle_deg``.

        Raises:
            Unreachable: the pin is out of the arm's reach.
        """
        x, y, z = pin
        phi = np.arctan2(y, x)
        r = np.hypot(x, y) - self.foot_r_m
        h = z - self.foot_z_m
        L1, L2 = self.boom_m, self.stick_m
        D = (r * r + h * h - L1 * L1 - L2 * L2) / (2 * L1 * L2)
        if not -1.0 <= D <= 1.0:
            raise Unreachable("unreachable", f"mount pin {np.round(pin, 2)} m is out of reach")
        beta = -np.arccos(D)
        alpha = np.arctan2(h, r) - np.arctan2(L2 * np.sin(beta), L1 + L2 * np.cos(beta))
        return np.array([phi, alpha, beta, -(alpha + beta), np.deg2rad(rack_angle_deg)])


def pin_height_for_tip(tip_z_m: float, rack_height_m: float, rod_length_m: float) -> float:
    """Mount pin height that puts the rod tips at ``tip_z_m``."""
    return tip_z_m + rod_length_m + rack_height_m + RACK_DROP_M


def rack_angle_for_heading(
    rows_heading_deg: float, swing_rad: float, base_yaw_rad: float = 0.0
) -> float:
    """theta (deg) that turns the rows to a world heading, given the swing.

    The mount axis x_m points to the machine's right: heading = yaw + swing - 90 deg.
    """
    return float(
        wrap_rack_angle_deg(rows_heading_deg - np.rad2deg(base_yaw_rad + swing_rad) + 90.0)
    )
