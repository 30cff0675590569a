"""What leaves the server for other tools: CSV of a block's insertions and KPIs, and a
backup of the whole store.

CSV: one header row, comma-separated, times as ISO 8601 UTC and seconds since the epoch,
lengths in metres, angles in degrees (``vibrack export``; ``GET
/api/v1/blocks/{id}/insertions.csv`` and ``…/kpis.csv``).

Backup (``vibrack backup``): SQLite through its online backup API (a consistent copy
while the server runs); PostgreSQL through ``pg_dump`` in its custom format.  Restore:
SQLite, stop the server and copy the file back (``--db sqlite:///FILE``); PostgreSQL,
``pg_restore --clean --dbname URL FILE``.
"""

from __future__ import annotations

import csv
import io
import shutil
import sqlite3
import subprocess
from datetime import UTC, datetime
from pathlib import Path

from sqlalchemy.engine import make_url

from vibrack.errors import VibrackError
from vibrack.server.block_state import row_status

INSERTION_COLUMNS = (
    "message_id", "machine", "block_id", "start_utc", "start_s", "end_s", "dwell_s", "rods",
    "rods_xy_m", "all_deep_enough", "max_depth_m", "rack_angle_deg", "angle_quality", "status", "flag",
)  # fmt: skip


def _utc(t_s: float) -> str:
    return datetime.fromtimestamp(t_s, UTC).isoformat(timespec="seconds")


def insertions_csv(store, grid, block_id: str) -> str:
    """The block's insertions in time order, each with its status under the block's rules
    (``flagged``: stored outside the block, counted in no KPI; ``flag`` says why)."""
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(INSERTION_COLUMNS)
    for r in store.insertions(block_id):
        rods = r["rods_xy_m"]
        w.writerow(
            [
                r["message_id"], r["machine"], r["block_id"], _utc(r["start_s"]),
                f"{r['start_s']:.3f}", f"{r['end_s']:.3f}", f"{r['dwell_s']:.2f}", len(rods),
                ";".join(f"{x:.3f} {y:.3f}" for x, y in rods), all(r["depth_ok"]),
                f"{r['max_depth_m']:.3f}",
                "" if r["rack_angle_deg"] is None else f"{r['rack_angle_deg']:.2f}",
                "" if r["angle_quality"] is None else f"{r['angle_quality']:.3f}",
                row_status(r, grid.rules), r.get("flag") or "",
            ]
        )  # fmt: skip
    return out.getvalue()


def kpis_csv(grid, block_id: str) -> str:
    """``block_id,kpi,value`` rows of the block's KPIs now (empty value: undefined)."""
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(("block_id", "kpi", "value"))
    for key, value in grid.kpis().items():
        w.writerow((block_id, key, "" if value is None else value))
    return out.getvalue()


def backup(url: str, out: Path) -> Path:
    """A consistent copy of the store at ``url`` in ``out`` (see the module text).

    Raises:
        VibrackError: ``invalid_input`` for another database or a missing ``pg_dump``;
            ``backup_failed`` with pg_dump's first line of error."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    u = make_url(url)
    if u.get_backend_name() == "sqlite":
        if not u.database or u.database == ":memory:":
            raise VibrackError("invalid_input", f"{url}: an in-memory database has no backup")
        src = sqlite3.connect(f"file:{u.database}?mode=ro", uri=True)
        dst = sqlite3.connect(str(out))
        with dst:
            src.backup(dst)
        src.close()
        dst.close()
        return out
    if u.get_backend_name() == "postgresql":
        pg_dump = shutil.which("pg_dump")
        if pg_dump is None:
            raise VibrackError(
                "invalid_input", "pg_dump not found: install PostgreSQL's client tools"
            )
        plain = u.set(drivername="postgresql").render_as_string(hide_password=False)
        proc = subprocess.run(
            [pg_dump, "--format=custom", f"--file={out}", plain], capture_output=True, text=True
        )
        if proc.returncode != 0:
            first = (proc.stderr.strip().splitlines() or ["pg_dump failed"])[0]
            raise VibrackError("backup_failed", f"pg_dump: {first}")
        return out
    raise VibrackError("invalid_input", f"{url}: back up SQLite or PostgreSQL stores only")
