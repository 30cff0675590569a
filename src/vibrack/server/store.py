"""Storage through SQLAlchemy 2: SQLite (WAL) embedded by default, PostgreSQL by URL.

The tables and their migrations are ``vibrack.server.schema``; a database made by an
older release is brought up to date on start (:meth:`Store.migrate`).  A resent message
(same ``message_id``) is recognised and ignored, one with other content (its
``digest``) is a conflict.  Tokens are shown once, when made, and stored as salted keyed
hashes (``schema.token_digest``).
"""

from __future__ import annotations

import hashlib
import json
import re
import time
from dataclasses import dataclass, field

from sqlalchemy import Table, create_engine, event, func, insert, select, update
from sqlalchemy.exc import IntegrityError

from vibrack.errors import VibrackError
from vibrack.server.messages import SLUG, InsertionMessage, Telemetry
from vibrack.server.schema import (  # noqa: F401  (the store's tables, as callers name them)
    MIGRATIONS,
    blocks,
    insertions,
    metadata,
    rejections,
    schema_version,
    telemetry,
    token_digest,
    vehicles,
)
from vibrack.server.sessions import OperatorSessions
from vibrack.server.site_records import SiteRecords
from vibrack.server.vehicles import REVOCATION_CHECK_S, VehicleTokens  # noqa: F401


@dataclass(frozen=True)
class StoredBatch:
    """What became of a batch of messages: ids stored now, ids stored before with the
    same content (resends), ids stored before with other content (conflicts, refused)."""

    new: set[str] = field(default_factory=set)
    duplicates: set[str] = field(default_factory=set)
    conflicts: set[str] = field(default_factory=set)


