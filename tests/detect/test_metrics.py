import numpy as np
import pytest

from vibrack.detect.metrics import ImageResult, oks, score_keypoints


def gt_rack(rng):
    kp = np.column_stack([rng.uniform(100, 300, (10, 2)), np.full(10, 2.0)])
    return kp, 200.0 * 150.0


def test_oks_is_one_for_a_perfect_prediction_and_falls_with_distance():
    rng = np.random.default_rng(0)
    kp, area = gt_rack(rng)
    assert oks(kp, kp, area) == pytest.approx(1.0)
    near, far = kp.copy(), kp.copy()
    near[:, 0] += 2
    far[:, 0] += 20
    assert 1.0 > oks(near, kp, area) > oks(far, kp, area) > 0


def test_ap_ar_and_pixel_error_on_crafted_predictions():
    rng = np.random.default_rng(1)
    images = []
    for _ in range(10):
        kp, area = gt_rack(rng)
        images.append(ImageResult(kp[None], np.array([area]), kp[None].copy(), np.array([0.9])))
    s = score_keypoints(images)
    assert (
        s.ap50 == pytest.approx(1.0)
        and s.ap50_95 == pytest.approx(1.0)
        and s.ar == pytest.approx(1.0)
    )
    assert s.kpt_err_px == pytest.approx(0.0)
    # shift every prediction by 10 px: still found at OKS 0.5, the error says 10 px
    for im in images:
        im.pred_kp[..., 0] += 10.0
    s = score_keypoints(images)
    assert s.ap50 == pytest.approx(1.0) and s.kpt_err_px == pytest.approx(10.0)
    assert s.ap50_95 < 1.0
    # a confident false positive in every image halves precision at the top
    for im in images:
        junk = im.gt_kp.copy()
        junk[..., :2] += 500
        im.pred_kp = np.concatenate([junk, im.pred_kp])
        im.pred_score = np.array([0.95, 0.9])
    assert score_keypoints(images).ap50 < 0.75


def test_missed_racks_lower_recall():
    rng = np.random.default_rng(2)
    images = []
    for k in range(4):
        kp, area = gt_rack(rng)
        pred = kp[None] if k < 2 else np.zeros((0, 10, 3))
        images.append(ImageResult(kp[None], np.array([area]), pred, np.array([0.8] * len(pred))))
    s = score_keypoints(images)
    assert s.ar == pytest.approx(0.5) and s.ap50 == pytest.approx(0.5, abs=0.01)


def test_fine_tuning_keeps_the_loaded_weights():
    # train(pretrained=False) rebuilds the model from its YAML and drops load()ed weights
    from vibrack.detect.train import train_args

    assert train_args(False)["pretrained"] is False  # from YAML: nothing fetched
    assert train_args(True)["pretrained"] is True
    assert train_args(True, {"epochs": 3})["epochs"] == 3
