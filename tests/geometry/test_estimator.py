"""The sequence estimator (``vibrack.geometry.estimator``): its stated sigma against its
errors on generated sequences, each prior's effect on its own, the outlier model, and
a refused frame leaving the state as it was.  Seeds 73 000+ are fixed test data (the
benchmark's are 71 000+, the ones the defaults were chosen on 72 000+)."""

import contextlib
from dataclasses import replace

import numpy as np
import pytest

from vibrack.angles import rack_angle_error_deg
from vibrack.errors import GeometryDegenerate
from vibrack.geometry import AngleEstimator
from vibrack.geometry.estimator import SequenceEstimator
from vibrack.geometry.sequences import SequenceSpec, generic_sequence
from vibrack.geometry.solver_config import SolverConfig
from vibrack.geometry.synthetic import cab_sequence


def _z_scores(noise_px: float, sequences: int = 4, frames: int = 80) -> np.ndarray:
    """|error| / stated sigma of every answer on generated sequences (2 % outliers)."""
    z = []
    spec = SequenceSpec(noise_px=noise_px, outlier_rate=0.02)
    for k in range(sequences):
        _, seq = generic_sequence(np.random.default_rng(73_000 + k), frames, spec, sequence="c")
        est = AngleEstimator()
        for fr in seq:
            r = est.solve(fr.obs)
            if r.ok:
                z.append(abs(rack_angle_error_deg(r.angle_deg, fr.angle_deg)) / r.angle_std_deg)
    return np.array(z)


@pytest.mark.parametrize("noise_px", [1.0, 3.0])
def test_the_stated_sigma_covers_the_errors(noise_px):
    """Coverage of the 1, 2 and 3 sigma intervals (a Gaussian's: 68 / 95 / 99.7 %).
    Measured: 82 / 98 / 100 % at 1 px, 52 / 92 / 100 % at 3 px (a hold's frames share
    one camera error, so a few holds decide the lower figures); with the motion prior's
    IRLS curvature in the covariance instead of its Fisher information and no theta
    profile, 76 / 97 / 100 % and 47 / 86 / 98 %."""
    z = _z_scores(noise_px)
    assert len(z) > 280
    assert np.mean(z <= 1) > 0.35 and np.mean(z <= 2) > 0.8
    assert np.mean(z <= 3) > 0.95


def _cab(seed: int, frames: int, noise_px: float):
    return cab_sequence(np.random.default_rng(seed), frames, noise_px, sequence="c")


def test_the_principal_point_prior_holds_the_first_frames_camera():
    """One frame cannot fix the principal point: a tight prior keeps it at the centre, a
    loose one lets it wander with the noise."""
    fr = _cab(81, 1, 1.0)[0]
    W, H = fr.obs.image_size
    off = {}
    for sigma in (1e-4, 0.2):
        est = SequenceEstimator(config=SolverConfig(principal_point_sigma=sigma))
        with contextlib.suppress(GeometryDegenerate):  # an uncertain answer still fuses
            est.step(fr.obs)
        off[sigma] = float(np.hypot(est.camera.cx - (W / 2 - 0.5), est.camera.cy - (H / 2 - 0.5)))
    assert off[1e-4] < 0.1 < off[0.2], off


def test_the_focal_prior_pulls_a_first_frame_towards_its_field_of_view():
    """With a tight prior on log f the first frame's focal length is the prior's field of
    view; with the default loose one it follows the frame."""
    fr = _cab(82, 1, 1.0)[0]
    H = fr.obs.image_size[1]
    wide = (H / 2) / np.tan(np.deg2rad(100.0) / 2)
    tight = SequenceEstimator(config=SolverConfig(fovy_prior_deg=100.0, log_focal_sigma=1e-3))
    loose = SequenceEstimator(config=SolverConfig(fovy_prior_deg=100.0))
    for est in (tight, loose):
        with contextlib.suppress(GeometryDegenerate):
            est.step(fr.obs)
    assert tight.camera.focal_px == pytest.approx(wide, rel=0.01)
    assert loose.camera.focal_px == pytest.approx(fr.camera.focal_px, rel=0.1)


