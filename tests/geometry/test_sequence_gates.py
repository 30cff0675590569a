"""The fused solver's guards: keypoints no rigid rack explains are refused (not fused,
not answered with a wrong angle), a refused first frame leaves no state, and the
start-up frames (f still unknown) are re-solved frame by frame."""

from dataclasses import replace

import numpy as np
import pytest

from vibrack.angles import rack_angle_error_deg
from vibrack.geometry import AngleEstimator, views
from vibrack.geometry.frame_gates import (
    JUMP_MEMORY_S,
    JUMP_WINDOW_S,
    MAX_DOUBTFUL_JUMP_DEG,
    MAX_TURN_RATE_DEG_S,
)
from vibrack.geometry.synthetic import CabRig, cab_sequence


@pytest.fixture
def every_frame_fused(monkeypatch):
    """These tests count fused frames: a synthetic hold's frames are fused each time
    (``views.SAME_VIEW_MAX_FUSED`` lifted), so a frame's count says what it did."""
    monkeypatch.setattr(views, "SAME_VIEW_MAX_FUSED", 10**9)


def squashed(obs, rng):
    """The detector's failure on a rack hidden behind the machine: all points guessed
    into a small visible corner, in no rigid arrangement."""
    xy = obs.xy.copy()
    centre = xy[2:].mean(axis=0)
    xy = centre + rng.uniform(-20, 20, xy.shape)
    return replace(obs, xy=xy)


def test_keypoints_no_rack_explains_are_refused_and_not_fused(every_frame_fused):
    rng = np.random.default_rng(41)
    frames = cab_sequence(rng, 40, 1.0, sequence="c")
    est = AngleEstimator()
    for fr in frames[:30]:
        assert est.solve(fr.obs).ok
    fused = est.solve(frames[30].obs).fused_frames
    bad = est.solve(squashed(frames[31].obs, rng))
    assert not bad.ok and bad.reason == "inconsistent_keypoints"
    assert "no rigid rack" in bad.message
    after = est.solve(frames[32].obs)
    assert after.ok and after.fused_frames == fused + 1  # the refused frame was not fused
    assert abs(rack_angle_error_deg(after.angle_deg, frames[32].angle_deg)) < 2.0


def test_a_refused_first_frame_leaves_no_state():
    rng = np.random.default_rng(42)
    frames = cab_sequence(rng, 30, 1.0, sequence="c")
    est = AngleEstimator()
    first = est.solve(squashed(frames[0].obs, rng))
    assert first.reason == "inconsistent_keypoints"
    errs = [
        abs(rack_angle_error_deg(est.solve(fr.obs).angle_deg, fr.angle_deg)) for fr in frames[1:]
    ]
    assert np.mean(errs[-10:]) < 1.0


def test_ordinary_noisy_frames_are_not_refused():
    """The gate must not cost answers on ordinary frames: 2 px noise, 4 sequences."""
    rng = np.random.default_rng(43)
    refused = 0
    for i in range(4):
        est = AngleEstimator()
        for fr in cab_sequence(rng, 80, 2.0, sequence=f"c{i}"):
            refused += est.solve(fr.obs).reason == "inconsistent_keypoints"
    assert refused == 0


def test_start_up_frames_at_the_ill_conditioned_home_pose():
    """Sequences that start at theta = 0 (rows across the view, f and theta coupled):
    the first 8 frames, re-solved as each arrives, average under 3 deg at 2 px (measured
    2.2; the doubling schedule alone gave 3.7, one frame alone is off by up to ~15)."""
    rng = np.random.default_rng(44)
    errs = []
    for i in range(6):
        rig = CabRig.random(rng)
        est = AngleEstimator()
        for fr in cab_sequence(rng, 8, 2.0, rig=rig, sequence=f"s{i}"):
            r = est.solve(fr.obs)
            if r.ok:
                errs.append(abs(rack_angle_error_deg(r.angle_deg, fr.angle_deg)))
    assert len(errs) >= 40
    assert np.mean(errs) < 3.0, np.round(errs, 1)


def test_the_angle_uncertainty_includes_the_camera_and_falls_as_frames_fuse():
    """A camera's first frame barely fixes the mount's heading: its reported 1-sigma
    must say so (several degrees at 1 px), fall as frames are fused, and be of the size
    of the actual errors later on."""
    first, later, z = [], [], []
    for seed in range(8):
        rng = np.random.default_rng(300 + seed)
        est = AngleEstimator()
        for k, fr in enumerate(cab_sequence(rng, 30, 1.0, sequence="c")):
            r = est.solve(fr.obs)
            if k == 0:
                first.append(r.angle_std_deg)
            elif k >= 20:
                later.append(r.angle_std_deg)
                z.append(abs(rack_angle_error_deg(r.angle_deg, fr.angle_deg)) / r.angle_std_deg)
    assert np.median(first) > 3.0 and np.median(first) > 4 * np.median(later)
    assert 0.2 < np.median(z) < 2.0  # the errors are of the size the sigma says


