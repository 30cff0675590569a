"""The robust single-frame method: all edges, then a joint fit of rack pose and f.

1. Vanishing points A, B, C from all visible edges of each group by weighted total
   least squares after Hartley normalisation (confidences as weights).
2. Principal point at the image centre unless given (a prior: real lenses sit within
   a few pixels, and one frame cannot pin it down); f from all three orthogonal pairs
   (:func:`~vibrack.geometry.intrinsics.focal_from_vps`), or a bracket of fields of
   view when the VPs cannot give one (a VP at infinity, an obtuse triangle).
3. Initial rotation from the oriented VP directions (nearest rotation), translation
   by linear least squares, theta by a scan of the mount points.
4. Levenberg-Marquardt on R, t, f, theta against the reprojection error of all 10
   keypoints with the known rack dimensions (:mod:`vibrack.geometry.rack_pose`).

The known dimensions are what lets one frame answer where the paper's recipe must
refuse: a VP at infinity is just a direction parallel to the image plane here.
"""

from __future__ import annotations

import numpy as np

from vibrack.errors import GeometryDegenerate
from vibrack.geometry.camera import Intrinsics, image_centre, orient_direction, vp_direction
from vibrack.geometry.homogeneous import VanishingPointFit, fit_vanishing_points, hartley_transform
from vibrack.geometry.intrinsics import focal_from_vps
from vibrack.geometry.least_squares import skew
from vibrack.geometry.rack_pose import RackPoseFit, RackProjector, fit_free, rot_z_batch
from vibrack.keypoints import RackObservation
from vibrack.rack import DEFAULT_RACK, EDGE_GROUPS, RackDimensions

#: horizontal fields of view (deg) tried when the VPs give no focal length
FALLBACK_HFOV_DEG = (90.0, 60.0, 40.0, 25.0)
#: an initial fit with an RMS below this (pixels) is accepted without trying others
GOOD_RMS_PX = 4.0
MIN_CUBOID_POINTS = 5


_GROUP_NAMES = tuple(EDGE_GROUPS)
_GROUP_EDGES = np.array([EDGE_GROUPS[g] for g in _GROUP_NAMES])  # (3, 4, 2) keypoint indices


def fit_rack_vanishing_points(obs: RackObservation) -> dict[str, VanishingPointFit]:
    """VPs of the groups B, A, C that have at least two visible edges (all four edges
    of a group are used, weighted by the product of their endpoints' confidences)."""
    vis = obs.visible
    if vis.sum() < 2:
        return {}
    T = hartley_transform(obs.xy[vis])
    c = np.where(vis, obs.confidence, 0.0)
    w = c[_GROUP_EDGES[..., 0]] * c[_GROUP_EDGES[..., 1]]  # (3, 4)
    usable = (w > 0).sum(axis=1) >= 2
    if not usable.any():
        return {}
    idx = _GROUP_EDGES[usable]
    fits = fit_vanishing_points(obs.xy[idx[..., 0]], obs.xy[idx[..., 1]], w[usable], T)
    names = [n for n, u in zip(_GROUP_NAMES, usable, strict=True) if u]
    return dict(zip(names, fits, strict=True))


def oriented_axes(obs: RackObservation, vps: dict[str, VanishingPointFit], K_inv: np.ndarray):
    """Rack axes x_r, y_r, z_r (columns of a rotation) in the camera frame from the VPs.

    Each VP direction is oriented along its edges (3 -> 4, 3 -> 6, bottom -> top); a
    group with too few edges is completed by a cross product.  Returns None with fewer
    than two groups.
    """
    vis = obs.visible
    axes: dict[str, np.ndarray] = {}
    for name, fit in vps.items():
        e = np.array([ed for ed in EDGE_GROUPS[name] if vis[ed[0]] and vis[ed[1]]])
        d = vp_direction(fit.point, K_inv)
        axes[name] = orient_direction(d, obs.xy[e[:, 0]], obs.xy[e[:, 1]], K_inv)
    if len(axes) < 2:
        return None
    x, y, z = axes.get("B"), axes.get("A"), axes.get("C")
    if x is None:
        x = np.cross(y, z)
    elif y is None:
        y = np.cross(z, x)
    elif z is None:
        z = np.cross(x, y)
    U, _, Vt = np.linalg.svd(np.column_stack([x, y, z]))
    return U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt


