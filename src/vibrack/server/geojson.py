"""Coverage as GeoJSON (RFC 7946): WGS-84 longitude / latitude, counter-clockwise rings.

Plan coordinates are a local metric grid (x east, y north, metres).  A block may carry
its grid's geodetic origin (the WGS-84 lon / lat of plan (0, 0)); plan metres are then
mapped on the local tangent plane (equirectangular about the origin: < 1 mm of error
over a 100 m block).  Without an origin the features are written in plan metres and the
collection says so (``"crs_note"``), since RFC 7946 has no other CRS.
"""

from __future__ import annotations

import cv2
import numpy as np

from vibrack.server.coverage import MISSED, STATUS_NAMES, CoverageGrid

EARTH_RADIUS_M = 6_378_137.0  # WGS-84 equatorial


def plan_to_lonlat(xy_m: np.ndarray, origin_lonlat: tuple[float, float]) -> np.ndarray:
    lon0, lat0 = origin_lonlat
    xy = np.asarray(xy_m, float)
    lat = lat0 + np.rad2deg(xy[..., 1] / EARTH_RADIUS_M)
    lon = lon0 + np.rad2deg(xy[..., 0] / (EARTH_RADIUS_M * np.cos(np.deg2rad(lat0))))
    return np.stack([lon, lat], axis=-1)


def _ring(points: np.ndarray, origin) -> list[list[float]]:
    pts = np.asarray(points, float)
    area2 = np.sum(pts[:, 0] * np.roll(pts[:, 1], -1) - np.roll(pts[:, 0], -1) * pts[:, 1])
    if area2 < 0:  # RFC 7946: exterior rings counter-clockwise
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
    missed = ((grid.status_raster() == MISSED).astype(np.uint8)) * 255
    contours, _ = cv2.findContours(missed, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    for c in contours:
        c = c.reshape(-1, 2).astype(float)
        if len(c) < 3:
            continue
        xy = np.column_stack(
            [grid.x0 + (c[:, 0] + 0.5) * grid.cell_m, grid.y0 + (c[:, 1] + 0.5) * grid.cell_m]
        )
        area = abs(cv2.contourArea(c.astype(np.float32))) * grid.cell_area_m2
        features.append(
            {
                "type": "Feature",
                "geometry": {"type": "Polygon", "coordinates": [_ring(xy, origin_lonlat)]},
                "properties": {"kind": "missed_zone", "area_m2": round(area, 3)},
            }
        )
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


def _clean(d: dict) -> dict:
    return {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in d.items()}
