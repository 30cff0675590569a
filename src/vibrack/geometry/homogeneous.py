"""Homogeneous points and lines in the image, and vanishing-point fitting.

Convention: pixel coordinates x right, y down, origin at the centre of the top-left
pixel.  A homogeneous point is ``(x, y, w)`` (``w = 0``: a point at infinity, i.e. a
direction in the image); a line ``l = (a, b, c)`` holds the points with
``a x + b y + c w = 0``.  Lines are kept with ``a^2 + b^2 = 1`` so that ``l . (x, y, 1)``
is a signed distance in pixels (Hartley & Zisserman, *Multiple View Geometry*, 2nd
ed., sec. 2.2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vibrack.errors import GeometryDegenerate


def to_homogeneous(points: np.ndarray) -> np.ndarray:
    """(..., 2) pixel points -> (..., 3) homogeneous points with w = 1."""
    points = np.asarray(points, dtype=float)
    return np.concatenate([points, np.ones(points.shape[:-1] + (1,))], axis=-1)


def normalize_line(lines: np.ndarray) -> np.ndarray:
    """Scale lines (..., 3) so that a^2 + b^2 = 1; a line at infinity is left at unit norm."""
    lines = np.asarray(lines, dtype=float)
    ab = np.linalg.norm(lines[..., :2], axis=-1, keepdims=True)
    full = np.linalg.norm(lines, axis=-1, keepdims=True)
    scale = np.where(ab > 1e-12 * np.maximum(full, 1e-300), ab, np.maximum(full, 1e-300))
    return lines / scale


def line_through(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Line through pixel points p and q (each (..., 2)), normalised, shape (..., 3)."""
    return normalize_line(np.cross(to_homogeneous(p), to_homogeneous(q)))


def intersect(l1: np.ndarray, l2: np.ndarray) -> np.ndarray:
    """Homogeneous intersection of two lines, unit norm, shape (..., 3)."""
    v = np.cross(l1, l2)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def dehomogenize(v: np.ndarray) -> np.ndarray:
    """(..., 3) -> (..., 2) pixel coordinates; inf where w == 0."""
    v = np.asarray(v, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return v[..., :2] / v[..., 2:3]


def hartley_transform(points: np.ndarray) -> np.ndarray:
    """Similarity T (3x3) moving points (n, 2) to centroid 0, mean distance sqrt(2).

    Hartley, "In defense of the eight-point algorithm", PAMI 1997.  Applied before
    every least-squares fit on homogeneous coordinates so the fit is well conditioned
    and independent of the pixel origin.
    """
    points = np.asarray(points, dtype=float)
    centre = points.mean(axis=0)
    mean_dist = np.mean(np.linalg.norm(points - centre, axis=1))
    s = np.sqrt(2.0) / mean_dist if mean_dist > 0 else 1.0
    return np.array([[s, 0.0, -s * centre[0]], [0.0, s, -s * centre[1]], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class VanishingPointFit:
    """A vanishing point fitted to a group of segments.

    Attributes:
        point: homogeneous VP in pixels, unit norm, shape (3,).
        residual_px: weighted RMS distance (pixels) of the segment endpoints from the
            lines joining each segment's midpoint to the VP.
        n_segments: segments used.
    """

    point: np.ndarray
    residual_px: float
    n_segments: int


def fit_vanishing_point(
    starts: np.ndarray,
    ends: np.ndarray,
    weights: np.ndarray | None = None,
    transform: np.ndarray | None = None,
) -> VanishingPointFit:
    """Weighted total-least-squares vanishing point of image segments.

    Minimises sum_i w_i |s_i|^2 (l_i . v)^2 over unit homogeneous v, with l_i the
    normalised line and |s_i| the length of segment i in Hartley-normalised
    coordinates: the smallest right singular vector (Hartley & Zisserman sec. 8.6.1).
    The length factor weights each segment by how well it fixes its direction (the
    variance of a segment's angle under endpoint noise goes as 1 / length^2).  Works
    for a VP at infinity.

    Args:
        starts, ends: segment endpoints, each shape (n, 2), pixels, n >= 2.
        weights: non-negative weights, shape (n,) (e.g. keypoint confidences); default 1.
        transform: Hartley similarity to use (3x3); default from the endpoints.

    Raises:
        GeometryDegenerate: fewer than two segments of positive weight, or a
            zero-length one.
    """
    starts, ends = np.asarray(starts, float), np.asarray(ends, float)
    w = np.ones(len(starts)) if weights is None else np.asarray(weights, float)
    keep = w > 0
    if keep.sum() < 2:
        raise GeometryDegenerate("missing_keypoints", "a vanishing point needs two segments")
    T = hartley_transform(np.vstack([starts[keep], ends[keep]])) if transform is None else transform
    return fit_vanishing_points(starts[None], ends[None], w[None], T)[0]


def fit_vanishing_points(
    starts: np.ndarray, ends: np.ndarray, weights: np.ndarray, transform: np.ndarray
) -> list[VanishingPointFit]:
    """:func:`fit_vanishing_point` for G groups of n segments at once.

    Args:
        starts, ends: (G, n, 2) pixels; weights: (G, n), 0 = segment absent;
        transform: (3, 3) Hartley similarity shared by all groups.

    Raises:
        GeometryDegenerate: a group with fewer than 2 weighted segments, or a
            weighted segment of zero length.
    """
    w = np.asarray(weights, float)
    if np.any((w > 0).sum(axis=1) < 2):
        raise GeometryDegenerate("missing_keypoints", "a vanishing point needs two segments")
    seg_len = np.linalg.norm(ends - starts, axis=2)
    if np.any((seg_len < 1e-9) & (w > 0)):
        raise GeometryDegenerate("coincident_keypoints", "a segment has zero length")
    T = transform
    ps = to_homogeneous(starts) @ T.T
    qs = to_homogeneous(ends) @ T.T
    lines = normalize_line(np.cross(ps, qs))
    length2 = np.sum((qs[..., :2] - ps[..., :2]) ** 2, axis=2)
    _, _, vt = np.linalg.svd(lines * np.sqrt(w * length2)[..., None])
    v = vt[:, -1, :] @ np.linalg.inv(T).T  # points map back as T^-1 v
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    # consistency: RMS endpoint distance (px) to the line midpoint -> VP (Rother,
    # "A new approach to vanishing point detection", Image Vis. Comput. 2002)
    mids = to_homogeneous((starts + ends) / 2.0)
    cons = normalize_line(np.cross(mids, v[:, None, :]))
    d2 = np.sum(cons * to_homogeneous(ends), axis=2) ** 2
    res = np.sqrt(np.sum(w * d2, axis=1) / np.maximum(w.sum(axis=1), 1e-300))
    n = (w > 0).sum(axis=1)
    return [
        VanishingPointFit(point=v[g], residual_px=float(res[g]), n_segments=int(n[g]))
        for g in range(len(v))
    ]
