"""Operators' dashboard sessions and login throttling, kept in the store.

Sessions live in the database, not a server's memory: a restarted server keeps its
operators logged in, and every worker behind a load balancer knows every session. Only
a SHA-256 of each session token is stored (a stolen database opens no session).

Logins are throttled per operator name, shared by all workers: after ``MAX_FAILURES``
wrong passwords within ``FAILURE_WINDOW_S`` the name is locked for ``LOCKOUT_S``
(HTTP 429, even with the right password), and the lockout is logged. A right password
clears the count.

Schema version 4 of the store (``schema.MIGRATIONS``).
"""

from __future__ import annotations

import hashlib
import logging
import secrets
import time

from sqlalchemy import Column, Float, Integer, String, Table, delete, insert, select, update

from vibrack.server.site_records import metadata

log = logging.getLogger(__name__)

#: a session's life: one shift
SESSION_S = 12 * 3600.0
#: wrong passwords for one name within FAILURE_WINDOW_S that lock it ...
MAX_FAILURES = 5
FAILURE_WINDOW_S = 600.0
#: ... for this long
LOCKOUT_S = 300.0

sessions = Table(
    "sessions",
    metadata,
    Column("token_sha256", String(64), primary_key=True),
    Column("operator", String(64), nullable=False, index=True),
    Column("expires_s", Float, nullable=False),
)
login_failures = Table(
    "login_failures",
    metadata,
    Column("name", String(64), primary_key=True),
    Column("failures", Integer, nullable=False),
    Column("first_s", Float, nullable=False),
    Column("locked_until_s", Float, nullable=True),
)


def _sha(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


class OperatorSessions:
    """Mixed into :class:`vibrack.server.store.Store` (needs its ``engine``)."""

    def open_session(self, operator: str) -> str:
        """A new session token for ``operator`` (give it to the browser; only its hash is
        kept); expired sessions are swept."""
        token = secrets.token_urlsafe(32)
        now = time.time()
        with self.engine.begin() as conn:
            conn.execute(delete(sessions).where(sessions.c.expires_s < now))
            conn.execute(
                insert(sessions).values(
                    token_sha256=_sha(token), operator=operator, expires_s=now + SESSION_S
                )
            )
        return token

    def session_operator(self, token: str | None) -> str | None:
        """The operator of a live session, or None."""
        if not token:
            return None
        with self.engine.connect() as conn:
            row = conn.execute(
                select(sessions.c.operator, sessions.c.expires_s).where(
                    sessions.c.token_sha256 == _sha(token)
                )
            ).first()
        return row.operator if row is not None and row.expires_s >= time.time() else None

    def close_session(self, token: str | None) -> None:
        if token:
            with self.engine.begin() as conn:
                conn.execute(delete(sessions).where(sessions.c.token_sha256 == _sha(token)))

    def close_sessions_of(self, operator: str) -> int:
        """End every session of an operator (a password changed, an operator removed)."""
        with self.engine.begin() as conn:
            return conn.execute(delete(sessions).where(sessions.c.operator == operator)).rowcount

    def login_locked_s(self, name: str) -> float:
        """Seconds until ``name`` may try to log in again (0: it may now)."""
        with self.engine.connect() as conn:
            until = conn.execute(
                select(login_failures.c.locked_until_s).where(login_failures.c.name == name)
            ).scalar()
        return max(0.0, (until or 0.0) - time.time())

    def record_login(self, name: str, ok: bool, client: str = "?") -> None:
        """Count a wrong password (locking the name after MAX_FAILURES within the window,
        with a log line), or clear the count after a right one."""
        now = time.time()
        with self.engine.begin() as conn:
            if ok:
                conn.execute(delete(login_failures).where(login_failures.c.name == name))
                return
            row = conn.execute(select(login_failures).where(login_failures.c.name == name)).first()
            if row is None or now - row.first_s > FAILURE_WINDOW_S:
                conn.execute(delete(login_failures).where(login_failures.c.name == name))
                conn.execute(insert(login_failures).values(name=name, failures=1, first_s=now))
                failures = 1
            else:
                failures = row.failures + 1
                conn.execute(
                    update(login_failures)
                    .where(login_failures.c.name == name)
                    .values(failures=failures)
                )
            if failures >= MAX_FAILURES:
                conn.execute(
                    update(login_failures)
                    .where(login_failures.c.name == name)
                    .values(locked_until_s=now + LOCKOUT_S, failures=0, first_s=now)
                )
                log.warning(
                    "operator login %r locked for %.0f s after %d wrong passwords (last from %s)",
                    name,
                    LOCKOUT_S,
                    failures,
                    client,
                )
