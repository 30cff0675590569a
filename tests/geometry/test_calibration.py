"""Calibration from parallel-segment groups: synthetic exactness and York Urban."""

import json

import numpy as np
import pytest

from vibrack.errors import GeometryDegenerate, InputFormatError
from vibrack.geometry import SegmentGroups, calibrate
from vibrack.geometry.calibration import direction_errors_deg
from vibrack.geometry.camera import Intrinsics, project


def synthetic_groups(rng, cam, R, n=8, noise_px=0.0, W=640, H=480):
    """Segments of a box-like scene whose edges follow the three columns of R."""
    segs, groups = [], []
    for g in range(3):
        for _ in range(n):
            while True:
                P = rng.uniform([-3, -2, 6], [3, 2, 14])
                Q = P + rng.uniform(0.8, 2.0) * R[:, g]
                if Q[2] <= 0.5:
                    continue
                p, q = project(np.vstack([P, Q]), cam.K)
                if np.all((p >= 0) & (p < [W, H])) and np.all((q >= 0) & (q < [W, H])):
                    break
            segs.append(np.concatenate([p, q]) + rng.normal(0, noise_px, 4))
            groups.append(g)
    return SegmentGroups(W, H, np.array(segs), np.array(groups))


def rotation(rng):
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


@pytest.mark.parametrize("seed", range(4))
def test_noise_free_segments_give_the_camera(seed):
    rng = np.random.default_rng(seed)
    cam = Intrinsics(600.0 + 60 * seed, 319.5, 239.5)
    R = rotation(rng)
    c = calibrate(synthetic_groups(rng, cam, R))
    assert c.focal_px == pytest.approx(cam.focal_px, rel=1e-3)
    assert np.max(direction_errors_deg(c.directions, R.T)) < 0.05


def test_york_urban_regression(york_urban_dir):
    """Real photographs (Denis, Elder & Estrada 2008): median f error <= 3 %, median
    direction error <= 1 deg; the frozen figures below catch regressions."""
    f_err, d_err = [], []
    for path in sorted(york_urban_dir.glob("*.json")):
        rec = json.loads(path.read_text())
        c = calibrate(SegmentGroups.from_record(rec))
        f_err.append(abs(c.focal_px / rec["focal_px"] - 1))
        truth = np.array(rec["vp_directions_orthogonal"])
        d_err.extend(direction_errors_deg(c.directions, truth)[list(c.groups_used)])
    assert len(f_err) == 51
    assert np.median(f_err) <= 0.021  # measured 1.97 %
    assert np.median(d_err) <= 0.70  # measured 0.67 deg


@pytest.mark.parametrize(
    "record, message",
    [
        ([], "one JSON object"),
        ({"width": 640, "height": 480, "segments": []}, "segment_vp"),
        (
            {"width": 640, "height": 480, "segments": [[0, 0, 1, 1]], "segment_vp": [0, 1]},
            "1 segments but 2",
        ),
        (
            {"width": 640, "height": 480, "segments": [[0, 0, 1, "x"]], "segment_vp": [0]},
            "segments must be",
        ),
        ({"width": 640, "height": 480, "segments": [[0, 0, 1, 1]], "segment_vp": [3]}, "0, 1 or 2"),
    ],
)
def test_bad_records_name_their_fault(record, message):
    with pytest.raises(InputFormatError, match=message):
        SegmentGroups.from_record(record)


def test_too_few_groups_is_degenerate():
    g = SegmentGroups(640, 480, np.array([[0, 0, 10, 10], [5, 0, 15, 10.0]]), np.array([0, 0]))
    with pytest.raises(GeometryDegenerate) as err:
        calibrate(g)
    assert err.value.reason == "missing_segments"
