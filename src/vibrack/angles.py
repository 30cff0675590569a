"""Rack-angle arithmetic on the 180-degree circle.

Convention: the rack is 180-degree symmetric and a vanishing point fixes a direction
only up to sign, so rack angles live in (-90 deg, +90 deg].  Differences are wrapped
into that range before they are compared; averages are circular means of 2 * theta
(Mardia & Jupp, *Directional Statistics*, sec. 2.2, for axial data).
"""

from __future__ import annotations

import numpy as np


def wrap_rack_angle_deg(angle_deg: np.ndarray | float) -> np.ndarray | float:
    """Wrap angles (degrees) into (-90, +90].  Works elementwise on arrays."""
    wrapped = -(np.mod(-np.asarray(angle_deg, dtype=float) + 90.0, 180.0) - 90.0)
    if np.ndim(wrapped) == 0:
        return float(wrapped)
    return wrapped


def rack_angle_error_deg(estimate_deg: np.ndarray | float, truth_deg: np.ndarray | float):
    """Signed error estimate - truth, wrapped into (-90, +90] degrees."""
    return wrap_rack_angle_deg(np.asarray(estimate_deg, float) - np.asarray(truth_deg, float))


def circular_mean_rack_angle_deg(
    angles_deg: np.ndarray, weights: np.ndarray | None = None
) -> tuple[float, float]:
    """Axial mean of rack angles.

    Args:
        angles_deg: shape (n,), degrees, any range.
        weights: optional non-negative weights, shape (n,).

    Returns:
        ``(mean_deg, resultant_length)``: the mean in (-90, +90] and the mean resultant
        length R in [0, 1] of the doubled angles (1 = all equal; near 0 = no mean).
        An empty input gives ``(nan, 0.0)``.
    """
    a = np.deg2rad(2.0 * np.asarray(angles_deg, dtype=float))
    if a.size == 0:
        return float("nan"), 0.0
    w = np.ones_like(a) if weights is None else np.asarray(weights, dtype=float)
    total = w.sum()
    if total <= 0:
        return float("nan"), 0.0
    c, s = np.sum(w * np.cos(a)) / total, np.sum(w * np.sin(a)) / total
    mean = wrap_rack_angle_deg(np.rad2deg(np.arctan2(s, c)) / 2.0)
    return float(mean), float(np.hypot(c, s))


def signed_angle_about_deg(u: np.ndarray, v: np.ndarray, axis: np.ndarray) -> float:
    """Signed angle (degrees, (-180, 180]) from ``u`` to ``v`` about ``axis``.

    Right-hand rule: positive when turning ``u`` towards ``v`` is counter-clockwise
    seen from the tip of ``axis``.  ``u`` and ``v`` are projected onto the plane
    normal to ``axis`` first, so they need not be exactly perpendicular to it.
    """
    n = axis / np.linalg.norm(axis)
    up = u - n * (n @ u)
    vp = v - n * (n @ v)
    return float(np.rad2deg(np.arctan2(n @ np.cross(up, vp), up @ vp)))
