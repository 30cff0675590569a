"""Storage through SQLAlchemy 2: SQLite (WAL) embedded by default, PostgreSQL by URL.

Tables: vehicles (token hashes), blocks (outline, layer, elevation), insertions and
telemetry (unique ``message_id``: a resend is recognised and ignored), rejections
(counted by reason).  Schema versions are applied in order by :func:`migrate`
(``schema_version`` records the last), so a database made by an older release is
brought up to date on start.  Tokens are shown once, when made, and stored as salted
keyed hashes (:func:`token_digest`).
"""

from __future__ import annotations

import hashlib
import hmac
import json
import secrets
import time
from dataclasses import dataclass

from sqlalchemy import (
    JSON,
    Boolean,
    Column,
    Float,
    Integer,
    String,
    Table,
    create_engine,
    event,
    func,
    insert,
    select,
    update,
)
from sqlalchemy.exc import IntegrityError

from vibrack.errors import VibrackError
from vibrack.server.messages import InsertionMessage, Telemetry
from vibrack.server.site_records import (
    SiteRecords,
    alarms,
    commands,
    metadata,
    operators,
    secret_hash,
)

schema_version = Table("schema_version", metadata, Column("version", Integer, primary_key=True))
vehicles = Table(
    "vehicles",
    metadata,
    Column("name", String(64), primary_key=True),
    Column("token_salt", String(64), nullable=False),
    Column("token_hash", String(128), nullable=False),
    Column("revoked", Boolean, nullable=False, default=False),
    Column("created_s", Float, nullable=False),
)
blocks = Table(
    "blocks",
    metadata,
    Column("id", String(64), primary_key=True),
    Column("name", String(128), nullable=False),
    Column("outline_xy_m", JSON, nullable=False),
    Column("layer", Integer, nullable=False, default=1),
    Column("elevation_m", Float, nullable=True),
    Column("cell_m", Float, nullable=False, default=0.05),
    Column("origin_lonlat", JSON, nullable=True),  # WGS-84 of plan (0, 0), for GeoJSON
)
insertions = Table(
    "insertions",
    metadata,
    Column("id", Integer, primary_key=True, autoincrement=True),
    Column("message_id", String(96), unique=True, nullable=False),
    Column("machine", String(64), nullable=False, index=True),
    Column("seq", Integer, nullable=False),
    Column("block_id", String(64), nullable=False, index=True),
    Column("start_s", Float, nullable=False, index=True),
    Column("end_s", Float, nullable=False),
    Column("dwell_s", Float, nullable=False),
    Column("rods_xy_m", JSON, nullable=False),
    Column("depth_ok", JSON, nullable=False),
    Column("max_depth_m", Float, nullable=False),
    Column("rack_angle_deg", Float, nullable=True),
    Column("angle_quality", Float, nullable=True),
    Column("received_s", Float, nullable=False),
)
telemetry = Table(
    "telemetry",
    metadata,
    Column("id", Integer, primary_key=True, autoincrement=True),
    Column("message_id", String(96), unique=True, nullable=False),
    Column("machine", String(64), nullable=False, index=True),
    Column("t_s", Float, nullable=False, index=True),
    Column("body", JSON, nullable=False),
)
rejections = Table(
    "rejections",
    metadata,
    Column("reason", String(64), primary_key=True),
    Column("count", Integer, nullable=False, default=0),
)

#: version -> tables it introduced (applied in order; never edit a released version)
MIGRATIONS: dict[int, tuple[Table, ...]] = {
    1: (vehicles, blocks, insertions, telemetry, rejections),
    2: (operators, alarms, commands),
}


@dataclass(frozen=True)
class StoreCounts:
    insertions: int
    telemetry: int
    rejected: dict[str, int]


def token_digest(token: str, salt: str, stored: str = "") -> str:
    """What is stored of a vehicle token: HMAC-SHA256 with a per-vehicle salt.

    Tokens are 256-bit random secrets, so a fast keyed hash is as safe as a slow one
    (slow hashes protect guessable passwords; operators' passwords keep scrypt) and a
    fleet reconnecting at once does not stall ingest on 100 scrypt checks.  Given the
    ``stored`` hash it is checked against, one by an earlier release (scrypt, without
    the prefix) is recomputed as scrypt."""
    if stored and not stored.startswith("sha256$"):
        return secret_hash(token, salt)
    return "sha256$" + hmac.new(bytes.fromhex(salt), token.encode(), hashlib.sha256).hexdigest()