def translation_given_rotation(obs: RackObservation, R, cam: Intrinsics, dims: RackDimensions):
    """Linear least-squares t from x_i x (R X_i + t) = 0 over the visible cuboid points."""
    vis = obs.visible[2:]
    X = dims.cuboid_points_rack()[vis] @ R.T
    r = (np.column_stack([obs.xy[2:][vis], np.ones(vis.sum())])) @ cam.K_inv.T
    S = skew(r)  # (n, 3, 3): [r]x (X + t) = 0 for each point
    t, *_ = np.linalg.lstsq(
        S.reshape(-1, 3), -np.einsum("nij,nj->ni", S, X).reshape(-1), rcond=None
    )
    if t[2] <= 0:  # the linear solution can land behind the camera: put it in front
        t = -t
    return t


def scan_rack_angle(proj: RackProjector, R, t, f: float, step_deg: float = 5.0) -> float:
    """theta (deg) minimising the mount points' reprojection error for a fixed pose."""
    grid = np.arange(-90.0, 90.0, step_deg)
    n = len(grid)
    mount_R = R[None] @ rot_z_batch(-np.deg2rad(grid))
    r = proj.residuals(
        np.broadcast_to(R, (n, 3, 3)), np.broadcast_to(t, (n, 3)), np.full(n, f), mount_R
    )
    return float(grid[np.argmin(np.sum(r**2, axis=1))])


def solve_single_frame(
    obs: RackObservation,
    dims: RackDimensions = DEFAULT_RACK,
    principal_point: tuple[float, float] | None = None,
    focal_hint_px: float | None = None,
) -> tuple[RackPoseFit, dict[str, VanishingPointFit]]:
    """Joint fit of one frame (see module docstring).

    Args:
        obs: the observation; needs >= 5 cuboid points and both reference points.
        dims: rack dimensions.
        principal_point: (cx, cy); default the image centre.
        focal_hint_px: a focal length to try first (e.g. a fused value).

    Raises:
        GeometryDegenerate: ``missing_keypoints`` or ``degenerate_view``.
    """
    vis = obs.visible
    if vis[2:].sum() < MIN_CUBOID_POINTS:
        raise GeometryDegenerate(
            "missing_keypoints",
            f"need {MIN_CUBOID_POINTS} of the 8 cuboid points, got {vis[2:].sum()}",
        )
    if not vis[:2].all():
        raise GeometryDegenerate("missing_keypoints", "the reference points 1-2 are both needed")
    W, H = obs.image_size
    pp = image_centre(W, H) if principal_point is None else principal_point
    vps = fit_rack_vanishing_points(obs)
    candidates: list[float] = []
    if focal_hint_px:
        candidates.append(float(focal_hint_px))
    f_vp = (
        focal_from_vps(np.array([v.point for v in vps.values()]), pp, float(np.hypot(W, H)))
        if len(vps) >= 2
        else None
    )
    if f_vp is not None and 0.1 * W < f_vp < 20 * W:
        candidates.append(f_vp)
    candidates += [(W / 2) / np.tan(np.deg2rad(h / 2)) for h in FALLBACK_HFOV_DEG]

    proj = RackProjector(dims, obs.xy, obs.confidence, pp)
    best: RackPoseFit | None = None
    for i, f0 in enumerate(candidates):
        cam = Intrinsics(f0, *pp)
        R0 = oriented_axes(obs, vps, cam.K_inv)
        if R0 is None:
            raise GeometryDegenerate(
                "missing_keypoints", "need edges of two vanishing-point groups"
            )
        t0 = translation_given_rotation(obs, R0, cam, dims)
        theta0 = scan_rack_angle(proj, R0, t0, f0)
        fit = fit_free(proj, R0, t0, f0, theta0)
        if best is None or fit.lsq.cost < best.lsq.cost:
            best = fit
        first_batch = i + 1 >= len(candidates) - len(FALLBACK_HFOV_DEG)
        if first_batch and best.rms_px < GOOD_RMS_PX:
            break
    assert best is not None
    if not np.isfinite(best.lsq.cost) or best.t[2] <= 0:
        raise GeometryDegenerate("degenerate_view", "no rack pose explains these keypoints")
    return best, vps
