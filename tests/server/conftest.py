"""Stores on SQLite and on the loopback PostgreSQL (a throw-away database per session)."""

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

    try:
        admin = create_engine(PG_ADMIN, isolation_level="AUTOCOMMIT")
        with admin.connect() as conn:
            name = f"vibrack_test_{secrets.token_hex(4)}"
            conn.execute(text(f"CREATE DATABASE {name}"))
    except Exception as err:  # noqa: BLE001 - any failure means: no PostgreSQL here
        pytest.skip(f"PostgreSQL is not reachable on 127.0.0.1:5432 ({type(err).__name__})")
    yield f"postgresql+psycopg://postgres@127.0.0.1:5432/{name}"
    with admin.connect() as conn:
        conn.execute(text(f"DROP DATABASE IF EXISTS {name} WITH (FORCE)"))
    admin.dispose()


@pytest.fixture(params=["sqlite", "postgresql"])
def store(request, tmp_path):
    from vibrack.server.store import Store

    if request.param == "sqlite":
        url = f"sqlite:///{tmp_path / 'vibrack.db'}"
    else:
        base = request.getfixturevalue("pg_url")
        # a fresh schema per test: drop everything the previous test made
        from sqlalchemy import create_engine

        from vibrack.server.store import metadata, schema_version

        eng = create_engine(base)
        metadata.drop_all(eng)
        schema_version.drop(eng, checkfirst=True)
        eng.dispose()
        url = base
    s = Store(url)
    yield s
    s.close()


def broker_up(host: str = "127.0.0.1", port: int = 1883) -> bool:
    """Whether an MQTT broker answers on the site's loopback port."""
    try:
        with socket.create_connection((host, port), timeout=1):
            return True
    except OSError:
        return False