class Store(SiteRecords):
    """The server's database.

    Args:
        url: SQLAlchemy URL; default an SQLite file ``vibrack.db`` (WAL mode).
    """

    def __init__(self, url: str = "sqlite:///vibrack.db"):
        self.url = url
        self._verified: dict[str, str] = {}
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
                for table in MIGRATIONS[version]:
                    table.create(conn, checkfirst=True)
                conn.execute(insert(schema_version).values(version=version))
                current = version
        return current

    # ------------------------------------------------------------------ vehicles
    def add_vehicle(self, name: str) -> str:
        """Register a vehicle; returns its token ``<name>.<secret>`` (shown once; only its
        salted digest is kept)."""
        token = f"{name}.{secrets.token_urlsafe(32)}"
        salt = secrets.token_hex(16)
        with self.engine.begin() as conn:
            conn.execute(
                insert(vehicles).values(
                    name=name,
                    token_salt=salt,
                    token_hash=token_digest(token, salt),
                    revoked=False,
                    created_s=time.time(),
                )
            )
        return token

    def vehicle_for_token(self, token: str) -> str | None:
        """The vehicle a valid, unrevoked token belongs to.

        The token names its vehicle (``<name>.<secret>``), so one digest is checked,
        and a verified token is remembered (by its SHA-256) until it is revoked."""
        digest = hashlib.sha256(token.encode()).hexdigest()
        if digest in self._verified:
            return self._verified[digest]
        name = token.split(".", 1)[0]
        with self.engine.connect() as conn:
            row = conn.execute(
                select(vehicles).where(vehicles.c.name == name, vehicles.c.revoked.is_(False))
            ).first()
        if row is None or not hmac.compare_digest(
            token_digest(token, row.token_salt, stored=row.token_hash), row.token_hash
        ):
            return None
        self._verified[digest] = name
        return name

    def revoke(self, name: str) -> bool:
        self._verified = {d: n for d, n in self._verified.items() if n != name}
        with self.engine.begin() as conn:
            return (
                conn.execute(
                    update(vehicles).where(vehicles.c.name == name).values(revoked=True)
                ).rowcount
                > 0
            )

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
    ) -> None:
        """A pour block: outline (plan metres), layer, elevation, raster cell, and the
        WGS-84 lon / lat of plan (0, 0) when the site grid is tied to it."""
        with self.engine.begin() as conn:
            conn.execute(
                insert(blocks).values(
                    id=block_id,
                    name=name,
                    outline_xy_m=[list(map(float, p)) for p in outline_xy_m],
                    layer=layer,
                    elevation_m=elevation_m,
                    cell_m=cell_m,
                    origin_lonlat=list(origin_lonlat) if origin_lonlat else None,
                )
            )

    def blocks(self) -> list[dict]:
        with self.engine.connect() as conn:
            rows = [dict(r._mapping) for r in conn.execute(select(blocks).order_by(blocks.c.id))]
        self._blocks_cache = rows
        return rows

    def has_block(self, block_id: str) -> bool:
        """Whether the block exists (cached; re-read when an id is not known yet, so a
        block added by another process is found)."""
        if self._blocks_cache is not None and any(b["id"] == block_id for b in self._blocks_cache):
            return True
        return any(b["id"] == block_id for b in self.blocks())

    # ------------------------------------------------------------------ messages
    def add_insertion(self, msg: InsertionMessage) -> bool:
        """Store an insertion; False if this message id was stored before (a resend)."""
        return msg.message_id in self.add_batch([msg])

    def add_telemetry(self, msg: Telemetry) -> bool:
        """Store a telemetry message; False if it was stored before."""
        return msg.message_id in self.add_batch([msg])

    def add_batch(self, msgs: list[InsertionMessage | Telemetry]) -> set[str]:
        """Store many messages in one transaction (the MQTT ingest's batches: one commit
        per batch, not per message); returns the ids that were new.  A resend, in this
        batch or stored before, is skipped by ``ON CONFLICT DO NOTHING`` on message_id."""
        now = time.time()
        ins_rows, tel_rows, seen = [], [], set()
        for msg in msgs:
            if msg.message_id in seen:
                continue
            seen.add(msg.message_id)
            if isinstance(msg, InsertionMessage):
                values = msg.model_dump()
                values["rods_xy_m"] = [list(p) for p in msg.rods_xy_m]
                values["received_s"] = now
                ins_rows.append(values)
            else:
                body = json.loads(msg.model_dump_json())
                tel_rows.append(
                    {
                        "message_id": msg.message_id,
                        "machine": msg.machine,
                        "t_s": msg.t_s,
                        "body": body,
                    }
                )
        with self.engine.begin() as conn:
            new_ins = self._insert_new(conn, insertions, ins_rows)
            new_tel = self._insert_new(conn, telemetry, tel_rows)
        for row in ins_rows:
            if row["message_id"] in new_ins:
                self._notify("insertion", row)
        for row in tel_rows:
            if row["message_id"] in new_tel:
                self._notify("telemetry", row["body"])
        return new_ins | new_tel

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
