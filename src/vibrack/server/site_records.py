"""The site's own records beside the terminals' messages: operators, alarms, commands.

Schema version 2 of the store (:mod:`vibrack.server.store` applies it):

- ``operators``: people who log in to the dashboard, each with a role (``ROLES``:
  ``viewer`` reads, ``operator`` also acknowledges alarms and commands simulated
  machines, ``admin`` everything; schema version 5 added it); passwords kept as salted
  scrypt hashes.
- ``alarms``: one row per cause (``key`` is unique, so a cause re-detected after a
  restart or a resent insertion is not a second alarm), acknowledged by an operator.
- ``commands``: what an operator asked a machine to do (the simulated machine's
  operator panel); the terminal fetches those after the last id it ran.

Times are seconds since the Unix epoch; positions plan metres.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
import time

from sqlalchemy import JSON, Column, Float, Integer, MetaData, String, Table, insert, select, update
from sqlalchemy.exc import IntegrityError

metadata = MetaData()

operators = Table(
    "operators",
    metadata,
    Column("name", String(64), primary_key=True),
    Column("password_salt", String(64), nullable=False),
    Column("password_hash", String(128), nullable=False),
    Column("created_s", Float, nullable=False),
    Column("role", String(16), nullable=True),  # null: made before roles, an operator
)
alarms = Table(
    "alarms",
    metadata,
    Column("id", Integer, primary_key=True, autoincrement=True),
    Column("key", String(160), unique=True, nullable=False),  # one alarm per cause
    Column("block_id", String(64), nullable=False, index=True),
    Column("machine", String(64), nullable=False),
    Column("kind", String(32), nullable=False),
    Column("t_s", Float, nullable=False),
    Column("x_m", Float, nullable=True),
    Column("y_m", Float, nullable=True),
    Column("message", String(256), nullable=False),
    Column("ack_by", String(64), nullable=True),
    Column("ack_s", Float, nullable=True),
)
commands = Table(
    "commands",
    metadata,
    Column("id", Integer, primary_key=True, autoincrement=True),
    Column("machine", String(64), nullable=False, index=True),
    Column("body", JSON, nullable=False),
    Column("by", String(64), nullable=False),
    Column("created_s", Float, nullable=False),
)


#: dashboard roles, each allowed what the ones before it are
ROLES = ("viewer", "operator", "admin")


def role_at_least(role: str | None, needed: str) -> bool:
    """Whether ``role`` (None: an operator from before roles) allows ``needed``."""
    return ROLES.index(role or "operator") >= ROLES.index(needed)


def _check_role(role: str) -> str:
    if role not in ROLES:
        raise ValueError(f"role {role!r}: choose one of {', '.join(ROLES)}")
    return role


def secret_hash(secret: str, salt: str) -> str:
    """Salted scrypt of a token or password (hex)."""
    return hashlib.scrypt(secret.encode(), salt=bytes.fromhex(salt), n=2**14, r=8, p=1).hex()


class SiteRecords:
    """Operators, alarms and commands; mixed into :class:`vibrack.server.store.Store`
    (needs its ``engine`` and ``_notify``)."""

    # ----------------------------------------------------------------- operators
    def add_operator(self, name: str, password: str, role: str = "operator") -> None:
        """Someone who may log in to the dashboard, with a role (``ROLES``)."""
        _check_role(role)
        if len(password) < 8:
            raise ValueError("an operator password needs at least 8 characters")
        salt = secrets.token_hex(16)
        with self.engine.begin() as conn:
            conn.execute(
                insert(operators).values(
                    name=name,
                    password_salt=salt,
                    password_hash=secret_hash(password, salt),
                    created_s=time.time(),
                    role=role,
                )
            )

    def operator_role(self, name: str) -> str | None:
        """The operator's role, or None for no such operator."""
        with self.engine.connect() as conn:
            row = conn.execute(select(operators.c.role).where(operators.c.name == name)).first()
        return None if row is None else (row.role or "operator")

    def set_operator_role(self, name: str, role: str) -> bool:
        """Change an operator's role (their sessions carry on with it). False: no such one."""
        _check_role(role)
        with self.engine.begin() as conn:
            q = update(operators).where(operators.c.name == name).values(role=role)
            return conn.execute(q).rowcount > 0

    def operators(self) -> list[dict]:
        """[{name, role, created_s}] in name order (no password hash)."""
        q = select(operators.c.name, operators.c.role, operators.c.created_s).order_by(
            operators.c.name
        )
        with self.engine.connect() as conn:
            return [dict(r._mapping) for r in conn.execute(q)]

    def set_operator_password(self, name: str, password: str) -> bool:
        """A new password; the operator's open sessions end. False: no such operator."""
        if len(password) < 8:
            raise ValueError("an operator password needs at least 8 characters")
        salt = secrets.token_hex(16)
        with self.engine.begin() as conn:
            done = conn.execute(
                update(operators)
                .where(operators.c.name == name)
                .values(password_salt=salt, password_hash=secret_hash(password, salt))
            ).rowcount
        if done:
            self.close_sessions_of(name)
        return bool(done)

    def remove_operator(self, name: str) -> bool:
        """Remove an operator and end their sessions. False: no such operator."""
        from sqlalchemy import delete

        with self.engine.begin() as conn:
            done = conn.execute(delete(operators).where(operators.c.name == name)).rowcount
        if done:
            self.close_sessions_of(name)
        return bool(done)

    def check_operator(self, name: str, password: str) -> bool:
        with self.engine.connect() as conn:
            row = conn.execute(select(operators).where(operators.c.name == name)).first()
        return row is not None and hmac.compare_digest(
            secret_hash(password, row.password_salt), row.password_hash
        )

    # -------------------------------------------------------------------- alarms
    def add_alarm(
        self,
        key: str,
        block_id: str,
        machine: str,
        kind: str,
        t_s: float,
        message: str,
        xy_m: tuple[float, float] | None = None,
    ) -> dict | None:
        """Record an alarm; None if this cause (``key``) was recorded before."""
        row = {
            "key": key[:160],
            "block_id": block_id,
            "machine": machine,
            "kind": kind,
            "t_s": float(t_s),
            "x_m": None if xy_m is None else float(xy_m[0]),
            "y_m": None if xy_m is None else float(xy_m[1]),
            "message": message[:256],
        }
        try:
            with self.engine.begin() as conn:
                row["id"] = conn.execute(insert(alarms).values(**row)).inserted_primary_key[0]
        except IntegrityError:
            return None
        row.update(ack_by=None, ack_s=None)
        self._notify("alarm", row)
        return row

    def alarms(self, block_id: str | None = None) -> list[dict]:
        q = select(alarms).order_by(alarms.c.t_s, alarms.c.id)
        if block_id is not None:
            q = q.where(alarms.c.block_id == block_id)
        with self.engine.connect() as conn:
            return [dict(r._mapping) for r in conn.execute(q)]

    def ack_alarm(self, alarm_id: int, operator: str) -> bool:
        """Acknowledge an alarm; False if there is no such alarm or it was acknowledged."""
        with self.engine.begin() as conn:
            n = conn.execute(
                update(alarms)
                .where(alarms.c.id == alarm_id, alarms.c.ack_by.is_(None))
                .values(ack_by=operator, ack_s=time.time())
            ).rowcount
        if n:
            self._notify("alarm_ack", {"id": alarm_id, "ack_by": operator})
        return n > 0

    # ------------------------------------------------------------------ commands
    def add_command(self, machine: str, body: dict, by: str) -> int:
        with self.engine.begin() as conn:
            cid = conn.execute(
                insert(commands).values(machine=machine, body=body, by=by, created_s=time.time())
            ).inserted_primary_key[0]
        self._notify("command", {"id": cid, "machine": machine, "body": body, "by": by})
        return int(cid)

    def commands(self, machine: str, after_id: int = 0) -> list[dict]:
        q = (
            select(commands)
            .where(commands.c.machine == machine, commands.c.id > after_id)
            .order_by(commands.c.id)
        )
        with self.engine.connect() as conn:
            return [dict(r._mapping) for r in conn.execute(q)]
