import cv2
import numpy as np

from vibrack.datasets.crops import cut, from_crop, square_crop, to_crop


def test_crop_mapping_round_trips_and_matches_the_pixels():
    rng = np.random.default_rng(0)
    image = rng.integers(0, 255, (480, 640, 3), dtype=np.uint8)
    region = square_crop(np.array([200.0, 100.0, 330.0, 260.0]), 1.4, np.array([0.05, -0.03]))
    pts = rng.uniform([200, 100], [330, 260], (20, 2))
    np.testing.assert_allclose(from_crop(to_crop(pts, region, 320), region, 320), pts)
    # a bright dot lands where to_crop says it does
    img = np.zeros((480, 640, 3), np.uint8)
    cv2.circle(img, (260, 180), 3, (255, 255, 255), -1)
    crop = cut(img, region, 320)
    ys, xs = np.nonzero(crop[..., 0] > 128)
    expected = to_crop(np.array([[260.0, 180.0]]), region, 320)[0]
    assert np.hypot(xs.mean() - expected[0], ys.mean() - expected[1]) < 0.6
    assert cut(image, region, 320).shape == (320, 320, 3)
