"""Episodes: determinism, the cycle's phases, labels against geometry, occlusion."""

import mujoco
import numpy as np

from vibrack.angles import rack_angle_error_deg, signed_angle_about_deg
from vibrack.sim.controller import PHASES
from vibrack.sim.episode import Episode
from vibrack.sim.labels import keypoints_world, label_rack, rod_tips_world
from vibrack.sim.scenario import Scenario


def test_same_seed_same_output(small_scenario):
    a = list(Episode(small_scenario).frames(4))
    b = list(Episode(small_scenario).frames(4))
    for fa, fb in zip(a, b, strict=True):
        np.testing.assert_array_equal(fa.image, fb.image)
        np.testing.assert_array_equal(fa.labels.keypoints_2d, fb.labels.keypoints_2d)
        assert fa.sensors == fb.sensors and fa.angle_deg == fb.angle_deg
    c = list(Episode(small_scenario.model_copy(update={"seed": 6})).frames(1))
    assert not np.array_equal(a[0].image, c[0].image)


def test_labels_agree_with_the_camera_and_the_angle(small_scenario):
    for fr in Episode(small_scenario).frames(6):
        K = fr.camera.intrinsics.K
        X = fr.labels.keypoints_3d_cam
        uv = (X @ K.T)[:, :2] / X[:, 2:3]
        v = fr.labels.keypoints_2d[:, 2]
        np.testing.assert_allclose(fr.labels.keypoints_2d[v > 0, :2], uv[v > 0], atol=1e-6)
        # theta from the 3-D keypoints alone: mount axis 1->2, rows 3->4, up 7->3
        theta = signed_angle_about_deg(X[1] - X[0], X[3] - X[2], X[2] - X[6])
        assert abs(rack_angle_error_deg(theta, fr.angle_deg)) < 1e-6


def test_a_full_cycle_passes_through_all_phases_in_order():
    sc = Scenario(seed=4, vibration={"dwell_s": (3.0, 3.0)})
    ep = Episode(sc, render=False)
    phases = []
    for fr in ep.frames(90):
        if not phases or phases[-1] != fr.phase:
            phases.append(fr.phase)
    first = phases[: len(PHASES)]
    assert first == list(PHASES), phases
    assert phases[len(PHASES)] == "move"  # and on to the next point
    # the rods reached into the previous lift while vibrating
    depths = [
        fr.rods_world[:, 2].max()
        for fr in Episode(sc, render=False).frames(90)
        if fr.phase == "vibrate"
    ]
    assert max(depths) < -0.5 * sc.vibration.depth_into_previous_m


def test_pid_tracks_the_reference_closely():
    ep = Episode(Scenario(seed=7), render=False)
    errs = []
    for _ in ep.frames(40):
        _, q_ref = ep.trajectory.at(ep.data.time)
        errs.append(np.abs(ep.pid.joints(ep.data) - q_ref))
    assert np.rad2deg(np.max(errs)) < 0.5  # degrees, through moves and insertions


def test_visibility_on_a_staged_occlusion():
    sc = Scenario(
        seed=8,
        camera={"width": 320, "height": 320},
        distractors={"people": 1, "machines": 0, "buckets": 0},
    )
    ep = Episode(sc)
    m, d = ep.model, ep.data
    fr = next(ep.frames(1))
    target = 2  # keypoint 3, a top corner
    assert fr.labels.keypoints_2d[target, 2] == 2
    # put the person on the line of sight, 70 % of the way to the keypoint
    kp = keypoints_world(m, d)
    p = fr.camera.centre + 0.7 * (kp[target] - fr.camera.centre)
    d.mocap_pos[ep.d_mocap[0]] = p - np.array([0.0, 0.0, 0.8])  # capsule centre 0.8 m up
    mujoco.mj_forward(m, d)
    ep.renderer.enable_depth_rendering()
    ep.renderer.update_scene(d, "cab")
    depth = ep.renderer.render()
    ep.renderer.disable_depth_rendering()
    tips = rod_tips_world(m, d, 6)
    lab = label_rack(fr.camera, kp, tips, depth)
    assert lab.keypoints_2d[target, 2] == 1
    # a point pushed out of the image is 0
    far = kp.copy()
    far[target] += fr.camera.R_wc[:, 0] * 50.0
    assert label_rack(fr.camera, far, tips, depth).keypoints_2d[target, 2] == 0


def test_insertion_angles_stay_in_a_given_range():
    """random_angle_range_deg (end-on training data) bounds every drawn insertion angle."""
    import pytest

    from vibrack.sim.controller import plan_block

    sc = Scenario(vibration={"random_angle_range_deg": (60.0, 85.0)})
    angles = [p.rack_angle_deg for p in plan_block(sc, np.random.default_rng(0))]
    assert len(angles) >= 6 and min(angles) >= 60.0 and max(angles) <= 85.0
    default = [p.rack_angle_deg for p in plan_block(Scenario(), np.random.default_rng(0))]
    assert min(default) < 0 < max(default)  # the whole rotator range otherwise
    with pytest.raises(ValueError, match="random_angle_range_deg"):
        Scenario(vibration={"random_angle_range_deg": (85.0, 60.0)})
    narrow = Scenario(
        machine={"rotator_range_deg": (-45.0, 45.0)},
        vibration={"random_angle_range_deg": (60.0, 85.0)},
    )
    with pytest.raises(ValueError, match="leaves no angle"):
        plan_block(narrow, np.random.default_rng(0))
