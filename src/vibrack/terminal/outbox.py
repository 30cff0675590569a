"""The terminal's on-disk outbox: every message is kept until the server acknowledged it,
or refused it for good and said why.

SQLite (WAL, synchronous FULL) holds the messages in sequence order.  The outbox has an
identity of its own, a random 128-bit hex ``outbox_id`` made with the file and kept in
it, and each message's id is ``<machine>:<outbox_id>:<seq>``: the server ignores a
resend (same id), and a terminal started on a fresh outbox (a new file, a replaced
disk) numbers from 1 again under a new identity instead of colliding with its old
messages.  A crash or a power cut loses nothing that :meth:`Outbox.put` returned from:
the insert is committed first.

A message the server refuses for good (its content is wrong, not the link: HTTP 409 /
413 / 422 / 403, or a ``rejected`` entry on the MQTT acks topic) becomes a *dead letter*:
kept with the reason, no longer sent, never blocking the messages behind it, and shown
by ``vibrack terminal --status`` and counted in the terminal's telemetry.

The default file is per machine in the user's data folder (``default_outbox_path``), not
the working directory, so a terminal started from another folder finds its outbox.
"""

from __future__ import annotations

import json
import os
import sqlite3
import threading
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

SCHEMA = """
CREATE TABLE IF NOT EXISTS outbox (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    message_id TEXT UNIQUE NOT NULL,
    kind TEXT NOT NULL,
    body TEXT NOT NULL,
    created_s REAL NOT NULL,
    attempts INTEGER NOT NULL DEFAULT 0,
    acked_s REAL
);
CREATE TABLE IF NOT EXISTS outbox_meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
"""
#: columns added to outbox files made before dead letters existed (name, SQL type)
LATER_COLUMNS = (("rejected_s", "REAL"), ("reject_reason", "TEXT"))


def default_outbox_path(machine: str) -> Path:
    """``$VIBRACK_DATA``, else ``$XDG_DATA_HOME/vibrack``, else ``~/.local/share/vibrack``,
    then ``outbox-<machine>.db``."""
    root = os.environ.get("VIBRACK_DATA") or os.path.join(
        os.environ.get("XDG_DATA_HOME") or os.path.expanduser("~/.local/share"), "vibrack"
    )
    return Path(root) / f"outbox-{machine}.db"


@dataclass(frozen=True)
class OutboxMessage:
    seq: int
    message_id: str
    kind: str
    body: dict[str, Any]
    attempts: int


@dataclass(frozen=True)
class DeadLetter:
    message_id: str
    kind: str
    reason: str
    rejected_s: float


