import numpy as np
import pytest

from vibrack.track import AngleKalmanFilter, OneEuroAngleFilter, per_second_mean, subsample_to_fps
from vibrack.track.smoothing import MAX_CARRY_DRIFT_DEG, MAX_CARRY_S


def test_per_second_mean_across_the_wrap():
    t = [0.0, 0.25, 0.5, 0.75, 1.0, 1.5]
    a = [89.0, -89.0, 88.0, -88.0, 10.0, 12.0]
    out = per_second_mean(t, a)
    assert [s.second for s in out] == [0, 1]
    assert abs(out[0].angle_deg) == pytest.approx(90.0, abs=0.01)  # not ~0
    assert out[1].angle_deg == pytest.approx(11.0) and out[1].frames == 2


def test_per_second_mean_reports_gaps():
    out = per_second_mean([0.0, 0.5, 1.0], [None, float("nan"), 5.0])
    assert out[0].frames == 0 and np.isnan(out[0].angle_deg)
    assert out[1].angle_deg == pytest.approx(5.0)


def test_subsample_to_fps_picks_one_frame_per_tick():
    t = np.arange(0, 3, 1 / 30)  # a 30 fps video
    idx = subsample_to_fps(t, 4.0)
    assert len(idx) == 12
    np.testing.assert_allclose(np.diff(t[idx]), 0.25, atol=1 / 30)


@pytest.mark.parametrize(
    "make",
    [
        lambda: AngleKalmanFilter(process_accel_deg_s2=2.0),
        lambda: OneEuroAngleFilter(min_cutoff_hz=0.1, beta=0.05),
    ],
)
def test_filters_reduce_noise_on_a_hold_and_follow_the_wrap(make):
    rng = np.random.default_rng(0)
    f = make()
    truth = 88.0
    raw, filt = [], []
    for k in range(200):
        z = truth + rng.normal(0, 2.0)
        out = f.update(k * 0.25, ((z + 90) % 180) - 90)  # wrapped measurements near +-90
        raw.append(abs(((z - truth + 90) % 180) - 90))
        filt.append(abs(((out - truth + 90) % 180) - 90))
    assert np.mean(filt[50:]) < 0.6 * np.mean(raw[50:])


def test_kalman_rejects_a_single_outlier_but_follows_a_real_turn():
    f = AngleKalmanFilter(measurement_std_deg=1.0)
    for k in range(20):
        f.update(k * 0.5, 10.0)
    assert f.update(10.0, 60.0) == pytest.approx(10.0, abs=1.0)  # one wild frame: gated
    for k in range(21, 30):
        out = f.update(k * 0.5, 60.0)
    assert out == pytest.approx(60.0, abs=2.0)  # it keeps saying 60: follow it


def test_failed_frames_do_not_move_the_filters():
    for f in (AngleKalmanFilter(), OneEuroAngleFilter()):
        f.update(0.0, 20.0)
        assert f.update(0.5, None) == pytest.approx(20.0)


@pytest.mark.parametrize("make", [AngleKalmanFilter, OneEuroAngleFilter])
def test_a_held_angle_is_carried_through_refused_frames_a_turning_one_is_not(make):
    """A refused frame gets the last filtered angle while the rack was held, for at
    most MAX_CARRY_S; in a turn at the rotator's 12 deg/s it would be stale by a
    frame's 6 deg (fresh seed 7403: 13.6 deg 1 s on), so it gets None."""
    held, turning = make(), make()
    for k in range(20):  # 10 s at 2 fps
        held.update(k * 0.5, 30.0 + 0.2 * (-1) ** k)
        turning.update(k * 0.5, -60.0 + 6.0 * k)
    # the last answer at 9.5 s
    # (within the drift allowed, MAX_CARRY_DRIFT_DEG: the Kalman predicts at its rate)
    assert held.update(10.0, None) == pytest.approx(30.0, abs=MAX_CARRY_DRIFT_DEG)
    assert held.update(10.5, None) == pytest.approx(30.0, abs=MAX_CARRY_DRIFT_DEG)
    assert held.update(9.5 + MAX_CARRY_S + 0.1, None) is None  # too old
    assert turning.update(10.0, None) is None
    # an answer again: the filters go on from it
    assert turning.update(10.5, 57.0) is not None
