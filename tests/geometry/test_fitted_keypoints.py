"""The fitted rack reprojected (``AngleResult.fitted_keypoints_px``), the pseudo-labels' source."""

import numpy as np

from vibrack.calibration import CameraCalibration, Lens
from vibrack.geometry import AngleEstimator
from vibrack.geometry.synthetic import random_view


def test_fitted_keypoints_are_the_fit_s_reprojection():
    """Their misfit to the keypoints is the fit's own reprojection RMS, and small."""
    rng = np.random.default_rng(5)
    for _ in range(5):
        fr = random_view(rng, 0.0)
        res = AngleEstimator().solve(fr.obs)
        assert res.ok and res.fitted_keypoints_px.shape == (10, 2)
        seen = np.all(np.isfinite(fr.obs.xy), axis=1)
        d = np.linalg.norm(res.fitted_keypoints_px[seen] - fr.obs.xy[seen], axis=1)
        assert abs(np.sqrt(np.mean(d**2)) - res.rms_px) < 1e-3 and d.max() < 0.5


def test_distort_px_undoes_undistort_px():
    K = np.array([[500.0, 0, 319.5], [0, 500.0, 239.5], [0, 0, 1]])
    cal = CameraCalibration(640, 480, K, Lens(k1=-0.25, k2=0.02))
    xy = np.random.default_rng(6).uniform([20, 20], [620, 460], (50, 2))
    np.testing.assert_allclose(cal.distort_px(cal.undistort_px(xy)), xy, atol=1e-3)
    assert np.all(np.isnan(cal.distort_px(np.full((1, 2), np.nan))))
