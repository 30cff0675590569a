"""Term (2) of the sequence estimator (``geometry.estimator``): the motion prior on a
frame's step from the frame before.

The machine holds (vibrating: the rack still but for the rotator's play and the mount's
sway) or moves (between insertions: the rotator turns the rack, the boom and stick
carry the mount).  Each component of a step d = x_i - x_{i-1} (theta rad, the mount's
a and b m) over dt seconds is a two-part Cauchy mixture,

    p(d) = (1 - pi) C(d; gamma_hold) + pi C(d; gamma_move),   C(d; g) = 1 / (pi g (1 + d^2 / g^2)),

gamma = rate x dt, the hold's rates ``turn_rate_deg_s`` / ``mount_rate_m_s``, the move's
``move_turn_rate_deg_s`` / ``move_mount_rate_m_s`` (the machine's joint speeds), pi
= ``move_share`` (the share of steps taken while moving).  Its cost is -log p(d) less
its value at d = 0; with pi = 0 that is the single Cauchy log(1 + d^2 / gamma_hold^2).
With r(d) the hold part's responsibility, the cost's IRLS curvature (what steers the
solve; the gradient is w d) and its Fisher information (what the posterior covariance
uses, docs/experiments/honest-sigma.md) are

    w(d) = r 2 / (gamma_hold^2 + d^2) + (1 - r) 2 / (gamma_move^2 + d^2)
    I(d) = r / (2 gamma_hold^2) + (1 - r) / (2 gamma_move^2).

A single Cauchy pulls a moving rack back with a force 2 / d that a step of ten
hold-scales still feels; the move part lets a step the machine can take cost little
more than a hold's.

**The arm's sensors.** Where the boom and stick inclinometers give the mount's position
in the arm plane with both frames of a step (``RackObservation.arm_m``, reach and
height, ``terminal.rods``), the step of (a, b) is measured: its prior is then one
Cauchy of scale ``arm_sensor_sigma_m`` centred on the measured step (the mount moves
with the camera's upper structure, so a's and b's steps are the pin's), for the hold
and the move alike.  A move is then informative instead of pulled back.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vibrack.geometry.solver_config import SolverConfig
from vibrack.geometry.window_kernel import motion_kernel


@dataclass(frozen=True)
class MotionPrior:
    """The step prior for time steps dt (scalar or (N,)): scales (..., 3) rad, m, m,
    and the steps' centres (..., 3) (the measured steps of a and b, else 0)."""

    hold: np.ndarray
    move: np.ndarray
    move_share: float
    centre: np.ndarray

    @classmethod
    def of(cls, dt_s, config: SolverConfig, arm_step_m=None) -> MotionPrior:
        """``arm_step_m``: the measured steps of (a, b) (..., 2) m, NaN where a frame of
        the step has no arm reading, or None."""
        dt = np.asarray(dt_s, float)[..., None]
        hold = np.array(
            [np.deg2rad(config.turn_rate_deg_s), config.mount_rate_m_s, config.mount_rate_m_s]
        )
        move = np.array(
            [
                np.deg2rad(config.move_turn_rate_deg_s),
                config.move_mount_rate_m_s,
                config.move_mount_rate_m_s,
            ]
        )
        hold, move = hold * dt, move * dt
        centre = np.zeros(hold.shape)
        if arm_step_m is not None:
            step = np.asarray(arm_step_m, float)
            measured = np.isfinite(step)
            sigma = config.arm_sensor_sigma_m
            centre = np.zeros(np.broadcast_shapes(hold.shape, measured.shape[:-1] + (3,)))
            hold = np.broadcast_to(hold, centre.shape).copy()
            move = np.broadcast_to(move, centre.shape).copy()
            hold[..., 1:] = np.where(measured, sigma, hold[..., 1:])
            move[..., 1:] = np.where(measured, sigma, move[..., 1:])
            centre[..., 1:] = np.where(measured, step, 0.0)
        return cls(hold, move, float(config.move_share), centre)

    def residual(self, d: np.ndarray) -> np.ndarray:
        """The steps d (..., 3) less their centres: what the Cauchy scales measure (the
        gradient of the cost is w * residual)."""
        return np.asarray(d, float) - self.centre

    def terms(self, d: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(cost, IRLS curvature w, Fisher information), each shaped like the steps
        d (..., 3) (module docstring); the gradient of the cost is w * residual(d)."""
        d, hold, move = self.residual(d), self.hold, self.move
        if d.shape != hold.shape:
            d, hold, move = (np.ascontiguousarray(a) for a in np.broadcast_arrays(d, hold, move))
        shape = d.shape
        out = motion_kernel(
            d.reshape(-1, 3), hold.reshape(-1, 3), move.reshape(-1, 3), self.move_share
        )
        return out[0].reshape(shape), out[1].reshape(shape), out[2].reshape(shape)
