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
        d2 = np.asarray(d, float) ** 2
        gh2 = self.hold**2
        if self.move_share <= 0:
            return np.log1p(d2 / gh2), 2.0 / (gh2 + d2), np.broadcast_to(0.5 / gh2, d2.shape)
        pi, gm2 = self.move_share, self.move**2
        part_hold = (1.0 - pi) / (self.hold * (1.0 + d2 / gh2))
        part_move = pi / (self.move * (1.0 + d2 / gm2))
        total = part_hold + part_move
        at_zero = (1.0 - pi) / self.hold + pi / self.move
        r = part_hold / total
        w = r * 2.0 / (gh2 + d2) + (1.0 - r) * 2.0 / (gm2 + d2)
        fisher = r * 0.5 / gh2 + (1.0 - r) * 0.5 / gm2
        return np.log(at_zero / total), w, fisher
