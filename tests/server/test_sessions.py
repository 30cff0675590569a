"""Operator sessions live in the store (a restart keeps them, workers share them), and
logins are throttled per name.  Before: sessions were in one server's memory (a restart
logged everyone out, a second worker knew none), and 30 wrong passwords then the right
one logged in."""

import logging

import pytest

pytest.importorskip("fastapi")
from fastapi.testclient import TestClient  # noqa: E402

from vibrack.server import sessions  # noqa: E402
from vibrack.server.app import create_app  # noqa: E402
from vibrack.server.store import Store  # noqa: E402


def login(c, password="correct horse"):
    return c.post("/api/v1/login", json={"name": "ana", "password": password})


def test_a_session_survives_a_restart_and_is_known_to_every_worker(store, store_url):
    store.add_operator("ana", "correct horse")
    first = TestClient(create_app(store))
    assert login(first).status_code == 200
    cookie = first.cookies.get("vibrack_session")
    with store.engine.connect() as conn:  # only its hash is stored
        rows = [tuple(r) for r in conn.execute(sessions.sessions.select())]
    assert cookie and rows and all(cookie not in map(str, r) for r in rows)
    other = Store(store_url)  # another worker, or the server restarted
    second = TestClient(create_app(other), cookies={"vibrack_session": cookie})
    assert second.get("/api/v1/me").json()["operator"] == "ana"
    second.post("/api/v1/logout")  # logging out on one worker ends it on all
    assert first.get("/api/v1/me").json()["operator"] is None
    other.close()


def test_wrong_passwords_lock_the_name_and_say_so(store, monkeypatch, caplog):
    monkeypatch.setattr(sessions, "LOCKOUT_S", 1.0)
    store.add_operator("ana", "correct horse")
    c = TestClient(create_app(store))
    with caplog.at_level(logging.WARNING, logger="vibrack.server.sessions"):
        for _ in range(sessions.MAX_FAILURES):
            assert login(c, "guess").status_code == 401
    assert any("locked" in r.getMessage() and "ana" in r.getMessage() for r in caplog.records)
    locked = login(c)  # the right password, but locked
    assert locked.status_code == 429 and "Retry-After" in locked.headers
    import time

    time.sleep(1.1)
    assert login(c).status_code == 200  # the lock expires; the right password clears the count
    assert login(c, "guess").status_code == 401 and login(c).status_code == 200