class Outbox:
    """Store-and-forward queue of one machine's messages.

    Args:
        path: the SQLite file (created if absent; ``default_outbox_path(machine)`` when None).
        machine: the machine's id.
    """

    def __init__(self, path: str | Path | None, machine: str):
        self.path = Path(path) if path is not None else default_outbox_path(machine)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.machine = machine
        self._lock = threading.Lock()
        self._db = sqlite3.connect(str(self.path), check_same_thread=False, isolation_level=None)
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=FULL")
        self._db.executescript(SCHEMA)
        have = {r[1] for r in self._db.execute("PRAGMA table_info(outbox)")}
        for name, kind in LATER_COLUMNS:
            if name not in have:
                self._db.execute(f"ALTER TABLE outbox ADD COLUMN {name} {kind}")
        self._db.execute(
            "CREATE INDEX IF NOT EXISTS outbox_pending ON outbox (acked_s, rejected_s, seq)"
        )
        self.outbox_id = self._identity()

    def _identity(self) -> str:
        row = self._db.execute("SELECT value FROM outbox_meta WHERE key = 'outbox_id'").fetchone()
        if row is not None:
            return row[0]
        outbox_id = uuid.uuid4().hex
        self._db.execute("BEGIN IMMEDIATE")
        self._db.execute("INSERT INTO outbox_meta VALUES ('outbox_id', ?)", (outbox_id,))
        # a file made before outboxes had an identity: its unsent messages take it on
        for seq, body in self._db.execute(
            "SELECT seq, body FROM outbox WHERE acked_s IS NULL"
        ).fetchall():
            message_id = f"{self.machine}:{outbox_id}:{seq}"
            new = {**json.loads(body), "message_id": message_id, "outbox_id": outbox_id}
            self._db.execute(
                "UPDATE outbox SET message_id = ?, body = ? WHERE seq = ?",
                (message_id, json.dumps(new), seq),
            )
        self._db.execute("COMMIT")
        return outbox_id

    def put(self, kind: str, body: dict[str, Any]) -> str:
        """Queue a message durably; returns its message id (also written into the body)."""
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                row = self._db.execute("SELECT COALESCE(MAX(seq), 0) + 1 FROM outbox").fetchone()
                seq = row[0]
                message_id = f"{self.machine}:{self.outbox_id}:{seq}"
                body = {
                    **body,
                    "message_id": message_id,
                    "machine": self.machine,
                    "outbox_id": self.outbox_id,
                    "seq": seq,
                }
                self._db.execute(
                    "INSERT INTO outbox (seq, message_id, kind, body, created_s) "
                    "VALUES (?, ?, ?, ?, ?)",
                    (seq, message_id, kind, json.dumps(body), time.time()),
                )
                self._db.execute("COMMIT")
            except BaseException:
                self._db.execute("ROLLBACK")
                raise
        return message_id

    def pending(self, limit: int = 100) -> list[OutboxMessage]:
        """Unacknowledged messages that are not dead letters, oldest first."""
        with self._lock:
            rows = self._db.execute(
                "SELECT seq, message_id, kind, body, attempts FROM outbox "
                "WHERE acked_s IS NULL AND rejected_s IS NULL ORDER BY seq LIMIT ?",
                (limit,),
            ).fetchall()
        return [OutboxMessage(r[0], r[1], r[2], json.loads(r[3]), r[4]) for r in rows]

    def mark_attempt(self, message_ids: list[str]) -> None:
        with self._lock:
            self._db.executemany(
                "UPDATE outbox SET attempts = attempts + 1 WHERE message_id = ?",
                [(m,) for m in message_ids],
            )

    def ack(self, message_ids: list[str]) -> None:
        """The server has these: never send them again."""
        now = time.time()
        with self._lock:
            self._db.executemany(
                "UPDATE outbox SET acked_s = ? WHERE message_id = ? AND acked_s IS NULL",
                [(now, m) for m in message_ids],
            )

    def reject(self, message_id: str, reason: str) -> None:
        """The server refused this message for good: keep it as a dead letter with the
        server's reason, and send it no more."""
        with self._lock:
            self._db.execute(
                "UPDATE outbox SET rejected_s = ?, reject_reason = ? "
                "WHERE message_id = ? AND acked_s IS NULL",
                (time.time(), reason[:500], message_id),
            )

    def dead_letters(self, limit: int = 1000) -> list[DeadLetter]:
        with self._lock:
            rows = self._db.execute(
                "SELECT message_id, kind, reject_reason, rejected_s FROM outbox "
                "WHERE rejected_s IS NOT NULL ORDER BY seq LIMIT ?",
                (limit,),
            ).fetchall()
        return [DeadLetter(*r) for r in rows]

    def dead_count(self) -> int:
        """How many messages the server refused for good (a dead letter is never acked, so
        the pending index answers this without reading the acknowledged history)."""
        with self._lock:
            return self._db.execute(
                "SELECT COUNT(*) FROM outbox WHERE acked_s IS NULL AND rejected_s IS NOT NULL"
            ).fetchone()[0]

    def counts(self) -> dict[str, int]:
        """total, pending (to send), acked, dead (refused for good)."""
        with self._lock:
            total, acked, dead = self._db.execute(
                "SELECT COUNT(*), COALESCE(SUM(acked_s IS NOT NULL), 0), "
                "COALESCE(SUM(rejected_s IS NOT NULL), 0) FROM outbox"
            ).fetchone()
        pending = int(total) - int(acked) - int(dead)
        return {"total": int(total), "pending": pending, "acked": int(acked), "dead": int(dead)}

    def close(self) -> None:
        with self._lock:
            self._db.close()
