"""The newest theta's profile posterior (``geometry.theta_profile``): nothing added where
the conditional posterior is Gaussian, its excess where a weak frame sits between the
motion prior's peak and its own data (a rack that began to turn)."""

import contextlib

import numpy as np

from vibrack.errors import GeometryDegenerate
from vibrack.geometry.estimator import SequenceEstimator
from vibrack.geometry.motion_prior import MotionPrior
from vibrack.geometry.sequences import SequenceSpec, generic_sequence
from vibrack.geometry.solver_config import SolverConfig
from vibrack.geometry.theta_profile import excess_theta_var, profile_cost
from vibrack.geometry.window_prior import LocalProblem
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
