"""Alarms as they happen, from each newly stored insertion (DOMAIN.md's rules).

Per insertion:
- ``dwell_long``: dwell above the window (over-vibration risk; segregation, laitance);
- ``dwell_short``: dwell below the window;
- ``shallow``: a rod did not reach the previous layer (the layers are not knitted);
- ``left_under``: the machine has moved on (a later insertion of it is more than
  ``LEAVE_M`` away) from an insertion whose footprint (cells within R of its rods)
  is still missed or under-vibrated: a spot that will stay weak unless someone goes
  back.  Checked after the new insertion is on the grid, so an overlap that completes
  the spot clears it;
- ``over_vibrated``: cells within R of the new insertion's rods have summed more than the
  cell limit (``VibrationRules.cell_max_s``) over all insertions, each of which may have
  kept its own dwell: over-vibration that builds up across overlapping insertions.  Raised
  once per insertion that tips cells over (a new ``dwell_long`` insertion's own excess
  is that alarm's, not this one).

Each alarm has a key from its cause (``kind:message_id``), so a resent insertion or a
re-check after a restart never raises it twice.
"""

from __future__ import annotations

import numpy as np

from vibrack.server.coverage import MISSED, OVER, UNDER, CoverageGrid, Insertion

#: the machine has left a spot when its next insertion's centre is this far away
LEAVE_M = 2.0
#: ignore specks below this area (cell rounding at disc edges)
MIN_SPOT_M2 = 0.05


def footprint_cells(
    grid: CoverageGrid, ins: Insertion, statuses: tuple[int, ...]
) -> tuple[float, np.ndarray | None]:
    """(area m², centroid (2,) m) of the cells within R of any rod of ``ins`` (deep enough
    or not: a shallow rod's disc is what it should have done) whose status is one of
    ``statuses``."""
    fp = grid.footprint(ins.rods_xy_m)
    if fp is None:
        return 0.0, None
    rows, cols, near = fp
    hit = near & np.isin(grid.status(grid.seconds[rows, cols]), statuses)
    if not hit.any():
        return 0.0, None
    centre = grid.cell_centres(rows, cols, *np.nonzero(hit)).mean(axis=0)
    return float(hit.sum() * grid.cell_area_m2), centre


def footprint_weak_cells(grid: CoverageGrid, ins: Insertion) -> tuple[float, np.ndarray | None]:
    """The missed / under cells of ``ins``'s footprint (``footprint_cells``)."""
    return footprint_cells(grid, ins, (MISSED, UNDER))


class AlarmMonitor:
    """Raises alarms into the store for each new insertion of a block's grid."""

    def __init__(self, store):
        self.store = store
        self.near_by_machine: dict[tuple[str, str], list[Insertion]] = {}

    def check(self, grid: CoverageGrid, block_id: str, row: dict, ins: Insertion) -> list[dict]:
        """Alarms for the stored insertion ``row`` (already added to ``grid`` as ``ins``)."""
        r = grid.rules
        lo, hi = r.dwell_window_s
        m, mid, t = row["machine"], row["message_id"], row["end_s"]
        centre = tuple(ins.rods_xy_m.mean(axis=0))
        raised = []

        def raise_(kind: str, message: str, xy, cause: str = mid) -> None:
            a = self.store.add_alarm(f"{kind}:{cause}", block_id, m, kind, t, message, xy)
            if a is not None:
                raised.append(a)

        if ins.dwell_s > hi:
            raise_("dwell_long", f"{m}: dwell {ins.dwell_s:.0f} s, above {hi:.0f} s", centre)
        elif ins.dwell_s < lo:
            raise_("dwell_short", f"{m}: dwell {ins.dwell_s:.0f} s, below {lo:.0f} s", centre)
        if ins.dwell_s <= hi:  # over-vibration built up across insertions
            area, at = footprint_cells(grid, ins, (OVER,))
            if area >= MIN_SPOT_M2:
                raise_(
                    "over_vibrated",
                    f"{area:.2f} m² over-vibrated at ({at[0]:.1f}, {at[1]:.1f}) m: overlapping "
                    f"insertions add up to more than {r.cell_max_s:.0f} s",
                    tuple(at),
                )
        if not ins.depth_ok.all():
            n = int((~ins.depth_ok).sum())
            raise_("shallow", f"{m}: {n} rod(s) did not reach the previous layer", centre)
        # the machine's insertions it has not left yet: checked once it is LEAVE_M away
        pending = self.near_by_machine.setdefault((block_id, m), [])
        here = ins.rods_xy_m.mean(axis=0)
        for prev in list(pending):
            if float(np.linalg.norm(here - prev.rods_xy_m.mean(axis=0))) <= LEAVE_M:
                continue
            pending.remove(prev)
            area, at = footprint_weak_cells(grid, prev)
            if area >= MIN_SPOT_M2:
                raise_(
                    "left_under",
                    f"{m} left {area:.2f} m² under-vibrated at ({at[0]:.1f}, {at[1]:.1f}) m",
                    tuple(at),
                    cause=prev.id,
                )
        pending.append(ins)
        return raised