def content_digest(body: dict) -> str:
    """SHA-256 of a message's content (its JSON-mode dump) as canonical JSON (sorted keys)."""
    text = json.dumps(body, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


@dataclass(frozen=True)
class StoreCounts:
    insertions: int
    telemetry: int
    rejected: dict[str, int]


class Store(SiteRecords, OperatorSessions, VehicleTokens):
    """The server's database.

    Args:
        url: SQLAlchemy URL; default an SQLite file ``vibrack.db`` (WAL mode).
    """

    def __init__(self, url: str = "sqlite:///vibrack.db"):
        self.url = url
        self._verified: dict[str, tuple[str, str]] = {}  # VehicleTokens' caches
        self._roster: tuple[float, dict[str, str]] = (-float("inf"), {})
        #: called as fn(kind, row) after a new insertion / telemetry / alarm is stored
        #: (from whichever thread stored it: HTTP handler or MQTT ingest)
        self.listeners: list = []
        self._blocks_cache: list[dict] | None = None
        self.engine = create_engine(url, future=True, pool_pre_ping=True)
        if self.engine.dialect.name not in ("sqlite", "postgresql"):
            raise VibrackError(
                "invalid_input",
                f"{url.split(':', 1)[0]}: the store runs on SQLite or PostgreSQL "
                "(sqlite:///FILE or postgresql+psycopg://USER@HOST/DB)",
            )
        if self.engine.dialect.name == "sqlite":

            @event.listens_for(self.engine, "connect")
            def _sqlite_pragmas(conn, _record):  # WAL: readers never block the writer
                cur = conn.cursor()
                cur.execute("PRAGMA journal_mode=WAL")
                cur.execute("PRAGMA synchronous=NORMAL")
                cur.execute("PRAGMA busy_timeout=5000")
                cur.close()

        self.migrate()

    def migrate(self) -> int:
        """Bring the schema to the latest version; returns it."""
        schema_version.create(self.engine, checkfirst=True)
        with self.engine.begin() as conn:
            current = conn.execute(select(func.max(schema_version.c.version))).scalar() or 0
            for version in sorted(v for v in MIGRATIONS if v > current):
                step = MIGRATIONS[version]
                if callable(step):
                    step(conn)
                else:
                    for table in step:
                        table.create(conn, checkfirst=True)
                conn.execute(insert(schema_version).values(version=version))
                current = version
        return current

    # ------------------------------------------------------------------ vehicles
    # -------------------------------------------------------------------- blocks
    def add_block(
        self,
        block_id: str,
        name: str,
        outline_xy_m,
        layer: int = 1,
        elevation_m: float | None = None,
        cell_m: float = 0.05,
        origin_lonlat: tuple[float, float] | None = None,
        created_s: float | None = None,
    ) -> None:
        """A pour block: outline (plan metres), layer, elevation, raster cell, and the
        WGS-84 lon / lat of plan (0, 0) when the site grid is tied to it; ``created_s``
        when the block was set out (default: now; insertions ending before it are refused).

        Raises:
            VibrackError: ``invalid_input`` for an id that is not a slug or an outline
                that is not a simple polygon (``block_outline``); ``exists`` for an id
                used before."""
        from vibrack.server.ingest_rules import block_outline

        if not re.fullmatch(SLUG, block_id or ""):
            raise VibrackError(
                "invalid_input",
                f"block id {block_id!r}: use 1-64 letters, digits, '.', '_' or '-'",
            )
        ring = block_outline(outline_xy_m)
        try:
            with self.engine.begin() as conn:
                conn.execute(
                    insert(blocks).values(
                        id=block_id,
                        name=name,
                        outline_xy_m=ring,
                        layer=layer,
                        elevation_m=elevation_m,
                        cell_m=cell_m,
                        origin_lonlat=list(origin_lonlat) if origin_lonlat else None,
                        created_s=time.time() if created_s is None else created_s,
                    )
                )
        except IntegrityError:
            raise VibrackError("exists", f"block {block_id!r} exists already") from None
        self._blocks_cache = None

    def remove_block(self, block_id: str, with_data: bool = False) -> int:
        """Remove a block; returns how many of its insertions went with it.

        Raises:
            VibrackError: ``not_found``; ``has_data`` when it has insertions and not
                ``with_data`` (a block's record is the site's evidence: remove it on purpose)."""
        from sqlalchemy import delete

        with self.engine.begin() as conn:
            if conn.execute(select(blocks.c.id).where(blocks.c.id == block_id)).first() is None:
                raise VibrackError("not_found", f"no block {block_id!r} (vibrack blocks list)")
            n = conn.execute(
                select(func.count())
                .select_from(insertions)
                .where(insertions.c.block_id == block_id)
            ).scalar()
            if n and not with_data:
                raise VibrackError(
                    "has_data",
                    f"block {block_id!r} has {n} insertions: back up first (vibrack backup), "
                    "then remove it with --with-data",
                )
            conn.execute(delete(insertions).where(insertions.c.block_id == block_id))
            conn.execute(delete(blocks).where(blocks.c.id == block_id))
        self._blocks_cache = None
        return int(n)

    def blocks(self) -> list[dict]:
        with self.engine.connect() as conn:
            rows = [dict(r._mapping) for r in conn.execute(select(blocks).order_by(blocks.c.id))]
        self._blocks_cache = rows
        return rows

    def has_block(self, block_id: str) -> bool:
        """Whether the block exists (cached; re-read when an id is not known yet, so a
        block added by another process is found)."""
        return self.block(block_id) is not None

    def block(self, block_id: str) -> dict | None:
        """The block's row, or None (cached as ``has_block``)."""
        for rows in (self._blocks_cache or [], None):
            rows = self.blocks() if rows is None else rows
            found = next((b for b in rows if b["id"] == block_id), None)
            if found is not None:
                return found
        return None

    # ------------------------------------------------------------------ messages
    def add_insertion(self, msg: InsertionMessage) -> bool:
        """Store an insertion; False if this message id was stored before (a resend)."""
        return msg.message_id in self.add_batch([msg])

    def add_telemetry(self, msg: Telemetry) -> bool:
        """Store a telemetry message; False if it was stored before."""
        return msg.message_id in self.add_batch([msg])

    def add_batch(self, msgs: list[InsertionMessage | Telemetry]) -> set[str]:
        """``store_batch``'s new ids."""
        return self.store_batch(msgs).new

    def store_batch(
        self, msgs: list[InsertionMessage | Telemetry], flags: dict[str, str] | None = None
    ) -> StoredBatch:
        """Store many messages in one transaction (the MQTT ingest's batches: one commit
        per batch, not per message).  A resend, in this batch or stored before, is
        skipped by ``ON CONFLICT DO NOTHING`` on message_id; one whose content differs
        from what was stored under its id (its ``digest``) is a conflict: not stored,
        counted as the rejection ``conflict``, and returned so the sender is told.
        ``flags``: {message_id: why} of insertions stored flagged (``ingest_rules``), kept
        out of coverage; a flag is the server's, not part of the content."""
        flags = flags or {}
        now = time.time()
        rows: dict = {insertions: [], telemetry: []}
        digests: dict[str, str] = {}
        for msg in msgs:
            if msg.message_id in digests:
                continue
            body = msg.model_dump(mode="json")  # once: the digest and the row come from it
            digest = digests[msg.message_id] = content_digest(body)
            if isinstance(msg, InsertionMessage):
                values = {k: v for k, v in body.items() if k != "outbox_id"}
                rows[insertions].append(
                    {**values, "received_s": now, "digest": digest,
                     "flag": flags.get(msg.message_id)}
                )  # fmt: skip
            else:
                rows[telemetry].append(
                    {"message_id": msg.message_id, "machine": msg.machine, "t_s": msg.t_s,
                     "body": body, "digest": digest}
                )  # fmt: skip
        new, stored = set(), {}
        with self.engine.begin() as conn:
            for table, table_rows in rows.items():
                fresh = self._insert_new(conn, table, table_rows)
                new |= fresh
                old = sorted({r["message_id"] for r in table_rows} - fresh)
                if old:  # stored before: with the same content?
                    q = select(table.c.message_id, table.c.digest).where(
                        table.c.message_id.in_(old)
                    )
                    stored.update({r[0]: r[1] for r in conn.execute(q)})
        old = set(digests) - new
        # a row stored before digests were kept (null) is taken as the same content
        conflicts = {m for m in old if stored.get(m) not in (None, digests[m])}
        for _ in conflicts:
            self.count_rejection("conflict")
        for row in rows[insertions]:
            if row["message_id"] in new:
                self._notify("insertion", row)
        for row in rows[telemetry]:
            if row["message_id"] in new:
                self._notify("telemetry", row["body"])
        return StoredBatch(new, old - conflicts, conflicts)

    def _insert_new(self, conn, table: Table, rows: list[dict]) -> set[str]:
        if not rows:
            return set()
        if self.engine.dialect.name == "postgresql":
            from sqlalchemy.dialects.postgresql import insert as dialect_insert
        else:  # sqlite (the constructor refuses other databases)
            from sqlalchemy.dialects.sqlite import insert as dialect_insert
        stmt = (
            dialect_insert(table)
            .on_conflict_do_nothing(index_elements=["message_id"])
            .returning(table.c.message_id)
        )
        return {r[0] for r in conn.execute(stmt, rows)}

    def _notify(self, kind: str, row: dict) -> None:
        for fn in list(self.listeners):
            fn(kind, row)

    def count_rejection(self, reason: str) -> None:
        reason = reason[:64]
        with self.engine.begin() as conn:
            if (
                conn.execute(
                    update(rejections)
                    .where(rejections.c.reason == reason)
                    .values(count=rejections.c.count + 1)
                ).rowcount
                == 0
            ):
                try:
                    with conn.begin_nested():
                        conn.execute(insert(rejections).values(reason=reason, count=1))
                except IntegrityError:  # a concurrent first rejection of the same reason
                    conn.execute(
                        update(rejections)
                        .where(rejections.c.reason == reason)
                        .values(count=rejections.c.count + 1)
                    )

    def insertions(self, block_id: str | None = None, after_row_id: int = 0) -> list[dict]:
        """Insertions in time order (out-of-order arrivals placed by their start); with
        ``after_row_id`` only rows stored after that row (``id``: the store's order)."""
        q = select(insertions).order_by(insertions.c.start_s, insertions.c.message_id)
        if block_id is not None:
            q = q.where(insertions.c.block_id == block_id)
        if after_row_id:
            q = q.where(insertions.c.id > after_row_id)
        with self.engine.connect() as conn:
            return [dict(r._mapping) for r in conn.execute(q)]

    def last_block_of(self, machine: str) -> str | None:
        """The block of the machine's latest insertion (None: it made none)."""
        q = (
            select(insertions.c.block_id)
            .where(insertions.c.machine == machine)
            .order_by(insertions.c.end_s.desc())
            .limit(1)
        )
        with self.engine.connect() as conn:
            return conn.execute(q).scalar()

    def rack_angles(self, t0_s: float) -> dict[str, list[list[float]]]:
        """{machine: [[t_s, rack_angle_deg], ...]} of the telemetry since ``t0_s`` with an
        angle, in time order (the dashboard's angle chart)."""
        q = (
            select(telemetry.c.machine, telemetry.c.t_s, telemetry.c.body)
            .where(telemetry.c.t_s >= t0_s)
            .order_by(telemetry.c.t_s)
        )
        out: dict[str, list[list[float]]] = {}
        with self.engine.connect() as conn:
            for machine, t, body in conn.execute(q):
                angle = (body or {}).get("rack_angle_deg")
                if angle is not None:
                    out.setdefault(machine, []).append([t, angle])
        return out

    def telemetry(self, machine: str, t0_s: float = 0.0, t1_s: float = float("inf")) -> list[dict]:
        """A machine's telemetry with t0 <= t_s < t1, in time order (rows: t_s, body)."""
        q = select(telemetry.c.t_s, telemetry.c.body).where(
            telemetry.c.machine == machine, telemetry.c.t_s >= t0_s
        )
        if t1_s != float("inf"):
            q = q.where(telemetry.c.t_s < t1_s)
        with self.engine.connect() as conn:
            return [dict(r._mapping) for r in conn.execute(q.order_by(telemetry.c.t_s))]

    def counts(self) -> StoreCounts:
        with self.engine.connect() as conn:
            n_ins = conn.execute(select(func.count()).select_from(insertions)).scalar()
            n_tel = conn.execute(select(func.count()).select_from(telemetry)).scalar()
            rej = {r.reason: r.count for r in conn.execute(select(rejections))}
        return StoreCounts(int(n_ins), int(n_tel), rej)

    def close(self) -> None:
        self.engine.dispose()
