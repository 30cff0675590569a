"""The coverage engine: how long each cell of a pour block was vibrated, incrementally.

DOMAIN.md: a cell's vibration time is the sum of the dwell times of the insertions whose
rods came within R of it at a depth that reached the previous layer.  Per cell: missed
(0 s), under (< t_min), ok, over (cumulative > t_max).  An insertion adds its dwell once
to every cell of the union of its deep-enough rods' discs, and touches only the window
around them, so the block's status counts are kept up to date in O(window), not O(block)
(a 100 m x 30 m block at 5 cm is 1.2 M cells; an insertion touches ~2 000).

Frame: the block's plan coordinates, metres (a projected site grid, x east, y north).
Cell (i, j) covers x0 + [j, j+1) * cell, y0 + [i, i+1) * cell; its centre decides.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

MISSED, UNDER, OK, OVER = 0, 1, 2, 3
STATUS_NAMES = ("missed", "under", "ok", "over")


@dataclass(frozen=True)
class VibrationRules:
    """The site's numbers (DOMAIN.md defaults; a project sets its own)."""

    radius_m: float = 0.5
    spacing_factor: float = 1.5
    dwell_window_s: tuple[float, float] = (15.0, 30.0)
    cell_min_s: float = 15.0
    # overlaps at 1.5 R spacing give a cell two insertions' dwell: over means beyond that
    cell_max_s: float = 60.0
    min_depth_into_previous_m: float = 0.05


@dataclass
class Insertion:
    """One finished insertion: rod tips (n, 2) in plan metres, dwell (s), and per rod
    whether it reached the previous layer (depth_ok (n,) bool)."""

    id: str
    rods_xy_m: np.ndarray
    dwell_s: float
    depth_ok: np.ndarray
    start_s: float = 0.0

    def __post_init__(self) -> None:
        self.rods_xy_m = np.asarray(self.rods_xy_m, float).reshape(-1, 2)
        self.depth_ok = np.asarray(self.depth_ok, bool).reshape(-1)
        if len(self.depth_ok) != len(self.rods_xy_m):
            raise ValueError(f"{len(self.rods_xy_m)} rods but {len(self.depth_ok)} depth flags")


