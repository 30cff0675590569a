"""The window's structured linear algebra (``geometry.window_linear``) against NumPy's
dense solve and inverse, on the information of a window the estimator solved on a
generated sequence (with the motion prior's Fisher correction and a step of another
motion prior, as ``solve_window`` and ``theta_shift_under`` use it), on a long window
and on a one-frame window; and the structure it relies on, checked on that window."""

import numpy as np
import pytest

from vibrack.geometry.sequences import SequenceSpec
from vibrack.geometry.window_linear import arrow_solve, theta_variances
from vibrack.geometry.window_prior import (
    _motion_fisher_correction,
    _step_blocks,
    solve_window,
    window_motion,
)
from vibrack.geometry.window_terms import N_LOCAL, N_SHARED

from .fed import fed_estimator


@pytest.fixture(scope="module")
def window():
    est = fed_estimator(73_200, 40, SequenceSpec(noise_px=2.0, outlier_rate=0.02))
    st = est.state
    result = solve_window(st, est._data(st), est.noise_px, est.config)
    return est, result


def _arrow_mask(n_frames: int) -> np.ndarray:
    P = N_SHARED + N_LOCAL * n_frames
    mask = np.zeros((P, P), bool)
    mask[:N_SHARED], mask[:, :N_SHARED] = True, True
    for i in range(n_frames):
        a = N_SHARED + N_LOCAL * i
        mask[a : a + 2 * N_LOCAL, a : a + 2 * N_LOCAL] = True  # its block and the next's
    return mask


def test_a_solved_windows_information_has_the_arrow_structure(window):
    _, result = window
    H = result.information
    outside = ~_arrow_mask(len(result.x))
    assert outside.any() and np.all(H[outside] == 0.0)


def test_solves_and_theta_variances_match_the_dense_ones_on_a_solved_window(window):
    est, result = window
    motion = window_motion(est.state.frames, est.config)
    H = result.information + _motion_fisher_correction(result.x, motion)
    rng = np.random.default_rng(1)
    g = rng.normal(size=len(H))
    dense = np.linalg.solve(H, g)
    assert arrow_solve(H, g) == pytest.approx(dense, rel=1e-9, abs=1e-12 * np.abs(dense).max())
    want = np.diag(np.linalg.inv(H))[N_SHARED::N_LOCAL]
    assert theta_variances(H) == pytest.approx(want, rel=1e-9)
    # a step of another motion prior can make the frames' block indefinite in places
    other = H + _step_blocks(rng.normal(scale=0.3, size=(len(result.x) - 1, 3)), len(result.x))
    assert arrow_solve(other, g) == pytest.approx(np.linalg.solve(other, g), rel=1e-8)


@pytest.mark.parametrize("n_frames", [1, 2, 120])
def test_random_arrow_matrices_of_any_length(n_frames):
    rng = np.random.default_rng(n_frames)
    P = N_SHARED + N_LOCAL * n_frames
    J = rng.normal(size=(2 * P, P))
    H = np.where(_arrow_mask(n_frames), J.T @ J, 0.0) + P * np.eye(P)
    g = rng.normal(size=P)
    assert arrow_solve(H, g) == pytest.approx(np.linalg.solve(H, g), rel=1e-9, abs=1e-12)
    want = np.diag(np.linalg.inv(H))[N_SHARED::N_LOCAL]
    assert theta_variances(H) == pytest.approx(want, rel=1e-9)


def test_a_singular_information_raises_as_numpy_does():
    H = np.eye(N_SHARED + N_LOCAL)
    H[N_SHARED, N_SHARED] = 0.0  # theta unconstrained
    with pytest.raises(np.linalg.LinAlgError):
        arrow_solve(H, np.ones(len(H)))
    with pytest.raises(np.linalg.LinAlgError):
        theta_variances(H)
    H = np.eye(N_SHARED + N_LOCAL)
    H[0, 0] = 0.0  # the focal length unconstrained
    with pytest.raises(np.linalg.LinAlgError):
        arrow_solve(H, np.ones(len(H)))
