"""Stores on SQLite and on the loopback PostgreSQL (a database of its own per test session,
dropped at the end).  Under CI an unreachable PostgreSQL fails the tests that need it
(tests/conftest.py); elsewhere they skip."""

import secrets
import socket

import pytest

sqlalchemy = pytest.importorskip(
    "sqlalchemy", reason="the server needs its extra: pip install -e '.[server]'"
)

PG_ADMIN = "postgresql+psycopg://postgres@127.0.0.1:5432/test"


@pytest.fixture(scope="session")
def pg_url():
    from sqlalchemy import create_engine, text
    from sqlalchemy.exc import OperationalError

    admin = create_engine(PG_ADMIN, isolation_level="AUTOCOMMIT")
    try:
        conn = admin.connect()
    except OperationalError as err:  # only "not reachable" skips; any other error is one
        pytest.skip(f"PostgreSQL is not reachable on 127.0.0.1:5432 ({err.orig!s:.80})")
    with conn:
        name = f"vibrack_test_{secrets.token_hex(4)}"
        conn.execute(text(f"CREATE DATABASE {name}"))
    yield f"postgresql+psycopg://postgres@127.0.0.1:5432/{name}"
    with admin.connect() as conn:
        conn.execute(text(f"DROP DATABASE IF EXISTS {name} WITH (FORCE)"))
    admin.dispose()


@pytest.fixture(params=["sqlite", "postgresql"])
def store_url(request, tmp_path):
    """A store's URL, each test on both back ends: a new SQLite file, or the session's
    PostgreSQL database with everything an earlier test made dropped."""
    if request.param == "sqlite":
        return f"sqlite:///{tmp_path / 'vibrack.db'}"
    base = request.getfixturevalue("pg_url")
    from sqlalchemy import create_engine

    from vibrack.server.store import metadata, schema_version

    eng = create_engine(base)
    metadata.drop_all(eng)
    schema_version.drop(eng, checkfirst=True)
    eng.dispose()
    return base


@pytest.fixture
def store(store_url):
    from vibrack.server.store import Store

    s = Store(store_url)
    yield s
    s.close()


def broker_up(host: str = "127.0.0.1", port: int = 1883) -> bool:
    """Whether an MQTT broker answers on the site's loopback port."""
    try:
        with socket.create_connection((host, port), timeout=1):
            return True
    except OSError:
        return False
