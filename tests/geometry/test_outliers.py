"""Keypoints no rigid rack explains are left out once the camera is known: a frame with
two or three misdetected points is answered from the rest (and says which it left out),
is fused into the camera without them, and clean frames lose no points."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from vibrack.angles import rack_angle_error_deg
from vibrack.geometry import AngleEstimator, views
from vibrack.geometry.outliers import MAX_OUTLIERS, fit_level_without_outliers
from vibrack.geometry.synthetic import cab_sequence
from vibrack.keypoints import RackObservation


@pytest.fixture
def every_frame_fused(monkeypatch):
    """These tests count fused frames: a synthetic hold's frames are fused each time
    (``views.SAME_VIEW_MAX_FUSED`` lifted), so a frame's count says what it did."""
    monkeypatch.setattr(views, "SAME_VIEW_MAX_FUSED", 10**9)


def moved(obs, points, shift_px):
    """The detector's end-on failure: some junctions put on the neighbouring rod."""
    xy = obs.xy.copy()
    xy[list(points)] += shift_px
    return replace(obs, xy=xy)


def settled(seed, frames=40, noise_px=1.0):
    rng = np.random.default_rng(seed)
    seq = cab_sequence(rng, frames, noise_px, sequence="c")
    est = AngleEstimator()
    for fr in seq[:30]:
        assert est.solve(fr.obs).ok
    return est, seq


def test_misdetected_points_are_left_out_and_named(every_frame_fused):
    est, seq = settled(51)
    fr = seq[30]
    clean = est.solve(fr.obs)
    fused = clean.fused_frames
    bad = est.solve(moved(seq[31].obs, (2, 6, 8), np.array([45.0, 10.0])))
    assert bad.ok, bad.message
    assert sorted(bad.outlier_keypoints) == [3, 7, 9]  # paper numbers
    assert abs(rack_angle_error_deg(bad.angle_deg, seq[31].angle_deg)) < 1.5
    assert bad.to_record()["outlier_keypoints"] == bad.outlier_keypoints
    assert bad.fused_frames == fused + 1  # fused, without its three bad points
    after = est.solve(seq[32].obs)
    assert "outlier_keypoints" not in after.to_record()
    # the camera it left is the one the clean frame would have left
    ref, _ = settled(51)
    for fr in seq[30:32]:
        ref.solve(fr.obs)
    assert abs(rack_angle_error_deg(after.angle_deg, ref.solve(seq[32].obs).angle_deg)) < 0.2


def test_too_many_bad_points_are_refused_not_trimmed():
    est, seq = settled(52)
    rng = np.random.default_rng(0)
    obs = seq[31].obs
    xy = obs.xy.copy()
    xy[2:] = xy[2:].mean(axis=0) + rng.uniform(-25, 25, (8, 2))  # no rack at all
    r = est.solve(replace(obs, xy=xy))
    assert not r.ok and r.reason == "inconsistent_keypoints"


def test_clean_frames_lose_no_points():
    rng = np.random.default_rng(53)
    est = AngleEstimator()
    trimmed = 0
    for fr in cab_sequence(rng, 80, 1.5, sequence="c"):
        r = est.solve(fr.obs)
        trimmed += bool(r.outlier_keypoints)
    assert trimmed == 0


def test_the_search_starts_away_from_a_wrong_first_fit():
    """The caller's fit sits 50 degrees off (as a warm start from a previous frame can):
    the hypotheses refitted from it still find the rack and its bad points."""
    from vibrack.geometry.rack_pose import RackProjector, fit_level
    from vibrack.rack import rot_z

    est, seq = settled(54)
    solver = next(iter(est._sequences.values()))
    obs = moved(seq[31].obs, (3, 7), np.array([-40.0, 25.0]))
    cam, Rb, d = solver.camera, solver.mount_rotation, solver.arm_plane_offset_m
    proj = RackProjector(solver.dims, obs.xy, obs.confidence, cam.principal_point)
    truth = seq[31].angle_deg
    good = fit_level(proj, Rb, seq[31].t, cam.focal_px, truth, d)
    wrong = truth + 50.0
    first = replace(good, R=Rb @ rot_z(np.deg2rad(wrong)), rack_angle_deg=wrong)
    fit, dropped = fit_level_without_outliers(obs, solver.dims, cam, Rb, d, first)
    assert sorted(dropped) == [3, 7] and len(dropped) <= MAX_OUTLIERS
    assert abs(rack_angle_error_deg(fit.rack_angle_deg, truth)) < 1.5


def test_a_rigid_rack_this_camera_cannot_see_is_refused():
    """A misdetection can look like a rack yet not one this camera sees: the frame's
    points mirrored left-right (relabelled with FLIP_IDX, so a rigid rack for a mirrored
    camera).  The free single-frame fit explains them; the settled camera does not, and
    the frame is refused instead of answered tens of degrees off."""
    from vibrack.rack import FLIP_IDX

    est, seq = settled(55)
    obs = seq[31].obs
    W = obs.image_size[0]
    xy = obs.xy[list(FLIP_IDX)].copy()
    xy[:, 0] = W - 1 - xy[:, 0]
    r = est.solve(replace(obs, xy=xy, confidence=obs.confidence[list(FLIP_IDX)]))
    assert not r.ok and r.reason == "inconsistent_keypoints" and "this camera" in r.message
    after = est.solve(seq[32].obs)
    assert abs(rack_angle_error_deg(after.angle_deg, seq[32].angle_deg)) < 1.5


