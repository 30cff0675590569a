"""The server's tables and their migrations (SQLAlchemy Core, SQLite and PostgreSQL).

Tables: vehicles (token digests), blocks (outline, layer, elevation, creation time),
insertions and telemetry (unique ``message_id``; ``digest`` of the content, so a resend
with other content is told from a true resend), rejections (counted by reason), and the
site records of ``site_records`` (operators, alarms, commands).  Versions are applied in
order by ``Store.migrate`` and recorded in ``schema_version``; a released version is never
edited, a change is a new version.
"""

from __future__ import annotations

import hashlib
import hmac
from collections.abc import Callable

from sqlalchemy import (
    JSON,
    BigInteger,
    Boolean,
    Column,
    Float,
    Integer,
    String,
    Table,
    inspect,
    text,
)

from vibrack.server.sessions import login_failures, sessions
from vibrack.server.site_records import alarms, commands, metadata, operators, secret_hash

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
    Column("created_s", Float, nullable=True),  # null: made before blocks kept it
)
insertions = Table(
    "insertions",
    metadata,
    Column("id", Integer, primary_key=True, autoincrement=True),
    Column("message_id", String(96), unique=True, nullable=False),
    Column("machine", String(64), nullable=False, index=True),
    Column("seq", BigInteger, nullable=False),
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
    Column("digest", String(64), nullable=True),  # of the content: a resend must match it
    # why it is kept out of coverage and maps (``IngestPolicy.outside_block = "flag"``)
    Column("flag", String(256), nullable=True),
)
telemetry = Table(
    "telemetry",
    metadata,
    Column("id", Integer, primary_key=True, autoincrement=True),
    Column("message_id", String(96), unique=True, nullable=False),
    Column("machine", String(64), nullable=False, index=True),
    Column("t_s", Float, nullable=False, index=True),
    Column("body", JSON, nullable=False),
    Column("digest", String(64), nullable=True),
)
rejections = Table(
    "rejections",
    metadata,
    Column("reason", String(64), primary_key=True),
    Column("count", Integer, nullable=False, default=0),
)


def _add_column(conn, table: str, column: str, kind: str) -> None:
    """Add a column unless the table has it (made by a release that already knew it)."""
    if column not in {c["name"] for c in inspect(conn).get_columns(table)}:
        conn.execute(text(f"ALTER TABLE {table} ADD COLUMN {column} {kind}"))


def _add_columns(conn) -> None:
    """Version 3: content digests (conflicting resends), blocks' creation times, 64-bit
    sequence numbers.  Tables made by this release already have them (``create``)."""
    have = {t: {c["name"] for c in inspect(conn).get_columns(t)} for t in ("insertions",
            "telemetry", "blocks")}  # fmt: skip
    for table, column, kind in (
        ("insertions", "digest", "VARCHAR(64)"),
        ("telemetry", "digest", "VARCHAR(64)"),
        ("blocks", "created_s", "FLOAT"),
    ):
        if column not in have[table]:
            conn.execute(text(f"ALTER TABLE {table} ADD COLUMN {column} {kind}"))
    if conn.dialect.name == "postgresql":  # SQLite's INTEGER is 64-bit already
        conn.execute(text("ALTER TABLE insertions ALTER COLUMN seq TYPE BIGINT"))


#: version -> tables it introduced, or a step to run (applied in order; never edit a
#: released version)
MIGRATIONS: dict[int, tuple[Table, ...] | Callable] = {
    1: (vehicles, blocks, insertions, telemetry, rejections),
    2: (operators, alarms, commands),
    3: _add_columns,
    4: (sessions, login_failures),
    5: lambda conn: _add_column(conn, "operators", "role", "VARCHAR(16)"),
    6: lambda conn: _add_column(conn, "insertions", "flag", "VARCHAR(256)"),
}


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
