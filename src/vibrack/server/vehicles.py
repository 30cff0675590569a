"""Vehicle tokens: made once, kept as salted keyed digests, checked on every message,
revoked, rotated, listed.

A token is ``<name>.<secret>`` (256 random bits); only ``schema.token_digest`` of it is
stored, so the database holds no secret.  A verified token is remembered for
``REVOCATION_CHECK_S``; after that its vehicle's row is read again, so a vehicle revoked
or rotated by any process (``vibrack vehicles revoke|rotate``) is refused by every
running server within seconds.  A revoked name may be added again: it gets a new token.
"""

from __future__ import annotations

import hashlib
import hmac
import re
import secrets
import time

from sqlalchemy import select, update

from vibrack.errors import VibrackError
from vibrack.server.messages import SLUG
from vibrack.server.schema import token_digest, vehicles

#: how long a verified token is trusted before its vehicle's row is read again: a revoked
#: or rotated vehicle is refused within this many seconds by every worker
REVOCATION_CHECK_S = 2.0


class VehicleTokens:
    """Mixed into :class:`vibrack.server.store.Store` (needs ``engine``, and the caches
    ``_verified`` {token sha256: (name, checked s)} and ``_active`` {name: checked s})."""

    def add_vehicle(self, name: str) -> str:
        """Register a vehicle, or a revoked one again; returns its token ``<name>.<secret>``
        (shown once; only its salted digest is kept).

        Raises:
            VibrackError: ``invalid_input`` for a name that is not a slug, ``exists`` for
                a vehicle registered and not revoked (``rotate`` gives it a new token)."""
        if not re.fullmatch(SLUG, name or ""):
            raise VibrackError(
                "invalid_input", f"vehicle name {name!r}: use letters, digits, '.', '_', '-'"
            )
        token, salt = f"{name}.{secrets.token_urlsafe(32)}", secrets.token_hex(16)
        values = dict(token_salt=salt, token_hash=token_digest(token, salt), revoked=False)
        with self.engine.begin() as conn:
            row = conn.execute(select(vehicles.c.revoked).where(vehicles.c.name == name)).first()
            if row is not None and not row.revoked:
                raise VibrackError(
                    "exists",
                    f"vehicle {name!r} is registered already (vibrack vehicles rotate {name} "
                    "gives it a new token)",
                )
            if row is None:
                conn.execute(vehicles.insert().values(name=name, created_s=time.time(), **values))
            else:
                conn.execute(update(vehicles).where(vehicles.c.name == name).values(**values))
        return token

    def rotate(self, name: str) -> str:
        """A new token for a registered vehicle; the old one is refused from now on (by
        every running server within ``REVOCATION_CHECK_S``).

        Raises:
            VibrackError: ``not_found`` for no such vehicle."""
        token, salt = f"{name}.{secrets.token_urlsafe(32)}", secrets.token_hex(16)
        with self.engine.begin() as conn:
            done = conn.execute(
                update(vehicles)
                .where(vehicles.c.name == name)
                .values(token_salt=salt, token_hash=token_digest(token, salt), revoked=False)
            ).rowcount
        if not done:
            raise VibrackError("not_found", f"no vehicle {name!r} (vibrack vehicles list)")
        self._forget(name)
        return token

    def vehicles(self) -> list[dict]:
        """[{name, revoked, created_s}] in name order (no token, no digest)."""
        q = select(vehicles.c.name, vehicles.c.revoked, vehicles.c.created_s).order_by(
            vehicles.c.name
        )
        with self.engine.connect() as conn:
            return [dict(r._mapping) for r in conn.execute(q)]

    def vehicle_for_token(self, token: str) -> str | None:
        """The vehicle a valid, unrevoked token belongs to.

        The token names its vehicle (``<name>.<secret>``), so one digest is checked. A
        verified token is remembered (by its SHA-256) for ``REVOCATION_CHECK_S``; after
        that its vehicle's revoked flag is read again, so a vehicle revoked by any
        process (``vibrack vehicles revoke``) is refused by every worker within seconds."""
        digest = hashlib.sha256(token.encode()).hexdigest()
        now = time.monotonic()
        known = self._verified.get(digest)
        if known is not None and now - known[1] < REVOCATION_CHECK_S:
            return known[0]
        name = token.split(".", 1)[0]
        with self.engine.connect() as conn:
            row = conn.execute(
                select(vehicles.c.revoked, vehicles.c.token_salt, vehicles.c.token_hash).where(
                    vehicles.c.name == name
                )
            ).first()
        # unknown, revoked, or rotated (the row's digest is another token's now)
        if (
            row is None
            or row.revoked
            or not hmac.compare_digest(
                token_digest(token, row.token_salt, stored=row.token_hash), row.token_hash
            )
        ):
            self._verified.pop(digest, None)
            return None
        self._verified[digest] = (name, now)
        return name

    def revoke(self, name: str) -> bool:
        self._forget(name)
        with self.engine.begin() as conn:
            return (
                conn.execute(
                    update(vehicles).where(vehicles.c.name == name).values(revoked=True)
                ).rowcount
                > 0
            )

    def vehicle_active(self, name: str) -> bool:
        """Whether a vehicle is registered and not revoked (read again after
        ``REVOCATION_CHECK_S``): the check when the broker vouches for who sent a message."""
        now = time.monotonic()
        checked = self._active.get(name)
        if checked is not None and now - checked < REVOCATION_CHECK_S:
            return True
        with self.engine.connect() as conn:
            q = select(vehicles.c.revoked).where(vehicles.c.name == name)
            row = conn.execute(q).first()
        if row is None or row.revoked:
            self._active.pop(name, None)
            return False
        self._active[name] = now
        return True

    def _forget(self, name: str) -> None:
        """Drop what this process remembers of a vehicle (it was revoked or rotated here)."""
        self._verified = {d: v for d, v in self._verified.items() if v[0] != name}
        self._active.pop(name, None)
