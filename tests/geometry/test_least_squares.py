"""The small Levenberg-Marquardt and its robust losses: a Cauchy loss per 2-D point
gives a gross outlier almost no say, Huber still a linear one, plain squares all."""

import numpy as np
import pytest

from vibrack.geometry.least_squares import (
    CauchyLoss,
    finite_difference_problem,
    levenberg_marquardt,
    robust_cost,
    robust_weights,
)


def test_cauchy_weights_and_cost_are_per_point():
    loss = CauchyLoss(2.0)
    r = np.array([0.0, 0.0, 3.0, 4.0])  # two points: on target, 5 px off
    w = robust_weights(r, loss)
    np.testing.assert_allclose(w, [1.0, 1.0, 1 / (1 + 25 / 4), 1 / (1 + 25 / 4)])
    assert robust_cost(r, loss) == pytest.approx(4.0 * np.log1p(25 / 4))
    # small residuals cost what squares cost
    assert robust_cost(np.array([0.01, 0.02]), loss) == pytest.approx(0.0005, rel=1e-3)
    with pytest.raises(ValueError, match="pairs"):
        robust_weights(np.ones(3), loss)


@pytest.mark.parametrize("loss, worst_shift_px", [(None, 3.5), (1.5, 0.5), (CauchyLoss(1.5), 0.05)])
def test_one_point_far_off_moves_the_fit_by_what_its_loss_allows(loss, worst_shift_px):
    """Fit a 2-D translation to 10 points; one of them is 30 px off."""
    rng = np.random.default_rng(0)
    target = rng.normal(0, 20, (10, 2))
    observed = target + np.array([5.0, -3.0]) + rng.normal(0, 0.1, (10, 2))
    observed[4] += [30.0, 0.0]

    def residuals(x):  # (B, 2) translations -> (B, 20)
        return (target[None] + x[:, None, :] - observed[None]).reshape(len(x), -1)

    ev, res, plus = finite_difference_problem(residuals, np.full(2, 1e-6))
    fit = levenberg_marquardt(ev, res, plus, np.zeros(2), max_iter=50, loss=loss)
    shift = float(np.linalg.norm(fit.state - [5.0, -3.0]))
    assert shift < worst_shift_px
    if loss is None:
        assert shift > 2.5  # plain squares: 30 px / 10 points = 3 px in x
