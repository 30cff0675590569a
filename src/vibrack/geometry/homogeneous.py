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

    Minimises sum_i w_i (l_i . v)^2 over unit homogeneous v, with l_i the normalised
    line of segment i in Hartley-normalised coordinates: the smallest right singular
    vector (Hartley & Zisserman sec. 8.6.1).  Works for a VP at infinity.

    Args:
        starts, ends: segment endpoints, each shape (n, 2), pixels, n >= 2.
        weights: non-negative weights, shape (n,) (e.g. keypoint confidences); default 1.
        transform: Hartley similarity to use (3x3); default from the endpoints.

    Raises:
        GeometryDegenerate: fewer than two usable segments, or a zero-length segment.
    """
    starts, ends = np.asarray(starts, float), np.asarray(ends, float)
    w = np.ones(len(starts)) if weights is None else np.asarray(weights, float)
    keep = w > 0
    starts, ends, w = starts[keep], ends[keep], w[keep]
    if len(starts) < 2:
        raise GeometryDegenerate("missing_keypoints", "a vanishing point needs two segments")
    if np.any(np.linalg.norm(ends - starts, axis=1) < 1e-9):
        raise GeometryDegenerate("coincident_keypoints", "a segment has zero length")
    T = hartley_transform(np.vstack([starts, ends])) if transform is None else transform
    ps = to_homogeneous(starts) @ T.T
    qs = to_homogeneous(ends) @ T.T
    lines = normalize_line(np.cross(ps, qs))
    # Longer segments fix their direction better: weight by squared length too
    # (variance of a segment's angle under endpoint noise ~ 1 / length^2).
    length2 = np.sum((qs[:, :2] - ps[:, :2]) ** 2, axis=1)
    sw = np.sqrt(w * length2)
    _, _, vt = np.linalg.svd(lines * sw[:, None])
    v_norm = vt[-1]
    v = np.linalg.solve(T, v_norm)
    v /= np.linalg.norm(v)
    residual = _segment_residual_px(starts, ends, v, w)
    return VanishingPointFit(point=v, residual_px=residual, n_segments=len(starts))


def _segment_residual_px(starts, ends, v, w) -> float:
    """Weighted RMS endpoint distance to the lines midpoint -> v (the consistency measure
    of Rother, "A new approach to vanishing point detection", Image Vis. Comput. 2002)."""
    mids = to_homogeneous((starts + ends) / 2.0)
    lines = normalize_line(np.cross(mids, v[None, :]))
    d = np.abs(np.sum(lines * to_homogeneous(ends), axis=1))
    return float(np.sqrt(np.sum(w * d**2) / max(np.sum(w), 1e-300)))
