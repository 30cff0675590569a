"""Camera intrinsics from vanishing points of orthogonal directions.

For square pixels and zero skew, two vanishing points v_i, v_j of orthogonal
directions satisfy v_i^T w v_j = 0 with w = K^-T K^-1 the image of the absolute conic
(Hartley & Zisserman sec. 8.8, eq. 8.17).  With finite VPs this is
(v_i - D) . (v_j - D) + f^2 = 0 for the principal point D; three mutually orthogonal
VPs make D the orthocentre of their triangle (Caprile & Torre, IJCV 1990).

Everything here is signed: f^2 <= 0 means the VPs cannot come from orthogonal
directions seen by a real camera (an obtuse triangle), and is reported, never
clipped into a wrong positive f.
"""

from __future__ import annotations

import numpy as np

from vibrack.errors import GeometryDegenerate


def orthocentre(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Orthocentre of a triangle of finite points (each (2,)), pixels.

    Solves (D - C).(B - A) = 0 and (D - A).(C - B) = 0 (the altitudes from C and A).

    Raises:
        GeometryDegenerate: ``collinear_vanishing_points`` if ABC is degenerate.
    """
    M = np.array([B - A, C - B], dtype=float)
    rhs = np.array([C @ (B - A), A @ (C - B)], dtype=float)
    if abs(np.linalg.det(M)) < 1e-12 * max(np.abs(M).max() ** 2, 1e-300):
        raise GeometryDegenerate(
            "collinear_vanishing_points", "the three vanishing points are collinear"
        )
    return np.linalg.solve(M, rhs)


def altitude_foot(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> tuple[np.ndarray, float]:
    """Foot E of the altitude from C onto line AB, and its parameter s with E = A + s (B - A).

    0 < s < 1 means E lies between A and B.
    """
    ab = B - A
    s = float((C - A) @ ab / (ab @ ab))
    return A + s * ab, s


def focal_squared_paper(A: np.ndarray, B: np.ndarray, D: np.ndarray, E: np.ndarray) -> float:
    """Signed f^2 = AE * BE - DE^2 (Ren et al. 2024, sec. 3.1.4), pixels^2.

    With signed lengths along AB: AE * BE = -(A - E).(B - E), negative when E lies
    outside the segment AB.  Equals -(A - D).(B - D) because DE is perpendicular to AB.
    """
    return float(-(A - E) @ (B - E) - (D - E) @ (D - E))


def focal_from_vps(vps: np.ndarray, principal_point, scale: float) -> float | None:
    """Least-squares f from the orthogonality of every pair of VPs, D given.

    Args:
        vps: (k, 3) homogeneous VPs of mutually orthogonal directions (k >= 2).
        principal_point: (cx, cy) pixels.
        scale: a pixel length of the image's size (e.g. its diagonal), for conditioning.

    Returns:
        f in pixels, or None when the pairs give f^2 <= 0 or do not constrain f
        (all VPs at infinity).
    """
    cx, cy = principal_point
    v = np.asarray(vps, float).copy()
    v[:, 0] = (v[:, 0] - cx * v[:, 2]) / scale
    v[:, 1] = (v[:, 1] - cy * v[:, 2]) / scale
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    num, den = 0.0, 0.0
    for i in range(len(v)):
        for j in range(i + 1, len(v)):
            a = v[i, :2] @ v[j, :2]
            b = v[i, 2] * v[j, 2]
            num += a * b
            den += b * b
    if den < 1e-12:
        return None
    f2 = -num / den
    return float(np.sqrt(f2) * scale) if f2 > 0 else None
