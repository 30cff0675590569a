"""The simulator and the geometry share one definition: exact simulated keypoints
give the simulated angle back through the solvers."""

import numpy as np
import pytest

from vibrack.angles import rack_angle_error_deg
from vibrack.geometry import AngleEstimator
from vibrack.keypoints import RackObservation
from vibrack.sim.episode import Episode
from vibrack.sim.scenario import Scenario


def test_exact_sim_keypoints_give_the_exact_angle():
    sc = Scenario(seed=12, distractors={"people": 0, "machines": 0, "buckets": 0})
    ep = Episode(sc, render=False)  # no occlusion test: every in-image point counts
    paper, robust = AngleEstimator("paper"), AngleEstimator("robust")
    errs, checked = [], 0
    for fr in ep.frames(40):
        kp = fr.labels.keypoints_2d
        if not np.all(kp[:, 2] > 0):
            continue  # part of the rack out of the image
        obs = RackObservation(
            kp[:, :2], (kp[:, 2] > 0).astype(float), (fr.camera.width, fr.camera.height)
        )
        r = robust.solve(obs)
        assert r.ok, r.message
        errs.append(abs(rack_angle_error_deg(r.angle_deg, fr.angle_deg)))
        p = paper.solve(obs)
        if p.ok:
            checked += 1
            assert abs(rack_angle_error_deg(p.angle_deg, fr.angle_deg)) < 0.1
            assert (
                abs(p.focal_px - fr.camera.intrinsics.focal_px)
                < 0.01 * fr.camera.intrinsics.focal_px
            )
    assert len(errs) >= 30 and checked > 0
    assert np.mean(errs) < 0.1


def test_the_installed_placement_is_the_simulated_cameras_offset_from_the_arm():
    """``installed_camera_placement`` (what an integrator measures) against the truth of
    each episode: the mount line 1-2's offset d = m . midpoint in the camera frame,
    within 3 sigma of the camera's jitter; and exact without jitter."""
    from vibrack.sim.model import installed_camera_placement

    def true_offset_m(frame):
        p1, p2 = frame.labels.keypoints_3d_cam[:2]
        m = (p2 - p1) / np.linalg.norm(p2 - p1)
        return float(m @ (p1 + p2) / 2)

    sc = Scenario(seed=21, distractors={"people": 0, "machines": 0, "buckets": 0})
    placed = installed_camera_placement(sc)
    assert placed.left_of_arm_m == pytest.approx(0.75)  # cab 1.25 m left, camera 0.5 m right
    for episode in range(3):
        d = true_offset_m(next(Episode(sc, episode, render=False).frames(1)))
        assert abs(d - placed.left_of_arm_m) < 3 * sc.camera.jitter_position_m + 1e-3
    still = Scenario(
        seed=21,
        distractors={"people": 0, "machines": 0, "buckets": 0},
        randomization={"camera_jitter": False},
    )
    d = true_offset_m(next(Episode(still, 0, render=False).frames(1)))
    assert d == pytest.approx(installed_camera_placement(still).left_of_arm_m, abs=2e-3)