def settled_with_a_far_frame(seed, min_jump_deg, max_jump_deg=90.0):
    """An estimator settled on 30 frames of a cab sequence, its last frame, a frame of
    the same sequence whose theta is min-max deg from it, and that frame with 6 px of
    noise (a poor fit: RMS above CHECK_RMS_PX, so the jump gate looks at it)."""
    rng = np.random.default_rng(seed)
    frames = cab_sequence(rng, 160, 1.0, sequence="c")
    est = AngleEstimator()
    for fr in frames[:30]:
        assert est.solve(fr.obs).ok
    last = frames[29]
    far = next(
        f
        for f in frames[30:] + frames[:29]
        if min_jump_deg < abs(rack_angle_error_deg(f.angle_deg, last.angle_deg)) < max_jump_deg
    )
    noisy = replace(far.obs, xy=far.obs.xy + rng.normal(0, 6.0, far.obs.xy.shape))
    return est, last, far, noisy


def test_a_doubtful_frame_that_jumps_is_refused_and_not_fused(every_frame_fused):
    """A poor fit (RMS > 4 px) whose theta is > 8 deg from the answer half a second
    earlier is refused as ``implausible_jump`` (the rotator cannot turn that fast);
    the same frame more than JUMP_MEMORY_S after the last answer is answered."""
    est, last, far, noisy = settled_with_a_far_frame(44, 15)
    fused = est.solve(last.obs).fused_frames
    bad = est.solve(replace(noisy, t=last.obs.t + 0.5))
    assert not bad.ok and bad.reason == "implausible_jump", (bad.reason, bad.rms_px)
    again = est.solve(last.obs)
    assert again.ok and again.fused_frames == fused + 1  # the refused frame was not fused
    late = est.solve(replace(noisy, t=last.obs.t + JUMP_MEMORY_S + 1.0))
    assert late.ok and abs(rack_angle_error_deg(late.angle_deg, far.angle_deg)) < 5.0


def test_after_a_gap_the_jump_allowance_grows_at_the_rotator_speed():
    """Seed 9753: a rack hidden for 2 s came back answered 54 deg off.  After a gap a
    doubtful frame may have moved MAX_DOUBTFUL_JUMP_DEG plus MAX_TURN_RATE_DEG_S per
    second beyond JUMP_WINDOW_S: 40 deg in 2 s is refused, 40 deg in 3 s is not."""
    est, last, far, noisy = settled_with_a_far_frame(45, 38, 45)
    jump = abs(rack_angle_error_deg(far.angle_deg, last.angle_deg))
    assert jump > MAX_DOUBTFUL_JUMP_DEG + MAX_TURN_RATE_DEG_S * (2.0 - JUMP_WINDOW_S)
    assert jump < MAX_DOUBTFUL_JUMP_DEG + MAX_TURN_RATE_DEG_S * (3.0 - JUMP_WINDOW_S)
    est.solve(last.obs)
    early = est.solve(replace(noisy, t=last.obs.t + 2.0))
    assert not early.ok and early.reason == "implausible_jump", (early.reason, early.rms_px)
    est.solve(last.obs)
    later = est.solve(replace(noisy, t=last.obs.t + 3.0))
    assert later.ok, later.message


def test_a_doubtful_frame_the_camera_explains_skips_the_free_fit(monkeypatch):
    """A noisy frame (doubtful, nothing to leave out) whose fit at the known camera is
    within MAX_FREE_RMS_FRACTION_KNOWN_CAMERA of its extent is answered without the free
    single-frame fit (the free fit, with its own camera, would fit at least as well);
    a frame no rack explains still gets it, and is refused."""
    from vibrack.geometry import frame_gates

    rng = np.random.default_rng(45)
    frames = cab_sequence(rng, 24, 0.3, sequence="c")
    est = AngleEstimator()
    for fr in frames[:20]:
        assert est.solve(fr.obs).ok
    calls = []
    free_fit = frame_gates.solve_single_frame
    monkeypatch.setattr(
        frame_gates, "solve_single_frame", lambda *a, **k: calls.append(1) or free_fit(*a, **k)
    )
    obs = frames[20].obs
    # within 4.3 px of the true points: below the outlier step's 6 px, nothing is left out
    noisy = replace(obs, xy=obs.xy + rng.uniform(-3.0, 3.0, obs.xy.shape))
    r = est.solve(noisy)
    assert r.ok and r.rms_px > 2.0 and not r.outlier_keypoints  # doubtful, nothing dropped
    assert calls == []
    bad = est.solve(squashed(frames[21].obs, rng))
    assert bad.reason == "inconsistent_keypoints" and calls
