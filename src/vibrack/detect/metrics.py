"""Keypoint detection metrics: OKS, AP at OKS thresholds, AR, pixel errors.

Object keypoint similarity (COCO, Ruggero Ronchi & Perona 2017):
    OKS = sum_i exp(-d_i^2 / (2 s^2 k_i^2)) [v_i > 0] / sum_i [v_i > 0],  k_i = 2 sigma_i
with d_i the pixel distance of keypoint i, s^2 the object's area (here its box area)
and sigma_i from ``vibrack.rack.KPT_OKS_SIGMAS``.  AP at a threshold t: detections of
the whole set sorted by score, greedily matched to the unmatched ground truth of their
image with the highest OKS >= t, precision interpolated at 101 recall points (COCO).
AP50-95 and AR average over t = 0.50, 0.55, ..., 0.95; AR is the recall reached.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vibrack.rack import KPT_OKS_SIGMAS

THRESHOLDS = np.round(np.arange(0.5, 0.951, 0.05), 2)


def oks(pred_kp: np.ndarray, gt_kp: np.ndarray, gt_area: float, sigmas=KPT_OKS_SIGMAS) -> float:
    """OKS of predicted (10, 2+) against ground-truth (10, 3) keypoints, pixels."""
    v = gt_kp[:, 2] > 0
    if not v.any():
        return 0.0
    k = 2 * np.asarray(sigmas)
    d2 = np.sum((pred_kp[:, :2] - gt_kp[:, :2]) ** 2, axis=1)
    e = d2 / (2 * max(gt_area, 1e-9) * k**2)
    return float(np.mean(np.exp(-e[v])))


@dataclass
class ImageResult:
    """Ground truth and predictions of one image: gt (g, 10, 3) with areas (g,);
    predictions (p, 10, 3) keypoints with scores (p,)."""

    gt_kp: np.ndarray
    gt_area: np.ndarray
    pred_kp: np.ndarray
    pred_score: np.ndarray


@dataclass
class KeypointScores:
    ap50: float
    ap50_95: float
    ar: float
    kpt_err_px: float
    matched: int
    ground_truth: int
    per_threshold_ap: dict[float, float] = field(default_factory=dict)


def _ap_at(images: list[ImageResult], t: float) -> tuple[float, float, list[tuple[int, int, int]]]:
    """(AP, recall, matches [(image, pred, gt)]) at OKS threshold t."""
    entries = [(s, i, j) for i, im in enumerate(images) for j, s in enumerate(im.pred_score)]
    entries.sort(key=lambda e: -e[0])
    n_gt = sum(len(im.gt_kp) for im in images)
    used = [np.zeros(len(im.gt_kp), bool) for im in images]
    tp = np.zeros(len(entries))
    matches = []
    for n, (_, i, j) in enumerate(entries):
        im = images[i]
        best, best_g = t, -1
        for g in range(len(im.gt_kp)):
            if used[i][g]:
                continue
            o = oks(im.pred_kp[j], im.gt_kp[g], im.gt_area[g])
            if o >= best:
                best, best_g = o, g
        if best_g >= 0:
            used[i][best_g] = True
            tp[n] = 1
            matches.append((i, j, best_g))
    if n_gt == 0:
        return float("nan"), float("nan"), matches
    ctp = np.cumsum(tp)
    recall = ctp / n_gt
    precision = ctp / np.arange(1, len(entries) + 1)
    # precision envelope, sampled at 101 recall points
    for k in range(len(precision) - 2, -1, -1):
        precision[k] = max(precision[k], precision[k + 1])
    ap = 0.0
    for r in np.linspace(0, 1, 101):
        idx = np.searchsorted(recall, r, side="left")
        ap += precision[idx] if idx < len(precision) else 0.0
    return ap / 101, float(recall[-1]) if len(recall) else 0.0, matches


def score_keypoints(images: list[ImageResult]) -> KeypointScores:
    """AP50, AP50-95, AR and the mean pixel error of the visible (v = 2) ground-truth
    keypoints of detections matched at OKS >= 0.5."""
    per, recalls = {}, []
    matches50 = []
    for t in THRESHOLDS:
        ap, rec, matches = _ap_at(images, float(t))
        per[float(t)] = ap
        recalls.append(rec)
        if t == 0.5:
            matches50 = matches
    errs = []
    for i, j, g in matches50:
        gt = images[i].gt_kp[g]
        vis = gt[:, 2] >= 2
        errs.extend(np.linalg.norm(images[i].pred_kp[j][vis, :2] - gt[vis, :2], axis=1))
    return KeypointScores(
        ap50=per[0.5],
        ap50_95=float(np.mean(list(per.values()))),
        ar=float(np.mean(recalls)),
        kpt_err_px=float(np.mean(errs)) if errs else float("nan"),
        matched=len(matches50),
        ground_truth=sum(len(im.gt_kp) for im in images),
        per_threshold_ap=per,
    )
