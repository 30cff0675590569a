"""The fused cab-camera solver: accuracy, causality, VPs at infinity."""

import numpy as np
import pytest

from vibrack.angles import rack_angle_error_deg
from vibrack.geometry import AngleEstimator
from vibrack.geometry.evaluation import score_method
from vibrack.geometry.paper_method import solve_paper
from vibrack.geometry.synthetic import CabRig, cab_sequence


def test_accuracy_regression_cab_sequences_at_2px():
    """Four cameras at 2 px: measured 1.36 deg mean; refused, as too uncertain, each
    camera's first two to four frames and one frame of a turn (11 of 600)."""
    rng = np.random.default_rng(31)
    seqs = [cab_sequence(rng, 150, 2.0, sequence=f"cab{i}") for i in range(4)]
    score = score_method(seqs, "robust", keep_results=True)
    s = score.summary()
    assert s["failure_rate"] <= 0.025 and s["mean_deg"] < 2.0, s
    refused = [i % 150 for i, r in enumerate(score.results) if not r.ok]
    assert all(r.reason == "uncertain_angle" for r in score.results if not r.ok)
    assert sum(i >= 4 for i in refused) <= 2, refused
    paper = score_method(seqs, "paper").summary()
    assert paper["mean_deg"] > 3 * s["mean_deg"]


def test_the_fused_camera_converges_to_the_true_focal_length():
    rng = np.random.default_rng(32)
    frames = cab_sequence(rng, 200, 1.0, sequence="c")
    est = AngleEstimator()
    results = [est.solve(fr.obs) for fr in frames]
    assert results[-1].fused_frames == sum(r.ok or r.reason == "uncertain_angle" for r in results)
    assert results[-1].focal_px == pytest.approx(frames[0].camera.focal_px, rel=0.03)


def test_answers_are_causal():
    rng = np.random.default_rng(33)
    frames = cab_sequence(rng, 60, 2.0, sequence="c")
    est_a, est_b = AngleEstimator(), AngleEstimator()
    a = [est_a.solve(fr.obs).angle_deg for fr in frames[:30]]
    b = [est_b.solve(fr.obs).angle_deg for fr in frames][:30]
    np.testing.assert_array_equal(a, b)  # frame k's answer does not depend on later frames


def test_vp_at_infinity_does_not_stop_the_fused_solver():
    rng = np.random.default_rng(34)
    rig = CabRig.random(rng)
    # theta = 0 frames: the rows are almost parallel to the image plane
    frames = cab_sequence(rng, 120, 1.0, rig=rig, sequence="c")
    est = AngleEstimator()
    checked = 0
    for i, fr in enumerate(frames):
        res = est.solve(fr.obs)
        assert res.ok or (i < 2 and res.reason == "uncertain_angle"), res.message
        if res.ok and solve_paper(fr.obs).reason == "vp_at_infinity":
            checked += 1
            assert abs(rack_angle_error_deg(res.angle_deg, fr.angle_deg)) < 5.0
    assert checked > 0, "the seeded sequence should contain frames with a VP at infinity"


def test_sequences_are_kept_apart():
    rng = np.random.default_rng(35)
    s1 = cab_sequence(rng, 20, 1.0, sequence="one")
    s2 = cab_sequence(rng, 20, 1.0, sequence="two")
    est = AngleEstimator()
    interleaved = [est.solve(fr.obs) for pair in zip(s1, s2, strict=True) for fr in pair]
    alone = []
    for s in (s1, s2):
        own = AngleEstimator()
        alone.append([own.solve(fr.obs) for fr in s][-1])
    assert [r.fused_frames for r in interleaved[-2:]] == [r.fused_frames for r in alone]
    assert [r.angle_deg for r in interleaved[-2:]] == [r.angle_deg for r in alone]
    assert interleaved[-1].focal_px != interleaved[-2].focal_px