def test_a_hidden_face_guessed_a_few_pixels_off_is_left_out():
    """Seed 2718 at 29 s: the four junctions of one side face hidden and guessed 4-14 px
    off.  The fit without that face explains the other six to a pixel or two, and the
    score over every point (capped at SCORE_CAP_PX) prefers it to a fit that spreads the
    error over all ten (with a cap of 12 px no frame here lost its points)."""
    left_out, errors = 0, []
    for k in range(6):
        est, seq = settled(60 + k)
        fr = seq[31]
        shift = 1.5 * np.array([[11.0, -8.0], [6.0, -5.5], [3.0, 3.0], [8.0, 4.5]])
        bad = replace(fr.obs, xy=fr.obs.xy.copy())
        bad.xy[[3, 4, 7, 8]] += shift
        r = est.solve(bad)
        assert r.ok, r.message
        if r.outlier_keypoints:
            assert set(r.outlier_keypoints) <= {4, 5, 8, 9}  # paper numbers of that face
            left_out += 1
        errors.append(abs(rack_angle_error_deg(r.angle_deg, fr.angle_deg)))
    assert left_out >= 3, left_out
    assert max(errors) < 3.0, errors


def test_a_face_far_off_at_its_hypothesis_is_dropped_together():
    """Recorded detections (shipped pose model and both refiner stages) of seed 2718,
    run 0, up to 29 s: in the last frame one side face is hidden and its four junctions
    guessed 4-13 px off, the other six ~0.3-2.5 px.  The fit without that face is 0.5
    deg off; dropped one at a time from it, each refit took the rest of the face back
    in and the frame was answered 3.3 deg off.  Dropped together (all were far off at
    the fit without them) the six good points decide."""
    from vibrack.pipeline import keypoint_weights
    from vibrack.sim.model import installed_camera_placement
    from vibrack.sim.scenario import load_scenario

    rec = np.load(Path(__file__).parent / "data" / "seed2718_run0_to29s.npz")
    placement = installed_camera_placement(load_scenario(None, seed=int(rec["seed"])))
    est = AngleEstimator(placement=placement)
    W, H = (int(v) for v in rec["size"])
    for i, (kp, t) in enumerate(zip(rec["kp"], rec["t"], strict=True)):
        if np.isnan(kp).all():
            continue  # no rack detected in that frame
        obs = RackObservation(kp[:, :2], keypoint_weights(kp), (W, H), id=i, sequence="r", t=t)
        r = est.solve(obs)
    assert r.ok, r.message
    assert set(r.outlier_keypoints) >= {4, 5, 9}  # paper numbers of that face
    assert abs(rack_angle_error_deg(r.angle_deg, float(rec["truth"][-1]))) < 1.0


def test_a_clean_fit_after_a_wrong_answer_is_answered_when_no_second_look_does():
    """Recorded detections of seed 6868, run 1, to 39 s (benchmarks/cached_detections.py):
    at 38.5 s eight of ten junctions are hidden and the frame is answered 8 deg off; at
    39 s, with two hidden points left out, the rest fit as usual, 0.3 deg off, but that
    is a jump from the wrong answer.  The bare solver refuses it (marked
    ``clean_after_outliers``); the pipeline, whose mirrored second look is refused too,
    answers it from the first look."""
    from vibrack.pipeline import keypoint_weights, solve_with_second_look
    from vibrack.pipeline.sources import Frame
    from vibrack.sim.model import installed_camera_placement
    from vibrack.sim.scenario import load_scenario

    rec = np.load(Path(__file__).parent / "data" / "seed6868_run1_to39s.npz")
    placement = installed_camera_placement(load_scenario(None, seed=int(rec["seed"])))
    W, H = (int(v) for v in rec["size"])
    bare, piped = AngleEstimator(placement=placement), AngleEstimator(placement=placement)

    class Mirrored:
        def __init__(self, kp):
            self.kp = kp

        def second_look(self, _frame):
            return None if np.isnan(self.kp).all() else (self.kp, None, 1, "mirrored")

    for i, (kp, t) in enumerate(zip(rec["kp"], rec["t"], strict=True)):
        if np.isnan(kp).all():
            continue
        obs = RackObservation(kp[:, :2], keypoint_weights(kp), (W, H), id=i, sequence="r", t=t)
        r_bare = bare.solve(obs)
        frame = Frame(i, float(t), np.zeros((H, W, 1), np.uint8))
        r_piped, _ = solve_with_second_look(piped, kp, frame, Mirrored(rec["kp_mirror"][i]), "r")
    assert r_bare.reason == "implausible_jump" and r_bare.extra["clean_after_outliers"]
    assert r_piped.ok and "jump_answered" in r_piped.extra
    assert abs(rack_angle_error_deg(r_piped.angle_deg, float(rec["truth"][-1]))) < 1.0
