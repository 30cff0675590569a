"""The paper's recipe (Ren et al. 2024, sec. 3.1.4), in homogeneous, signed form.

1. A, B, C: each the intersection of two rack edges (``rack.PAPER_EDGES``).
2. D (principal point) = orthocentre of ABC; E = foot of the altitude from C on AB;
   f^2 = AE * BE - DE^2 (signed; <= 0 is an obtuse triangle, a failure).
3. F = (line 1-2) x (vanishing line AB).
4. O at the origin, an image point p at (p - D, f); theta = angle between OF and OB,
   signed by the upward vertical OC (RACK_GEOMETRY.md), wrapped into (-90, 90].

Convention: pixels as in RACK_GEOMETRY.md.  A VP farther from the image centre than
``max_vp_distance`` image diagonals is reported as ``vp_at_infinity`` (the paper's
0.3 % failures): the recipe needs all three VPs as finite points.
"""

from __future__ import annotations

import numpy as np

from vibrack.angles import signed_angle_about_deg, wrap_rack_angle_deg
from vibrack.errors import GeometryDegenerate
from vibrack.geometry.camera import Intrinsics, orient_direction
from vibrack.geometry.homogeneous import intersect, line_through
from vibrack.geometry.intrinsics import altitude_foot, focal_squared_paper, orthocentre
from vibrack.geometry.result import AngleResult
from vibrack.keypoints import RackObservation
from vibrack.rack import EDGE_REFERENCE, PAPER_EDGES

#: VPs beyond this many image diagonals from the centre are treated as at infinity
DEFAULT_MAX_VP_DISTANCE = 30.0


def solve_paper(
    obs: RackObservation, max_vp_distance: float = DEFAULT_MAX_VP_DISTANCE
) -> AngleResult:
    """Rack angle of one observation by the paper's recipe; failures are results."""
    try:
        return _solve(obs, max_vp_distance)
    except GeometryDegenerate as err:
        return AngleResult.failed(err.reason, str(err), method="paper")


def _solve(obs: RackObservation, max_vp_distance: float) -> AngleResult:
    needed = {i for edges in PAPER_EDGES.values() for e in edges for i in e} | set(EDGE_REFERENCE)
    missing = sorted(i + 1 for i in needed if not obs.visible[i])
    if missing:
        raise GeometryDegenerate("missing_keypoints", f"the paper method needs points {missing}")
    xy = obs.xy
    W, H = obs.image_size
    centre = np.array([W / 2 - 0.5, H / 2 - 0.5])
    diag = float(np.hypot(W, H))

    vps: dict[str, np.ndarray] = {}
    for name, (e1, e2) in PAPER_EDGES.items():
        l1, l2 = line_through(xy[e1[0]], xy[e1[1]]), line_through(xy[e2[0]], xy[e2[1]])
        if min(np.linalg.norm(l1), np.linalg.norm(l2)) < 0.5:  # normalised lines have norm >= 1
            raise GeometryDegenerate(
                "coincident_keypoints", f"an edge of VP {name} has zero length"
            )
        v = np.cross(l1, l2)
        if np.linalg.norm(v) < 1e-12:
            raise GeometryDegenerate("coincident_keypoints", f"the edges of VP {name} coincide")
        v /= np.linalg.norm(v)
        vps[name] = v
    homog = {k: v.tolist() for k, v in vps.items()}
    for name, v in vps.items():
        w = abs(v[2])
        if w < 1e-15 or np.linalg.norm(v[:2] / v[2] - centre) > max_vp_distance * diag:
            return AngleResult.failed(
                "vp_at_infinity",
                f"vanishing point {name} lies beyond {max_vp_distance:g} image diagonals",
                method="paper",
                vanishing_points=homog,
            )
    A, B, C = (vps[k][:2] / vps[k][2] for k in ("A", "B", "C"))
    D = orthocentre(A, B, C)
    E, _ = altitude_foot(A, B, C)
    f2 = focal_squared_paper(A, B, D, E)
    if not f2 > 0:
        return AngleResult.failed(
            "obtuse_triangle",
            "the vanishing-point triangle is not acute (f^2 <= 0)",
            method="paper",
            vanishing_points=homog,
        )
    f = float(np.sqrt(f2))
    cam = Intrinsics(f, float(D[0]), float(D[1]))
    line_ab = np.cross(vps["A"], vps["B"])
    F = intersect(line_through(xy[EDGE_REFERENCE[0]], xy[EDGE_REFERENCE[1]]), line_ab)
    homog["F"] = F.tolist()

    Kinv = cam.K_inv
    ray = {k: Kinv @ v for k, v in (("A", vps["A"]), ("B", vps["B"]), ("F", F))}
    up = orient_direction(
        Kinv @ vps["C"],
        xy[[e[0] for e in PAPER_EDGES["C"]]],
        xy[[e[1] for e in PAPER_EDGES["C"]]],
        Kinv,
    )
    theta = wrap_rack_angle_deg(signed_angle_about_deg(ray["F"], ray["B"], up))
    aob = _line_angle_deg(ray["A"], ray["B"])
    return AngleResult(
        status="ok",
        angle_deg=float(theta),
        focal_px=f,
        principal_point=(float(D[0]), float(D[1])),
        method="paper",
        vanishing_points=homog,
        aob_deg=aob,
    )


def _line_angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    """Angle in [0, 180] between two rays (as vectors), degrees."""
    c = a @ b / (np.linalg.norm(a) * np.linalg.norm(b))
    return float(np.rad2deg(np.arccos(np.clip(c, -1.0, 1.0))))
