"""The motion prior's hold/move mixture (geometry/motion_prior.py)."""

from dataclasses import replace

import numpy as np
import pytest

from vibrack.geometry.motion_prior import MotionPrior
from vibrack.geometry.solver_config import DEFAULT_SOLVER_CONFIG, SolverConfig

STEPS = np.array([[0.0, 0.0, 0.0], [0.01, 0.01, -0.02], [0.3, 0.4, -0.5], [-1.2, 2.0, 1.5]])


def test_without_a_move_part_it_is_the_holds_cauchy():
    cfg = replace(DEFAULT_SOLVER_CONFIG, move_share=0.0)
    m = MotionPrior.of(0.5, cfg)
    gamma = (
        np.array([np.deg2rad(cfg.turn_rate_deg_s), cfg.mount_rate_m_s, cfg.mount_rate_m_s]) * 0.5
    )
    cost, w, fisher = m.terms(STEPS)
    assert np.allclose(cost, np.log1p((STEPS / gamma) ** 2))
    assert np.allclose(w, 2.0 / (gamma**2 + STEPS**2))
    assert np.allclose(fisher, 0.5 / gamma**2)


@pytest.mark.parametrize("share", [0.05, 0.15, 0.5])
def test_the_mixtures_gradient_is_its_curvature_times_the_step(share):
    m = MotionPrior.of(
        np.array([0.5, 0.25, 1.0, 0.5]), replace(DEFAULT_SOLVER_CONFIG, move_share=share)
    )
    cost, w, _ = m.terms(STEPS)
    h = 1e-7
    numeric = (m.terms(STEPS + h)[0] - m.terms(STEPS - h)[0]) / (2 * h)
    assert np.allclose(numeric, w * STEPS, rtol=1e-5, atol=1e-6)
    assert np.allclose(cost[0], 0.0)  # a held frame costs nothing


def test_a_move_costs_less_and_pulls_less_than_under_the_hold_alone():
    hold = MotionPrior.of(0.5, replace(DEFAULT_SOLVER_CONFIG, move_share=0.0))
    mixed = MotionPrior.of(0.5, replace(DEFAULT_SOLVER_CONFIG, move_share=0.15))
    big = STEPS[2:]
    assert np.all(mixed.terms(big)[0] < hold.terms(big)[0])
    assert np.all(mixed.terms(big)[1] * np.abs(big) < hold.terms(big)[1] * np.abs(big))
    # a small step is still the hold's: nearly its curvature
    small = STEPS[1:2]
    assert np.allclose(mixed.terms(small)[1], hold.terms(small)[1], rtol=0.2)
    fisher = mixed.terms(big)[2]
    assert np.all(fisher >= 0.5 / mixed.move**2) and np.all(fisher <= 0.5 / mixed.hold**2)


def test_a_move_share_of_one_or_more_is_refused():
    with pytest.raises(ValueError, match="move_share"):
        SolverConfig(move_share=1.0)
