"""The generic cab-sequence generator: seeded, its corruption as specified and marked,
its lens OpenCV's."""

from dataclasses import replace

import cv2
import numpy as np

from vibrack.calibration import Lens
from vibrack.geometry.sequences import SequenceSpec, generic_sequence


def test_a_seed_gives_the_same_sequence_and_the_spec_is_obeyed():
    spec = SequenceSpec(noise_px=0.0, outlier_rate=0.05, occlusion_rate=0.0, side="right")
    rig_a, a = generic_sequence(np.random.default_rng(4), 80, spec)
    rig_b, b = generic_sequence(np.random.default_rng(4), 80, spec)
    assert all(np.array_equal(x.obs.xy, y.obs.xy) for x, y in zip(a, b, strict=True))
    assert rig_a.position[1] < 0  # right of the arm (y left)
    marked = np.array([f.obs.extra["outliers"] for f in a])
    off = np.array([np.linalg.norm(f.obs.xy - f.xy_true, axis=1) for f in a])
    seen = np.array([f.obs.confidence > 0 for f in a])
    assert 0.02 < marked.mean() < 0.09  # about the 5 % asked for
    assert np.all(off[marked] >= 20 - 1e-9) and np.all(off[~marked & seen] < 1e-9)


def test_the_lens_is_opencvs_and_occlusion_drops_points():
    lens = Lens(k1=-0.25, p1=0.001)
    spec = SequenceSpec(noise_px=0.0, occlusion_rate=1.0, lens=lens, fovy_deg=(45.0, 60.0))
    rig, frames = generic_sequence(np.random.default_rng(9), 20, spec)
    for f in frames:
        X = f.obs.xy  # noise-free: the labels
        Xc = np.asarray(f.R @ np.zeros(3) + f.t)  # the rack origin is in front
        assert Xc[2] > 0
        seen = f.obs.confidence > 0
        assert 8 <= seen.sum() <= 9  # one or two points occluded in every frame
        from vibrack.rack import DEFAULT_RACK

        P = DEFAULT_RACK.keypoints_rack(f.angle_deg) @ f.R.T + f.t
        ref, _ = cv2.projectPoints(P, np.zeros(3), np.zeros(3), rig.camera.K, lens.coefficients)
        assert np.abs(X[seen] - ref.reshape(-1, 2)[seen]).max() < 1e-6


def test_the_arms_readings_leave_the_keypoints_alone_and_may_come_late():
    """The readings come from a stream of their own (the keypoints are those of the
    same seed without them); a reading a whole frame late is the previous frame's
    pin; the mount moves in the sequence, so the two differ."""
    plain = generic_sequence(np.random.default_rng(3), 30, SequenceSpec())[1]
    exact = SequenceSpec(arm_sigma_m=1e-9)
    now = generic_sequence(np.random.default_rng(3), 30, exact)[1]
    late = generic_sequence(np.random.default_rng(3), 30, replace(exact, arm_lag_s=0.5))[1]
    assert all(np.array_equal(a.obs.xy, b.obs.xy) for a, b in zip(plain, now, strict=True))
    assert plain[0].obs.arm_m is None
    for k in range(1, 30):
        assert np.allclose(late[k].obs.arm_m, now[k - 1].obs.arm_m, atol=1e-6)
    steps = np.diff([fr.obs.arm_m for fr in now], axis=0)
    assert np.abs(steps).max() > 0.1
