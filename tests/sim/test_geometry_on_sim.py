"""The simulator and the geometry share one definition: exact simulated keypoints
give the simulated angle back through the solvers."""

import numpy as np

from vibrack.geometry import AngleEstimator
from vibrack.geometry.angles import rack_angle_error_deg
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
