"""The terminal's on-disk outbox: every message is kept until the server acknowledged it.

SQLite (WAL) holds the messages in sequence order; each has a message id
``<machine>:<sequence number>`` that the server uses to ignore duplicates, so resending
after a lost acknowledgement is harmless (idempotent).  A crash or a power cut loses
nothing that :meth:`Outbox.put` returned from: the insert is committed first.
"""

from __future__ import annotations

import json
import sqlite3
import threading
import time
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
CREATE INDEX IF NOT EXISTS outbox_pending ON outbox (acked_s, seq);
"""


@dataclass(frozen=True)
class OutboxMessage:
    seq: int
    message_id: str
    kind: str
    body: dict[str, Any]
    attempts: int


class Outbox:
    """Store-and-forward queue of one machine's messages.

    Args:
        path: the SQLite file (created if absent).
        machine: the machine's id; message ids are ``machine:seq``.
    """

    def __init__(self, path: str | Path, machine: str):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.machine = machine
        self._lock = threading.Lock()
        self._db = sqlite3.connect(str(self.path), check_same_thread=False, isolation_level=None)
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=FULL")
        self._db.executescript(SCHEMA)

    def put(self, kind: str, body: dict[str, Any]) -> str:
        """Queue a message durably; returns its message id (also written into the body)."""
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                seq = (self._db.execute("SELECT COALESCE(MAX(seq), 0) + 1 FROM outbox").fetchone())[
                    0
                ]
                message_id = f"{self.machine}:{seq}"
                body = {**body, "message_id": message_id, "machine": self.machine, "seq": seq}
                self._db.execute(
                    "INSERT INTO outbox (seq, message_id, kind, body, created_s) VALUES (?, ?, ?, ?, ?)",
                    (seq, message_id, kind, json.dumps(body), time.time()),
                )
                self._db.execute("COMMIT")
            except BaseException:
                self._db.execute("ROLLBACK")
                raise
        return message_id

    def pending(self, limit: int = 100) -> list[OutboxMessage]:
        """Unacknowledged messages, oldest first."""
        with self._lock:
            rows = self._db.execute(
                "SELECT seq, message_id, kind, body, attempts FROM outbox WHERE acked_s IS NULL ORDER BY seq LIMIT ?",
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

    def counts(self) -> dict[str, int]:
        with self._lock:
            total, pending = self._db.execute(
                "SELECT COUNT(*), COALESCE(SUM(acked_s IS NULL), 0) FROM outbox"
            ).fetchone()
        return {"total": int(total), "pending": int(pending), "acked": int(total - pending)}

    def close(self) -> None:
        with self._lock:
            self._db.close()