def test_the_motion_prior_steadies_a_held_rack():
    """A held rack at 2 px: with the motion prior the answers of its holds move less from
    frame to frame than with it made so loose that each frame stands alone (measured
    0.61 against 1.21 deg)."""
    frames = _cab(84, 60, 2.0)
    spread = {}
    for rate in (2.0, 1e4):
        est = AngleEstimator(config=SolverConfig(turn_rate_deg_s=rate))
        held = []
        for i, fr in enumerate(frames):
            r = est.solve(fr.obs)
            if r.ok and i >= 20 and fr.angle_deg == frames[i - 1].angle_deg:
                held.append(rack_angle_error_deg(r.angle_deg, fr.angle_deg))
        spread[rate] = float(np.std(np.diff(held)))
    assert spread[2.0] < 0.75 * spread[1e4], spread


def test_the_covariance_takes_the_motion_priors_fisher_information():
    """sigma comes from the motion prior's expected information 1/(2 gamma^2) per step,
    whatever the step: the solve's IRLS curvature 2/(gamma^2 + d^2) is replaced in the
    theta and offset blocks of consecutive frames, and nothing else is touched."""
    from vibrack.geometry.motion_prior import MotionPrior
    from vibrack.geometry.window_prior import _motion_fisher_correction
    from vibrack.geometry.window_terms import N_LOCAL, N_SHARED

    cfg = SolverConfig()
    x = np.array([[0.1, 0.0, 1.0], [0.1, 0.02, 1.0], [0.5, 0.02, 1.3]])  # a hold, then a turn
    dts = np.array([0.5, 0.5, 0.25])
    C = _motion_fisher_correction(x, MotionPrior.of(dts[1:], cfg))
    assert np.allclose(C, C.T) and not C[:N_SHARED].any()
    for i in range(2):
        gamma = MotionPrior.of(dts[i + 1], cfg).hold
        d = x[i + 1] - x[i]
        for k in range(N_LOCAL):
            a, b = N_SHARED + N_LOCAL * i + k, N_SHARED + N_LOCAL * (i + 1) + k
            want = 0.5 / gamma[k] ** 2 - 2.0 / (gamma[k] ** 2 + d[k] ** 2)
            assert C[a, b] == pytest.approx(-want)
    held, turned = C[N_SHARED, N_SHARED], C[N_SHARED + 2 * N_LOCAL, N_SHARED + 2 * N_LOCAL]
    assert held < 0 < turned  # less sure than IRLS on a hold, surer in the turn's tail


def test_a_repeated_view_weighs_less_as_its_errors_correlate():
    """The same frame shown again and again: with correlated detector errors each repeat
    adds less (its weight falls to the floor); with independent errors every repeat
    counts in full."""
    frames = _cab(84, 12, 0.5)
    weights = {}
    for rho, w0 in ((0.9, 1e6), (0.0, 1e6)):
        est = SequenceEstimator(
            config=SolverConfig(view_error_correlation=rho, view_correlation_weight=w0)
        )
        for fr in frames[:10]:
            with contextlib.suppress(GeometryDegenerate):  # the first ones: uncertain
                est.step(fr.obs)
        for k in range(6):
            est.step(replace(frames[10].obs, t=frames[10].obs.t + 0.5 * (k + 1)))
        weights[rho] = [fr.weight for fr in est.state.frames[-6:]]
    assert weights[0.0] == pytest.approx([1.0] * 6, abs=1e-4)
    assert weights[0.9][0] < 0.2 and weights[0.9][-1] <= weights[0.9][0]


def test_a_gross_outlier_is_weighed_out_and_reported():
    """One keypoint 40 px off in a known camera's frame: answered as if it were not
    there, the point named (numbered from 1)."""
    frames = _cab(85, 31, 0.5)
    est = AngleEstimator()
    for fr in frames[:30]:
        est.solve(fr.obs)
    xy = frames[30].obs.xy.copy()
    xy[5] += [40.0, -10.0]
    r = est.solve(replace(frames[30].obs, xy=xy))
    assert r.ok and r.outlier_keypoints == [6], r
    assert abs(rack_angle_error_deg(r.angle_deg, frames[30].angle_deg)) < 1.0


