"""Camera calibration from three groups of parallel segments in orthogonal directions.

The same core as the rack: each group's vanishing point by weighted total least
squares (:func:`~vibrack.geometry.homogeneous.fit_vanishing_point`), f from the
orthogonality of all pairs with the principal point at the image centre
(:func:`~vibrack.geometry.intrinsics.focal_from_vps`), the nearest rotation to the
three VP directions, then a joint refinement of (f, cx, cy, R) that minimises the
distances of every segment's endpoints to the line from its midpoint to its group's
predicted VP K R e_g (Rother 2002's consistency measure; a Manhattan-frame fit as in
Denis, Elder & Estrada, ECCV 2008).  A weak prior keeps the principal point near the
centre (one image constrains it weakly).

Input (ARCHITECTURE.md): ``{"width", "height", "segments": [[x1, y1, x2, y2], ...],
"segment_vp": [0|1|2, ...]}``.  Output: ``{"status", "focal_px", "principal_point",
"directions"}`` (unit directions in the camera frame, groups 0, 1, 2; sign arbitrary).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from vibrack.errors import GeometryDegenerate, InputFormatError
from vibrack.geometry.camera import image_centre
from vibrack.geometry.homogeneous import fit_vanishing_point, hartley_transform, normalize_line
from vibrack.geometry.intrinsics import focal_from_vps
from vibrack.geometry.least_squares import (
    finite_difference_problem,
    levenberg_marquardt,
    rodrigues_batch,
)

#: prior 1-sigma of the principal point around the image centre, fraction of the diagonal
PRINCIPAL_POINT_PRIOR_SIGMA = 0.05


@dataclass
class SegmentGroups:
    """Segments (n, 4) as x1, y1, x2, y2 pixels, their group (n,) in {0, 1, 2}, image size."""

    width: int
    height: int
    segments: np.ndarray
    group: np.ndarray

    @classmethod
    def from_record(cls, rec: Any) -> SegmentGroups:
        if not isinstance(rec, dict):
            raise InputFormatError("invalid_input", "the file must hold one JSON object")
        for key in ("width", "height", "segments", "segment_vp"):
            if key not in rec:
                raise InputFormatError("invalid_input", f"missing field {key!r}")
        try:
            seg = np.asarray(rec["segments"], dtype=float).reshape(-1, 4)
            grp = np.asarray(rec["segment_vp"], dtype=int).reshape(-1)
        except (ValueError, TypeError):
            raise InputFormatError(
                "invalid_input", "segments must be [[x1, y1, x2, y2], ...]"
            ) from None
        if len(seg) != len(grp):
            raise InputFormatError(
                "invalid_input", f"{len(seg)} segments but {len(grp)} segment_vp entries"
            )
        if not np.all(np.isfinite(seg)):
            raise InputFormatError("invalid_input", "segments contain NaN or infinity")
        if not set(np.unique(grp)) <= {0, 1, 2}:
            raise InputFormatError("invalid_input", "segment_vp entries must be 0, 1 or 2")
        return cls(int(rec["width"]), int(rec["height"]), seg, grp)


@dataclass
class Calibration:
    """f (pixels), principal point (pixels), directions (3, 3): row g = group g."""

    focal_px: float
    principal_point: tuple[float, float]
    directions: np.ndarray
    rms_px: float
    groups_used: tuple[int, ...] = (0, 1, 2)

    def to_record(self) -> dict[str, Any]:
        return {
            "status": "ok",
            "focal_px": self.focal_px,
            "principal_point": list(self.principal_point),
            "directions": self.directions.tolist(),
            "rms_px": self.rms_px,
            "groups_used": list(self.groups_used),
        }


def calibrate(groups: SegmentGroups) -> Calibration:
    """Calibrate from three orthogonal segment groups (see module docstring).

    Raises:
        GeometryDegenerate: ``missing_segments`` if a group has fewer than 2 segments.
    """
    seg, grp = groups.segments, groups.group
    counts = [int(np.sum(grp == g)) for g in range(3)]
    used = [g for g in range(3) if counts[g] >= 2]
    if len(used) < 2:
        raise GeometryDegenerate(
            "missing_segments", f"at least 2 groups need 2 segments each, got {counts}"
        )
    keep = np.isin(grp, used)  # a lone segment cannot be fitted on its own: leave it out
    seg, grp = seg[keep], grp[keep]
    starts, ends = seg[:, :2], seg[:, 2:]
    T = hartley_transform(np.vstack([starts, ends]))
    vps = np.array(
        [fit_vanishing_point(starts[grp == g], ends[grp == g], transform=T).point for g in used]
    )
    W, H = groups.width, groups.height
    pp0 = np.array(image_centre(W, H))
    diag = float(np.hypot(W, H))
    mids = np.column_stack([(starts + ends) / 2, np.ones(len(seg))])
    ends_h = np.column_stack([ends, np.ones(len(seg))])
    sigma_pp = PRINCIPAL_POINT_PRIOR_SIGMA * diag
    E = np.eye(3)[grp]  # (n, 3) unit axis of each segment's group
    log_f_min, log_f_max = np.log(0.05 * W), np.log(50.0 * W)

    def residuals(p: np.ndarray, R0: np.ndarray) -> np.ndarray:
        """(B, 6) parameters -> (B, n + 2): segment consistency (px), then the pp prior."""
        f = np.exp(np.clip(p[:, 0], log_f_min, log_f_max))  # keep off f -> 0 or inf
        R = R0[None] @ rodrigues_batch(p[:, 3:6])
        dirs = np.einsum("bij,nj->bni", R, E)  # (B, n, 3)
        K = np.zeros((len(p), 3, 3))
        K[:, 0, 0], K[:, 1, 1], K[:, 2, 2] = f, f, 1.0
        K[:, 0, 2], K[:, 1, 2] = p[:, 1], p[:, 2]
        v = np.einsum("bij,bnj->bni", K, dirs)
        lines = normalize_line(np.cross(mids[None], v))
        r = np.sum(lines * ends_h[None], axis=2)
        return np.concatenate([r, (p[:, 1:3] - pp0) / sigma_pp], axis=1)

    # Start from the VPs' own f and from the best few of a bracket of f: with a VP
    # near infinity the pairwise formula is unreliable, and a poor start can slide
    # towards the weak-perspective limit f -> inf.
    grid = np.geomspace(0.3 * W, 6.0 * W, 40)
    grid_cost = []
    for f0 in grid:
        R0 = _rotation_from_vps(vps, used, f0, pp0)
        x0 = np.array([[np.log(f0), pp0[0], pp0[1], 0.0, 0.0, 0.0]])
        grid_cost.append(float(np.sum(residuals(x0, R0) ** 2)))
    f_vp = focal_from_vps(vps, pp0, diag)
    candidates = ([f_vp] if f_vp is not None else []) + list(grid[np.argsort(grid_cost)[:2]])

    best = None
    for f0 in candidates:
        R0 = _rotation_from_vps(vps, used, f0, pp0)
        x0 = np.array([np.log(f0), pp0[0], pp0[1], 0.0, 0.0, 0.0])
        steps = np.array([1e-6, 1e-4, 1e-4, 1e-6, 1e-6, 1e-6])
        problem = finite_difference_problem(lambda p, R0=R0: residuals(p, R0), steps)
        res = levenberg_marquardt(*problem, x0, max_iter=50)
        if not log_f_min < res.state[0] < log_f_max:
            continue  # ran off to a degenerate camera
        if best is None or res.cost < best[0].cost:
            best = (res, R0)
    if best is None:
        raise GeometryDegenerate("degenerate_view", "no camera explains these segment groups")
    res, R0 = best
    R = R0 @ rodrigues_batch(res.state[None, 3:6])[0]
    n = len(seg)
    return Calibration(
        focal_px=float(np.exp(res.state[0])),
        principal_point=(float(res.state[1]), float(res.state[2])),
        directions=R.T.copy(),
        rms_px=float(np.sqrt(np.mean(res.residuals[:n] ** 2))),
        groups_used=tuple(used),
    )


def _rotation_from_vps(vps: np.ndarray, used: list[int], f: float, pp: np.ndarray) -> np.ndarray:
    """Nearest rotation whose columns point at the VPs of the groups in ``used``."""
    K_inv = np.array([[1 / f, 0, -pp[0] / f], [0, 1 / f, -pp[1] / f], [0, 0, 1]])
    D = np.zeros((3, 3))
    D[used] = vps @ K_inv.T
    D[used] /= np.linalg.norm(D[used], axis=1, keepdims=True)
    if len(used) == 2:  # the third direction completes the orthogonal frame
        missing = ({0, 1, 2} - set(used)).pop()
        D[missing] = np.cross(D[(missing + 1) % 3], D[(missing + 2) % 3])
    if np.linalg.det(D) < 0:  # a VP fixes a direction only up to sign: make it right-handed
        D[used[-1]] = -D[used[-1]]
    U, _, Vt = np.linalg.svd(D.T)
    return U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt


def direction_errors_deg(estimated: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Sign-free angle (deg) between matching rows of two (3, 3) direction sets."""
    c = np.abs(np.sum(estimated * truth, axis=1)) / (
        np.linalg.norm(estimated, axis=1) * np.linalg.norm(truth, axis=1)
    )
    return np.rad2deg(np.arccos(np.clip(c, -1.0, 1.0)))
