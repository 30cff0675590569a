"""The newest theta's profile posterior (``geometry.theta_profile``): nothing added where
the conditional posterior is Gaussian, its excess where a weak frame sits between the
motion prior's peak and its own data (a rack that began to turn), and while a camera
starts up, with the camera re-solved at each theta."""

import contextlib

import numpy as np
import pytest

from vibrack.angles import rack_angle_error_deg
from vibrack.errors import GeometryDegenerate
from vibrack.geometry import AngleEstimator
from vibrack.geometry.estimator import SequenceEstimator
from vibrack.geometry.motion_prior import MotionPrior
from vibrack.geometry.sequences import SequenceSpec, generic_sequence
from vibrack.geometry.solver_config import SolverConfig
from vibrack.geometry.theta_profile import (
    camera_free_excess_var,
    excess_theta_var,
    profile_cost,
    start_up_grid_rad,
)
from vibrack.geometry.window_prior import LocalProblem, WindowFrame, WindowState, solve_window
from vibrack.geometry.window_terms import WindowData

OFF = SolverConfig(theta_profile_sigmas=0.0)


def _settled(noise_px: float, frames: int = 40):
    """An estimator after ``frames`` frames of a generated sequence, and the newest
    frame's local problem at its camera."""
    spec = SequenceSpec(noise_px=noise_px, outlier_rate=0.0)
    _, seq = generic_sequence(np.random.default_rng(73_100), frames, spec, sequence="c")
    est = SequenceEstimator()
    for fr in seq:
        with contextlib.suppress(GeometryDegenerate):  # a refused frame: the state goes on
            est.step(fr.obs)
    st = est.state
    fr = st.frames[-1]
    data = WindowData(fr.obs.xy[None], est._point_weights(fr.obs)[None], est.mount_pts,
                      est.cuboid_pts)  # fmt: skip
    return est, st, LocalProblem(st, data, est.noise_px, est.config)


def test_the_profile_cost_is_the_local_problems_at_the_answer():
    est, st, local = _settled(1.0)
    x, x_prev = st.frames[-1].x, st.frames[-2].x
    motion = MotionPrior.of(st.frames[-1].dt_s, est.config)
    F = profile_cost(local, np.array([x[0]]), x, x_prev, motion)[0]
    # the offsets re-solved at the answer's theta cannot cost more than the answer's own
    assert local._total(x, x_prev, motion)[0] + 1e-6 >= F


def test_nothing_is_added_where_the_conditional_is_gaussian():
    est, st, local = _settled(1.0)
    x = st.frames[-1].x
    motion = MotionPrior.of(st.frames[-1].dt_s, est.config)
    h = 1e-3
    F = profile_cost(local, x[0] + np.array([-h, 0.0, h]), x, None, motion)
    laplace = h**2 / (F[0] + F[2] - 2 * F[1])
    assert excess_theta_var(local, x, None, 0.5, est.config) < 0.1 * laplace


def test_a_frame_between_the_motion_peak_and_its_data_is_less_sure():
    """An answer held near the previous one while the frame's data put theta 5 deg
    away (the rack began to turn, the motion prior's peak held it back): the
    conditional is skewed towards the data, far wider about the answer than its
    curvature there (the answers once stated at 1.6 deg while 10 deg off)."""
    est, st, local = _settled(3.0)
    x = st.frames[-1].x  # where the frame's data and the window put it
    dragged = x + np.array([np.deg2rad(5.0), 0.0, 0.0])
    prev = x + np.array([np.deg2rad(5.5), 0.0, 0.0])
    at_data = excess_theta_var(local, x, x, 0.5, est.config)
    held_back = excess_theta_var(local, dragged, prev, 0.5, est.config)
    assert np.sqrt(held_back) > np.deg2rad(2.0), held_back
    assert held_back > 4 * at_data, (at_data, held_back)
    assert excess_theta_var(local, dragged, prev, 0.5, OFF) == 0.0  # the profile left out