@dataclass
class CoverageGrid:
    """Vibration time per cell of one block (float32, seconds) and its status counts.

    Args:
        outline_xy_m: (k, 2) block outline polygon, plan metres.
        cell_m: cell size.
        rules: the vibration rules.
    """

    outline_xy_m: np.ndarray
    cell_m: float = 0.05
    rules: VibrationRules = field(default_factory=VibrationRules)

    def __post_init__(self) -> None:
        poly = np.asarray(self.outline_xy_m, float).reshape(-1, 2)
        if len(poly) < 3:
            raise ValueError("a block outline needs at least 3 corners")
        self.outline_xy_m = poly
        self.x0, self.y0 = poly.min(axis=0)
        w, h = poly.max(axis=0) - poly.min(axis=0)
        self.shape = (int(np.ceil(h / self.cell_m)), int(np.ceil(w / self.cell_m)))
        self.inside = np.zeros(self.shape, np.uint8)
        px = np.round((poly - [self.x0, self.y0]) / self.cell_m - 0.5).astype(np.int32)
        cv2.fillPoly(self.inside, [px], 1)
        self.inside = self.inside.astype(bool)
        self.seconds = np.zeros(self.shape, np.float32)
        self.counts = np.zeros(4, np.int64)
        self.counts[MISSED] = int(self.inside.sum())
        self.insertions: list[Insertion] = []

    @property
    def cell_area_m2(self) -> float:
        return self.cell_m * self.cell_m

    def status(self, seconds: np.ndarray) -> np.ndarray:
        r = self.rules
        s = np.full(seconds.shape, OK, np.int8)
        s[seconds < r.cell_min_s] = UNDER
        s[seconds <= 0] = MISSED
        s[seconds > r.cell_max_s] = OVER
        return s

    def footprint(self, rods_xy_m: np.ndarray) -> tuple[slice, slice, np.ndarray] | None:
        """The window (rows, cols) around the discs of radius R about ``rods_xy_m``
        (n, 2) and the mask of its in-block cells within R of a rod; None when the discs
        miss the block."""
        R = self.rules.radius_m
        lo = np.floor((rods_xy_m.min(axis=0) - R - [self.x0, self.y0]) / self.cell_m).astype(int)
        hi = np.ceil((rods_xy_m.max(axis=0) + R - [self.x0, self.y0]) / self.cell_m).astype(int)
        c0, r0 = np.maximum(lo, 0)
        c1, r1 = np.minimum(hi, [self.shape[1], self.shape[0]])
        if c1 <= c0 or r1 <= r0:
            return None
        rows, cols = slice(r0, r1), slice(c0, c1)
        yc = self.y0 + (np.arange(r0, r1) + 0.5) * self.cell_m
        xc = self.x0 + (np.arange(c0, c1) + 0.5) * self.cell_m
        d2 = (xc[None, :, None] - rods_xy_m[:, 0]) ** 2 + (yc[:, None, None] - rods_xy_m[:, 1]) ** 2
        return rows, cols, (d2 <= R * R).any(axis=2) & self.inside[rows, cols]

    def cell_centres(self, rows: slice, cols: slice, ii: np.ndarray, jj: np.ndarray) -> np.ndarray:
        """Plan metres (k, 2) of cells (ii, jj) of a window."""
        return np.column_stack(
            [
                self.x0 + (cols.start + jj + 0.5) * self.cell_m,
                self.y0 + (rows.start + ii + 0.5) * self.cell_m,
            ]
        )

    def add(self, ins: Insertion) -> tuple[slice, slice]:
        """Add one insertion; returns the window (rows, cols) it touched."""
        self.insertions.append(ins)
        rods = ins.rods_xy_m[ins.depth_ok]
        fp = self.footprint(rods) if len(rods) and ins.dwell_s > 0 else None
        if fp is None:
            return slice(0, 0), slice(0, 0)
        rows, cols, touched = fp
        window = self.seconds[rows, cols]
        before = self.status(window[touched])
        window[touched] += np.float32(ins.dwell_s)
        after = self.status(window[touched])
        self.counts -= np.bincount(before, minlength=4)
        self.counts += np.bincount(after, minlength=4)
        return rows, cols

    def kpis(self) -> dict:
        """The block's KPIs (DOMAIN.md): areas, shares, insertion checks."""
        r = self.rules
        total = max(int(self.inside.sum()), 1)
        a = self.cell_area_m2
        ins = self.insertions
        dwell_ok = [r.dwell_window_s[0] <= i.dwell_s <= r.dwell_window_s[1] for i in ins]
        deep = [bool(i.depth_ok.all()) for i in ins]
        spacing = self._spacing_ok()
        return {
            "cells": total,
            "area_m2": total * a,
            "covered_pct": float(100.0 * (self.counts[OK] + self.counts[OVER]) / total),
            "missed_m2": float(self.counts[MISSED] * a),
            "under_m2": float(self.counts[UNDER] * a),
            "over_cells": int(self.counts[OVER]),
            "over_m2": float(self.counts[OVER] * a),
            "insertions": len(ins),
            # None where a share is undefined (no insertions yet; spacing needs two)
            "dwell_in_window_pct": float(100.0 * np.mean(dwell_ok)) if ins else None,
            "deep_enough_pct": float(100.0 * np.mean(deep)) if ins else None,
            "spacing_ok_pct": float(100.0 * np.mean(spacing)) if spacing else None,
        }

    def _spacing_ok(self) -> list[bool]:
        """Per insertion: its rods' nearest rod of another insertion is within spacing x R
        (k-d tree over all rods: O(n log n) for the day's thousands of insertions)."""
        from scipy.spatial import cKDTree

        if len(self.insertions) < 2:
            return []
        limit = self.rules.spacing_factor * self.rules.radius_m
        rods = np.vstack([i.rods_xy_m for i in self.insertions])
        owner = np.concatenate(
            [np.full(len(i.rods_xy_m), k) for k, i in enumerate(self.insertions)]
        )
        # the nearest rod of another insertion is among the (own rods + 1) nearest
        k = min(int(np.bincount(owner).max()) + 1, len(rods))
        dist, idx = cKDTree(rods).query(rods, k=k)
        dist, idx = dist.reshape(len(rods), -1), idx.reshape(len(rods), -1)
        other = np.where(owner[idx] != owner[:, None], dist, np.inf).min(axis=1)
        nearest = np.full(len(self.insertions), np.inf)
        np.minimum.at(nearest, owner, other)
        return (nearest <= limit).tolist()

    def status_raster(self) -> np.ndarray:
        """(rows, cols) int8 statuses, -1 outside the block."""
        s = self.status(self.seconds)
        s[~self.inside] = -1
        return s


def display_raster(grid: CoverageGrid, max_side: int = 400) -> tuple[np.ndarray, float]:
    """The status raster thinned for a browser: every ``step``-th cell (its centre
    sample), at most ``max_side`` cells a side; returns (raster int8, its cell m)."""
    step = max(1, int(np.ceil(max(grid.shape) / max_side)))
    s = grid.status_raster()[step // 2 :: step, step // 2 :: step]
    return s, grid.cell_m * step


def insertion_status(ins: Insertion, rules: VibrationRules) -> str:
    """One word for an insertion's marker: shallow, short, long or ok."""
    if not ins.depth_ok.all():
        return "shallow"
    if ins.dwell_s < rules.dwell_window_s[0]:
        return "short"
    if ins.dwell_s > rules.dwell_window_s[1]:
        return "long"
    return "ok"
