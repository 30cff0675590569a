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
from numba import njit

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
    w = np.ascontiguousarray(weights, dtype=float)
    v, res, n, fault = _vanishing_points_kernel(
        np.ascontiguousarray(starts, dtype=float), np.ascontiguousarray(ends, dtype=float), w,
        np.ascontiguousarray(transform, dtype=float),
    )  # fmt: skip
    if fault == 1:
        raise GeometryDegenerate("missing_keypoints", "a vanishing point needs two segments")
    if fault == 2:
        raise GeometryDegenerate("coincident_keypoints", "a segment has zero length")
    return [
        VanishingPointFit(point=v[g], residual_px=float(res[g]), n_segments=int(n[g]))
        for g in range(len(v))
    ]


@njit(cache=True)
def _unit_line(a, b, out):
    """out (3,) = a x b scaled as ``normalize_line`` scales a line."""
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]
    ab = np.sqrt(out[0] ** 2 + out[1] ** 2)
    full = max(np.sqrt(out[0] ** 2 + out[1] ** 2 + out[2] ** 2), 1e-300)
    scale = ab if ab > 1e-12 * full else full
    out /= scale


@njit(cache=True)
def _vanishing_points_kernel(starts, ends, w, T):
    """The arithmetic of ``fit_vanishing_points``, compiled (a dozen array calls on
    (3, 4, 3) arrays cost more than their flops): each group's lines, through the
    Hartley-normalised endpoints, weighted by sqrt(w) times their normalised length,
    the smallest right singular vector mapped back by T^-1, and Rother's consistency
    residual.  Returns (v (G, 3) unit, residual (G,) px, segments (G,), fault: 0, or 1
    a group with fewer than two segments, 2 a zero-length segment)."""
    G, n = w.shape
    v_out = np.zeros((G, 3))
    res = np.zeros(G)
    count = np.zeros(G, np.int64)
    for g in range(G):
        for k in range(n):
            count[g] += w[g, k] > 0
        if count[g] < 2:
            return v_out, res, count, 1
    for g in range(G):
        for k in range(n):
            dx, dy = ends[g, k, 0] - starts[g, k, 0], ends[g, k, 1] - starts[g, k, 1]
            if w[g, k] > 0 and np.sqrt(dx * dx + dy * dy) < 1e-9:
                return v_out, res, count, 2
    T_inv = np.linalg.inv(T)
    p, q, line, mid = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    M = np.empty((n, 3))
    for g in range(G):
        for k in range(n):
            for r in range(3):
                p[r] = T[r, 0] * starts[g, k, 0] + T[r, 1] * starts[g, k, 1] + T[r, 2]
                q[r] = T[r, 0] * ends[g, k, 0] + T[r, 1] * ends[g, k, 1] + T[r, 2]
            _unit_line(p, q, line)
            length = np.sqrt(w[g, k] * ((q[0] - p[0]) ** 2 + (q[1] - p[1]) ** 2))
            for r in range(3):
                M[k, r] = line[r] * length
        vt = np.linalg.svd(M)[2]
        for r in range(3):
            v_out[g, r] = vt[2, 0] * T_inv[r, 0] + vt[2, 1] * T_inv[r, 1] + vt[2, 2] * T_inv[r, 2]
        v_out[g] /= np.sqrt(np.sum(v_out[g] ** 2))
        num, den = 0.0, 0.0
        for k in range(n):
            mid[0] = (starts[g, k, 0] + ends[g, k, 0]) / 2.0
            mid[1] = (starts[g, k, 1] + ends[g, k, 1]) / 2.0
            mid[2] = 1.0
            _unit_line(mid, v_out[g], line)
            d = line[0] * ends[g, k, 0] + line[1] * ends[g, k, 1] + line[2]
            num += w[g, k] * d * d
            den += w[g, k]
        res[g] = np.sqrt(num / max(den, 1e-300))
    return v_out, res, count, 0