def test_a_refused_frame_leaves_the_state_as_it_was():
    """A frame no rigid rack explains is refused and not fused: the next frame's answer
    is the one it gets without the bad frame in between."""
    frames = _cab(86, 32, 0.5)
    a, b = AngleEstimator(), AngleEstimator()
    for fr in frames[:30]:
        a.solve(fr.obs)
        b.solve(fr.obs)
    rng = np.random.default_rng(0)
    bad = replace(frames[30].obs, xy=frames[30].obs.xy + rng.normal(0, 60, (10, 2)))
    assert a.solve(bad).reason == "inconsistent_keypoints"
    assert a.solve(frames[31].obs).angle_deg == pytest.approx(b.solve(frames[31].obs).angle_deg)


def test_a_solver_config_file_is_read_and_a_wrong_one_named(tmp_path):
    """A YAML ``solver:`` section sets the fields it names; an unknown key, a negative
    number, a count that is not whole or a window shorter than the start-up is one
    line naming the field."""
    from vibrack.geometry.solver_config import load_solver_config

    good = tmp_path / "solver.yaml"
    good.write_text("solver:\n  window_frames: 16\n  bracket_deg: [-45, 0, 45]\n")
    cfg = load_solver_config(good)
    assert cfg.window_frames == 16 and cfg.bracket_deg == (-45.0, 0.0, 45.0)
    assert cfg.turn_rate_deg_s == SolverConfig().turn_rate_deg_s
    counted = SolverConfig(first_window_frames=72.0)  # as a benchmark's --set gives it
    assert counted.first_window_frames == 72 and isinstance(counted.first_window_frames, int)
    from vibrack.geometry.solver_config import config_from_assignments

    set_ = config_from_assignments(["window_frames=36", " move_share = 0.1"])
    assert (set_.window_frames, set_.move_share) == (36, 0.1)
    for bad, named in (("window_frames", "FIELD=NUMBER"), ("window_frame=3", "window_frame")):
        with pytest.raises(ValueError, match=named):
            config_from_assignments([bad])
    for text, named in (
        ("window_frame: 16\n", "window_frame"),
        ("turn_rate_deg_s: -1\n", "turn_rate_deg_s"),
        ("window_frames: 4\n", "window_frames"),
        ("camera_drift_sigma: [0, 0]\n", "camera_drift_sigma"),
        ("outlier_weight: 1.5\n", "outlier_weight"),
        ("moving_model_mass: 2\n", "moving_model_mass"),
        ("first_window_frames: 72.5\n", "first_window_frames"),  # a count: whole
    ):
        bad = tmp_path / "bad.yaml"
        bad.write_text(text)
        with pytest.raises(ValueError, match=named) as err:
            load_solver_config(bad)
        assert "\n" not in str(err.value)