def test_a_pinned_window_holds_its_newest_theta():
    """``solve_window``'s pin: at the answer's own theta it costs nothing more; pinned
    10 deg away the newest theta stays there and the rest re-solves to a higher cost."""
    est, st, _ = _settled(1.0, frames=6)
    data = est._data(st)
    free = solve_window(st, data, est.noise_px, est.config)
    at = solve_window(st, data, est.noise_px, est.config, pin_theta=(free.x[-1, 0], 1e8))
    assert at.cost == pytest.approx(free.cost, abs=1e-3)
    target = free.x[-1, 0] + np.deg2rad(10.0)
    moved = [WindowFrame(fr.obs, fr.x.copy(), fr.dt_s, fr.weight) for fr in st.frames]
    moved[-1].x[0] = target
    trial = WindowState(st.R_b0, st.s.copy(), st.prior, st.width_px, moved)
    away = solve_window(trial, data, est.noise_px, est.config, pin_theta=(target, 1e8))
    assert away.x[-1, 0] == pytest.approx(target, abs=1e-5)
    assert away.cost > free.cost + 1.0


def test_the_start_up_grid_covers_the_half_turn():
    for sigma_deg in (0.5, 5.0, 40.0):
        g = np.rad2deg(start_up_grid_rad(np.deg2rad(sigma_deg)))
        assert 0.0 in g and np.all(np.diff(g) > 0) and np.all(np.abs(g) < 90.0)
        assert np.max(np.diff(g)) <= max(10.0 + 1e-9, 0.5 * sigma_deg + 1e-9)
        assert g.min() < -70.0 and g.max() > 70.0


def test_a_settled_camera_adds_little_with_the_camera_free():
    """Where the window pins the camera down the camera-free profile is about Gaussian:
    nothing much beyond the Laplace variance (and nothing with the profile left out).
    After 40 frames of four generated cameras at 1 px the excess was 0-0.23 of it."""
    est, st, _ = _settled(1.0, frames=40)
    data = est._data(st)
    sol = solve_window(st, data, est.noise_px, est.config, iterations=0)
    excess = camera_free_excess_var(st, data, est.noise_px, est.config, sol)
    assert excess < 0.5 * sol.theta_var[-1], (excess, sol.theta_var[-1])
    assert camera_free_excess_var(st, data, est.noise_px, OFF, sol) == 0.0


def test_a_cameras_first_frame_is_not_sure_of_a_wrong_answer():
    """A camera's first frame (2 px, a generated camera right of the arm): the window
    put theta 52 deg off and its curvature, at a fixed camera, said +/-9.3 deg, where
    the keypoints' information allows no better than +/-16 deg
    (``evaluate.information_bound``).  Re-solving the camera at each theta shows a
    second basin 70 deg away and a plateau between: the frame is refused as uncertain."""
    spec = SequenceSpec(noise_px=2.0, outlier_rate=0.02)
    _, seq = generic_sequence(np.random.default_rng(71_003), 1, spec, sequence="c")
    with pytest.raises(GeometryDegenerate) as refused:
        SequenceEstimator().step(seq[0].obs)
    assert refused.value.reason == "uncertain_angle"


def test_a_revised_start_up_answer_widens_with_the_camera_free():
    """A camera's start-up frame answered again once the camera is known (3 px): its
    smoothed theta was 6.7 deg off with sigma 2.0 deg (3.4 sigma), the curvature at a
    camera that eight frames had not yet pinned down.  Its profile with the camera
    re-solved at each theta widens sigma to about 3 deg, so the answer is within 3 sigma."""
    spec = SequenceSpec(noise_px=3.0, outlier_rate=0.02)
    _, seq = generic_sequence(np.random.default_rng(72_018), 40, spec, sequence="c")
    est = AngleEstimator("robust")
    truth = {fr.obs.t: fr.angle_deg for fr in seq}
    revised = {}
    for fr in seq:
        est.solve(fr.obs)
        revised.update({rv.t: rv for rv in est.start_up_revisions("c")})
    rv = revised[2.0]
    assert rv.ok
    error = abs(rack_angle_error_deg(rv.angle_deg, truth[2.0]))
    assert error > 5.0  # the frame is still a hard one
    assert error < 3.0 * rv.angle_std_deg, (error, rv.angle_std_deg)
