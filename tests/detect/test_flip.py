"""The left-right flip decision: a mirrored rack, relabelled by flip_idx, is a rack at -theta."""

import numpy as np

from vibrack.angles import rack_angle_error_deg
from vibrack.geometry import AngleEstimator
from vibrack.geometry.synthetic import random_view
from vibrack.keypoints import RackObservation
from vibrack.rack import FLIP_IDX


def test_mirrored_labels_through_flip_idx_give_minus_theta():
    rng = np.random.default_rng(3)
    for _ in range(20):
        fr = random_view(rng, 0.0)
        W, H = fr.obs.image_size
        xy = fr.obs.xy.copy()
        xy[:, 0] = (W - 1) - xy[:, 0]  # mirror the image
        flipped = RackObservation(xy[list(FLIP_IDX)], fr.obs.confidence[list(FLIP_IDX)], (W, H))
        res = AngleEstimator().solve(flipped)
        assert res.ok
        assert abs(rack_angle_error_deg(res.angle_deg, -fr.angle_deg)) < 0.5
