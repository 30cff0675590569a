"""Coverage as GeoJSON (RFC 7946): WGS-84 longitude / latitude, counter-clockwise rings.

Features: the block outline (its KPIs as properties), one polygon per connected zone of
missed, under- and over-vibrated cells (``kind``: ``missed_zone``, ``under_zone``,
``over_zone``), each with its holes (RFC 7946: interior rings clockwise), so an ok
insertion inside a missed area is not shown missed, and every rod as a point.

Plan coordinates are a local metric grid (x east, y north, metres).  A block may carry
its grid's geodetic origin (the WGS-84 lon / lat of plan (0, 0)); plan metres are then
mapped on the local tangent plane (equirectangular about the origin: < 1 mm of error
over a 100 m block).  Without an origin the features are written in plan metres and the
collection says so (``"crs_note"``), since RFC 7946 has no other CRS.
"""

from __future__ import annotations

import cv2
import numpy as np

from vibrack.server.coverage import MISSED, OVER, STATUS_NAMES, UNDER, CoverageGrid

#: the statuses exported as zones, and their feature kinds
ZONES = ((MISSED, "missed_zone"), (UNDER, "under_zone"), (OVER, "over_zone"))

EARTH_RADIUS_M = 6_378_137.0  # WGS-84 equatorial


def plan_to_lonlat(xy_m: np.ndarray, origin_lonlat: tuple[float, float]) -> np.ndarray:
    lon0, lat0 = origin_lonlat
    xy = np.asarray(xy_m, float)
    lat = lat0 + np.rad2deg(xy[..., 1] / EARTH_RADIUS_M)
    lon = lon0 + np.rad2deg(xy[..., 0] / (EARTH_RADIUS_M * np.cos(np.deg2rad(lat0))))
    return np.stack([lon, lat], axis=-1)


def _ring(points: np.ndarray, origin, hole: bool = False) -> list[list[float]]:
    pts = np.asarray(points, float)
    area2 = np.sum(pts[:, 0] * np.roll(pts[:, 1], -1) - np.roll(pts[:, 0], -1) * pts[:, 1])
    if (area2 < 0) != hole:  # RFC 7946: exterior rings counter-clockwise, holes clockwise
        pts = pts[::-1]
    pts = np.vstack([pts, pts[:1]])
    out = plan_to_lonlat(pts, origin) if origin else pts
    return np.round(out, 9).tolist()


def coverage_geojson(
    grid: CoverageGrid, block_id: str, origin_lonlat: tuple[float, float] | None
) -> dict:
    """The block outline, its missed zones (polygons of missed cells) and every insertion."""
    features = [
        {
            "type": "Feature",
            "geometry": {
                "type": "Polygon",
                "coordinates": [_ring(grid.outline_xy_m, origin_lonlat)],
            },
            "properties": {"kind": "block", "block_id": block_id, **_clean(grid.kpis())},
        }
    ]
    raster = grid.status_raster()
    for status, kind in ZONES:
        features.extend(_zones(grid, raster == status, kind, origin_lonlat))
    for ins in grid.insertions:
        for (x, y), ok in zip(ins.rods_xy_m, ins.depth_ok, strict=True):
            pt = (
                plan_to_lonlat(np.array([x, y]), origin_lonlat)
                if origin_lonlat
                else np.array([x, y])
            )
            features.append(
                {
                    "type": "Feature",
                    "geometry": {"type": "Point", "coordinates": np.round(pt, 9).tolist()},
                    "properties": {
                        "kind": "rod",
                        "insertion": ins.id,
                        "dwell_s": ins.dwell_s,
                        "depth_ok": bool(ok),
                    },
                }
            )
    out = {"type": "FeatureCollection", "features": features, "status_names": list(STATUS_NAMES)}
    if not origin_lonlat:
        out["crs_note"] = (
            "plan metres: the block has no geodetic origin (set origin_lonlat to get WGS-84)"
        )
    return out


def _zones(grid: CoverageGrid, mask: np.ndarray, kind: str, origin) -> list[dict]:
    """Polygons with holes of the connected regions of ``mask`` (rows, cols) bool: OpenCV's
    two-level contour hierarchy (outer boundaries and the holes in them), in plan metres
    through the cell centres; ``area_m2`` counts the zone's cells."""
    img = mask.astype(np.uint8) * 255
    contours, hierarchy = cv2.findContours(img, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_SIMPLE)
    if hierarchy is None:
        return []

    def plan(c):
        c = c.reshape(-1, 2).astype(float)
        return np.column_stack(
            [grid.x0 + (c[:, 0] + 0.5) * grid.cell_m, grid.y0 + (c[:, 1] + 0.5) * grid.cell_m]
        )

    out = []
    for i, (_, _, child, parent) in enumerate(hierarchy[0]):
        if parent != -1 or len(contours[i]) < 3:
            continue  # a hole, or a line of cells (no area)
        holes, j = [], child
        while j != -1:
            if len(contours[j]) >= 3:
                holes.append(plan(contours[j]))
            j = hierarchy[0][j][0]  # the next hole of the same zone
        shell = plan(contours[i])
        cells = cv2.drawContours(np.zeros_like(img), contours, i, 1, thickness=cv2.FILLED)
        area = float(np.count_nonzero(cells & mask)) * grid.cell_area_m2
        out.append(
            {
                "type": "Feature",
                "geometry": {
                    "type": "Polygon",
                    "coordinates": [_ring(shell, origin)]
                    + [_ring(h, origin, hole=True) for h in holes],
                },
                "properties": {
                    "kind": kind,
                    "area_m2": round(area, 3),
                    "holes": len(holes),
                },
            }
        )
    return out


def _clean(d: dict) -> dict:
    return {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in d.items()}