def test_the_moving_model_term_widens_sigma_while_the_mount_moves():
    """A camera's first cycle moves the mount, which the hold's mount prior pulls back
    (the camera absorbs the pull): sigma gains theta's shift under a moving machine's
    prior.  Answers are the same with and without the term (it widens sigma only);
    at 3 px the first 24 frames' answers beyond 2 sigma fall (measured 7 -> 0 on these
    three sequences) and the held frames at the end are widened little (medians
    0.37-0.56 deg at the start, 0.00-0.03 deg at frames 40-49)."""
    spec = SequenceSpec(noise_px=3.0, outlier_rate=0.02)
    beyond_2, widened_start, widened_late = {0.0: 0, 1.0: 0}, [], []
    for seed in (73_001, 73_003, 73_004):
        _, seq = generic_sequence(np.random.default_rng(seed), 50, spec, sequence="c")
        answers = {}
        for mass in (0.0, 1.0):
            # the term in isolation: the window marginalises from frame 24 on, so the
            # first cycle's moves have left it by frames 40-49
            config = SolverConfig(moving_model_mass=mass, first_window_frames=24)
            est = SequenceEstimator(config=config)
            rows = []
            for fr in seq:
                try:
                    a = est.step(fr.obs)
                    rows.append((a.rack_angle_deg, a.angle_std_deg))
                except GeometryDegenerate:
                    rows.append((np.nan, np.nan))
            answers[mass] = np.array(rows)
            err = np.array([abs(rack_angle_error_deg(a, fr.angle_deg)) if a == a else np.nan
                            for a, fr in zip(answers[mass][:, 0], seq, strict=True)])  # fmt: skip
            beyond_2[mass] += int(np.nansum(err[:24] > 2 * answers[mass][:24, 1]))
        both = ~np.isnan(answers[0.0][:, 0]) & ~np.isnan(answers[1.0][:, 0])
        assert np.allclose(answers[0.0][both, 0], answers[1.0][both, 0])
        wider = answers[1.0][:, 1] - answers[0.0][:, 1]
        assert np.all(wider[both] >= -1e-9)
        widened_start.append(np.nanmedian(wider[:24]))
        widened_late.append(np.nanmedian(wider[40:]))
    assert beyond_2[1.0] <= 1 < 3 <= beyond_2[0.0], beyond_2
    assert min(widened_start) > 0.2 and max(widened_late) < 0.1, (widened_start, widened_late)


def test_one_gauss_newton_step_tracks_the_window_solved_as_a_moving_machines():
    """``theta_shift_under``: the shift of each theta under another motion prior, one
    Gauss-Newton step from the optimum, against the window solved again under that
    prior (3 px, 20 frames of a first cycle: both shift the window's thetas by 1-2 deg,
    measured within 0.5 deg of each other); no shift under the same prior."""
    from vibrack.geometry.window_prior import solve_window, theta_shift_under

    spec = SequenceSpec(noise_px=3.0, outlier_rate=0.02)
    for seed in (73_001, 73_003):
        _, seq = generic_sequence(np.random.default_rng(seed), 20, spec, sequence="c")
        est = SequenceEstimator()
        for fr in seq:
            with contextlib.suppress(GeometryDegenerate):
                est.step(fr.obs)
        state, cfg = est.state, est.config
        data = est._data(state)
        here = solve_window(state, data, est.noise_px, cfg, iterations=0)
        moving = replace(cfg, mount_rate_m_s=cfg.move_mount_rate_m_s)
        one_step = np.rad2deg(theta_shift_under(here, state.frames, cfg, moving))
        solved = np.rad2deg(solve_window(state, data, est.noise_px, moving).x[:, 0] - here.x[:, 0])
        assert np.max(np.abs(solved)) > 0.9
        assert np.max(np.abs(one_step - solved)) < 0.6, (one_step, solved)
        assert np.abs(theta_shift_under(here, state.frames, cfg, cfg)).max() < 1e-9


def test_the_window_grows_while_the_rack_holds_and_shrinks_when_it_turns():
    """``hold_window_frames``: while the newest frame repeats the view of the one before
    it the window keeps its oldest frames (the turn before the hold), up to the limit;
    once the rack turns it is marginalised down to ``window_frames``.  Off by default."""
    import contextlib

    from vibrack.errors import GeometryDegenerate
    from vibrack.geometry.estimator import SequenceEstimator
    from vibrack.geometry.sequences import SequenceSpec, generic_sequence

    _, seq = generic_sequence(np.random.default_rng(73_300), 120, SequenceSpec(noise_px=1.0))
    lengths = {}
    for limit in (24, 48):
        est = SequenceEstimator(config=SolverConfig(hold_window_frames=limit))
        lengths[limit] = []
        for fr in seq:
            with contextlib.suppress(GeometryDegenerate):
                est.step(fr.obs)
            lengths[limit].append(len(est.state.frames) if est.state is not None else 0)
    assert max(lengths[24]) == 24
    grown = np.array(lengths[48])
    assert grown.max() == 48 and np.any(grown[np.argmax(grown) :] == 24), grown.tolist()
