"""The arm's inclinometers in the sequence estimator (``geometry.motion_prior``, "The arm's
sensors"): a measured step of the mount centres the prior on (a, b) and sets its scale,
a missing reading leaves the machine's prior, the moving-machine term vanishes where
every step is measured, and on generated sequences the readings make the answers
better.  Seeds 73 300+ are fixed test data."""

import numpy as np
import pytest

from vibrack.angles import rack_angle_error_deg
from vibrack.errors import InputFormatError
from vibrack.geometry import AngleEstimator
from vibrack.geometry.answer_sigma import moving_model_var
from vibrack.geometry.motion_prior import MotionPrior
from vibrack.geometry.sequences import SequenceSpec, generic_sequence
from vibrack.geometry.solver_config import SolverConfig
from vibrack.geometry.window_prior import solve_window
from vibrack.keypoints import RackObservation, parse_keypoints_record

from .fed import fed_estimator

CFG = SolverConfig()


def test_a_measured_step_centres_the_mounts_prior_and_a_missing_one_does_not():
    steps = np.array([[0.4, -0.1], [np.nan, np.nan]])
    prior = MotionPrior.of(np.array([0.5, 0.5]), CFG, steps)
    d = np.array([[0.02, 0.4, -0.1], [0.02, 0.4, -0.1]])
    cost, w, _ = prior.terms(d)
    assert cost[0, 1:] == pytest.approx([0.0, 0.0])  # the measured step costs nothing
    assert prior.hold[0, 1:] == pytest.approx([CFG.arm_sensor_sigma_m] * 2)
    held = MotionPrior.of(0.5, CFG)
    assert cost[1] == pytest.approx(held.terms(d[1])[0])  # no reading: the machine's prior
    assert cost[0, 0] == pytest.approx(cost[1, 0])  # theta is never measured
    assert w[0, 1] * prior.residual(d)[0, 1] == 0.0  # and no pull on the measured step


def test_the_observation_carries_the_reading_and_rejects_a_bad_one():
    rec = {"image_size": [640, 480], "keypoints": [[1.0, 2.0, 1.0]] * 10, "arm_m": [6.1, None]}
    obs = parse_keypoints_record(rec)
    assert obs.arm_m[0] == 6.1 and np.isnan(obs.arm_m[1]) and "arm_m" not in obs.extra
    with pytest.raises(InputFormatError, match="arm_m"):
        parse_keypoints_record({**rec, "arm_m": [6.1]})
    with pytest.raises(InputFormatError, match="arm_m"):
        RackObservation(np.zeros((10, 2)), np.ones(10), (640, 480), arm_m=[1.0, 2.0, 3.0])


def test_the_moving_machine_term_vanishes_where_the_arm_measures_every_step():
    est = fed_estimator(73_300, 20, SequenceSpec(noise_px=2.0, arm_sigma_m=0.01))
    st = est.state
    result = solve_window(st, est._data(st), est.noise_px, CFG, iterations=0)
    assert np.all(moving_model_var(result, st.frames, CFG) == 0.0)
    for fr in st.frames:  # and without the readings it does not
        fr.obs = RackObservation(fr.obs.xy, fr.obs.confidence, fr.obs.image_size, t=fr.obs.t)
    result = solve_window(st, est._data(st), est.noise_px, CFG, iterations=0)
    assert moving_model_var(result, st.frames, CFG).max() > 0.0


def _run(arm_sigma_m, noise_px=3.0, sequences=3, frames=100):
    errors, refused, n = [], 0, 0
    spec = SequenceSpec(noise_px=noise_px, outlier_rate=0.02, arm_sigma_m=arm_sigma_m)
    for k in range(sequences):
        _, seq = generic_sequence(np.random.default_rng(73_310 + k), frames, spec, sequence="c")
        est = AngleEstimator()
        for fr in seq:
            r = est.solve(fr.obs)
            n += 1
            if r.ok:
                errors.append(abs(rack_angle_error_deg(r.angle_deg, fr.angle_deg)))
            else:
                refused += 1
    return float(np.mean(errors)), refused / n


def test_the_arms_readings_make_the_answers_better():
    """The same keypoints with and without the arm's readings (1 cm error): the mean
    error falls and fewer frames are refused (measured on these three sequences at
    3 px, live answers: mean 2.14 -> 1.28 deg, refused 5.0 -> 3.0 %)."""
    without, refused_without = _run(None)
    with_arm, refused_with = _run(0.01)
    assert with_arm < 0.7 * without, (with_arm, without)
    assert refused_with <= refused_without
