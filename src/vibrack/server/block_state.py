"""The server's working state per pour block: coverage grids kept up to date from the
store, the alarms they raise, and the live feed they publish to.

The store calls :meth:`SiteState.on_stored` after each new row (from an HTTP handler
or the MQTT thread).  An insertion is put on its block's grid (incrementally), checked
for alarms (one stored flagged, outside its block, only raises its ``outside_block``
alarm: it is on no grid), and published with its status (and the block's KPIs, at most
once a second: they cost O(n log n)).  :meth:`SiteState.grid` first reads the rows stored after the
last one it read (by row id), so a restart or another ingest worker's rows are caught
up.  One lock serialises the grids: an insertion touches ~2 000 cells, so holding it is
short.
"""

from __future__ import annotations

import threading
import time

from fastapi import HTTPException

from vibrack.server.alarms import AlarmMonitor
from vibrack.server.coverage import CoverageGrid, Insertion, insertion_status
from vibrack.server.ingest_rules import outside_alarm
from vibrack.server.live import LiveFeed


def as_insertion(row: dict) -> Insertion:
    return Insertion(
        row["message_id"], row["rods_xy_m"], row["dwell_s"], row["depth_ok"], row["start_s"]
    )


#: the status of an insertion stored flagged (outside its block): on no map, in no KPI
FLAGGED = "flagged"


def row_status(row: dict, rules) -> str:
    """A stored insertion's marker status (``coverage.insertion_status``), or
    ``FLAGGED`` for one stored flagged."""
    return FLAGGED if row.get("flag") else insertion_status(as_insertion(row), rules)


class SiteState:
    """Grids, alarms and live feed over one store."""

    def __init__(self, store, feed: LiveFeed | None = None):
        self.store = store
        self.feed = feed or LiveFeed()
        self.alarms = AlarmMonitor(store)
        self.grids: dict[str, CoverageGrid] = {}
        self.seen: dict[str, set[str]] = {}
        self.last_row_id: dict[str, int] = {}  # store rows up to this id are on the grid
        self._kpis_published_s: dict[str, float] = {}
        self._lock = threading.RLock()
        store.listeners.append(self.on_stored)

    def grid(self, block_id: str) -> CoverageGrid:
        """The block's grid, caught up with the store (404 for an unknown block)."""
        with self._lock:
            self._catch_up(block_id)
            return self.grids[block_id]

    def _catch_up(self, block_id: str) -> list[dict]:
        if block_id not in self.grids:
            block = next((b for b in self.store.blocks() if b["id"] == block_id), None)
            if block is None:
                raise HTTPException(404, f"no block {block_id!r}; list them at /api/v1/blocks")
            self.grids[block_id] = CoverageGrid(block["outline_xy_m"], cell_m=block["cell_m"])
            self.seen[block_id] = set()
            self.last_row_id[block_id] = 0
        added = []
        # only the rows stored since the last catch-up (by row id): O(new), not O(block)
        rows = self.store.insertions(block_id, after_row_id=self.last_row_id[block_id])
        for row in rows:
            self.last_row_id[block_id] = max(self.last_row_id[block_id], row["id"])
            added += self._add(block_id, row)
        return added

    def _add(self, block_id: str, row: dict) -> list[dict]:
        g, seen = self.grids[block_id], self.seen[block_id]
        if row["message_id"] in seen:
            return []
        seen.add(row["message_id"])
        ins = as_insertion(row)
        if row.get("flag"):  # outside the block: alarmed and listed, not on the grid
            outside_alarm(self.store, row, row["flag"], stored=True)
        else:
            g.add(ins)
            self.alarms.check(g, block_id, row, ins)
        return [row]

    def on_stored(self, kind: str, row: dict) -> None:
        if kind != "insertion":
            self.feed.publish(kind, row)
            return
        block_id = row["block_id"]
        with self._lock:
            # this process stored it: add it directly (other processes' rows are caught
            # up by row id on the next grid() call)
            new = self._catch_up(block_id) if block_id not in self.grids else []
            new += self._add(block_id, row)
            for new_row in new:
                g = self.grids[block_id]
                # KPIs cost O(n log n) (spacing): at most once a second per block
                now = time.monotonic()
                kpis = None
                if now - self._kpis_published_s.get(block_id, -1e9) >= 1.0:
                    self._kpis_published_s[block_id] = now
                    kpis = g.kpis()
                self.feed.publish(
                    "insertion",
                    {
                        "message_id": new_row["message_id"],
                        "machine": new_row["machine"],
                        "block_id": block_id,
                        "start_s": new_row["start_s"],
                        "end_s": new_row["end_s"],
                        "dwell_s": new_row["dwell_s"],
                        "rods_xy_m": [list(map(float, p)) for p in new_row["rods_xy_m"]],
                        "rack_angle_deg": new_row.get("rack_angle_deg"),
                        "status": row_status(new_row, g.rules),
                        "kpis": kpis,  # None when throttled
                    },
                )
