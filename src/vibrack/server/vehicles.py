"""Vehicle tokens: made once, kept as salted keyed digests, checked on every message,
revoked, rotated, listed.

A token is ``<name>.<secret>`` (256 random bits); only ``schema.token_digest`` of it is
stored, so the database holds no secret.  A verified token is remembered; the roster of
unrevoked vehicles is read again every ``REVOCATION_CHECK_S`` (one query for the whole
fleet), so a vehicle revoked or rotated by any process (``vibrack vehicles
revoke|rotate``) is refused by every running server within seconds.  A revoked name may
be added again: it gets a new token.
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

#: how old the roster of unrevoked vehicles may be before it is read again: a revoked or
#: rotated vehicle is refused within this many seconds by every worker
REVOCATION_CHECK_S = 2.0
#: a name missing from the roster re-reads it at most this often (a vehicle just added
#: by another process), so unknown names cannot make a query per message
ROSTER_MISS_S = 0.5


class VehicleTokens:
    """Mixed into :class:`vibrack.server.store.Store` (needs ``engine``, and the caches
    ``_verified`` {token sha256: (name, stored digest it matched)} and ``_roster``
    (monotonic s read, {unrevoked name: stored digest}))."""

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
        self._forget(name)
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

        The token names its vehicle (``<name>.<secret>``), so one digest is checked, once
        per token and process (its row read then). A verified token is remembered (by its
        SHA-256) with the stored digest it matched; from then on it holds while the
        roster (``_roster_now``, every vehicle's row read in one query at most every
        ``REVOCATION_CHECK_S``) still shows that digest, so a vehicle revoked or rotated
        by any process is refused by every worker within seconds, at one query per
        interval whatever the size of the fleet."""
        digest = hashlib.sha256(token.encode()).hexdigest()
        known = self._verified.get(digest)
        if known is not None:
            name, matched = known
            if self._roster_now().get(name) == matched:
                return name
            self._verified.pop(digest, None)
            return None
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
            return None
        self._verified[digest] = (name, row.token_hash)
        # the row just read is newer than the roster may be (a vehicle added since it was
        # read): without this its next message would be checked against a roster that
        # lacks it and refused
        self._roster[1][name] = row.token_hash
        return name

    def revoke(self, name: str) -> bool:
        with self.engine.begin() as conn:
            done = conn.execute(
                update(vehicles).where(vehicles.c.name == name).values(revoked=True)
            ).rowcount
        self._forget(name)  # after the commit: the roster read next must see it
        return done > 0

    def vehicle_active(self, name: str) -> bool:
        """Whether a vehicle is registered and not revoked, by the roster (read again after
        ``REVOCATION_CHECK_S``; a name it lacks re-reads it, at most every
        ``ROSTER_MISS_S``, so a vehicle added by another process is known within that):
        the check when the broker vouches for who sent a message."""
        if name in self._roster_now():
            return True
        if time.monotonic() - self._roster[0] >= ROSTER_MISS_S:
            return name in self._roster_now(refresh=True)
        return False

    def _roster_now(self, refresh: bool = False) -> dict[str, str]:
        """{name: stored token digest} of every unrevoked vehicle, read in one query when
        older than ``REVOCATION_CHECK_S`` (or when ``refresh``)."""
        read_s, roster = self._roster
        now = time.monotonic()
        if refresh or now - read_s >= REVOCATION_CHECK_S:
            q = select(vehicles.c.name, vehicles.c.token_hash).where(~vehicles.c.revoked)
            with self.engine.connect() as conn:
                roster = {r.name: r.token_hash for r in conn.execute(q)}
            self._roster = (now, roster)
        return roster

    def _forget(self, name: str) -> None:
        """Drop what this process remembers of a vehicle (it was added, revoked or rotated
        here): its verified tokens, and the roster, read again at the next check."""
        self._verified = {d: v for d, v in self._verified.items() if v[0] != name}
        self._roster = (-float("inf"), {})
