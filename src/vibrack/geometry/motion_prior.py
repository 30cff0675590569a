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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vibrack.geometry.solver_config import SolverConfig
from vibrack.geometry.window_kernel import motion_kernel


@dataclass(frozen=True)
class MotionPrior:
    """The step prior for time steps dt (scalar or (N,)): scales (..., 3) rad, m, m."""

    hold: np.ndarray
    move: np.ndarray
    move_share: float

    @classmethod
    def of(cls, dt_s, config: SolverConfig) -> MotionPrior:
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
        return cls(hold * dt, move * dt, float(config.move_share))

    def terms(self, d: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(cost, IRLS curvature w, Fisher information), each shaped like the steps
        d (..., 3) (module docstring); the gradient of the cost is w * d."""
        d, hold, move = np.asarray(d, float), self.hold, self.move
        if d.shape != hold.shape:
            d, hold, move = (np.ascontiguousarray(a) for a in np.broadcast_arrays(d, hold, move))
        shape = d.shape
        out = motion_kernel(
            d.reshape(-1, 3), hold.reshape(-1, 3), move.reshape(-1, 3), self.move_share
        )
        return out[0].reshape(shape), out[1].reshape(shape), out[2].reshape(shape)
