"""Site management from the command line, on SQLite and PostgreSQL: blocks list/remove,
vehicles list/rotate and a revoked name added again, operators list/passwd/remove, CSV
export, backup and restore.  Before: none of these existed (a revoked name could not be
registered again; there was no way to list, rotate, export or back up)."""

import csv
import io
import shutil
import subprocess

import pytest

pytest.importorskip("fastapi")
from fastapi.testclient import TestClient  # noqa: E402
from typer.testing import CliRunner  # noqa: E402

from tests.server.test_ingest_rules import insertion  # noqa: E402
from vibrack.cli import app as cli  # noqa: E402
from vibrack.server.app import create_app  # noqa: E402
from vibrack.server.store import Store  # noqa: E402

run = CliRunner().invoke


@pytest.fixture
def site(store):
    """test_ingest_rules' site with two insertions stored."""
    store.add_block("B7", "block 7", [[0, 0], [40, 0], [40, 20], [0, 20]])
    c = TestClient(create_app(store, public_read=True))
    c.headers["Authorization"] = f"Bearer {store.add_vehicle('vib-1')}"
    for seq in (1, 2):
        assert c.post("/api/v1/insertions", json=insertion(seq)).status_code == 200
    return c, store


def ok(args):
    out = run(cli, args)
    assert out.exit_code == 0, out.output
    return out.output


def err(args, text):
    out = run(cli, args)
    assert out.exit_code == 2 and text in out.output and len(out.output.strip().splitlines()) == 1
    return out.output


def test_blocks_are_listed_and_removed_only_on_purpose(site, store_url):
    _, store = site
    store.add_block("B8", "empty", [[0, 0], [5, 0], [5, 5]])
    assert [
        line.split("\t")[0] for line in ok(["blocks", "list", "--db", store_url]).splitlines()
    ] == ["B7", "B8"]
    ok(["blocks", "remove", "B8", "--db", store_url])
    err(["blocks", "remove", "B7", "--db", store_url], "has 2 insertions")
    assert "and its 2 insertions" in ok(
        ["blocks", "remove", "B7", "--with-data", "--db", store_url]
    )
    err(["blocks", "remove", "B7", "--db", store_url], "no block")
    assert Store(store_url).counts().insertions == 0


def test_a_rotated_token_replaces_the_old_and_a_revoked_name_comes_back(site, store_url):
    c, store = site
    old = c.headers["Authorization"]
    new = ok(["vehicles", "rotate", "vib-1", "--db", store_url]).strip()
    store._verified.clear()  # as a server that has not seen the old token yet
    assert c.post("/api/v1/insertions", json=insertion(3)).status_code == 401
    assert (
        c.post(
            "/api/v1/insertions", json=insertion(3), headers={"Authorization": f"Bearer {new}"}
        ).status_code
        == 200
    )
    assert old != f"Bearer {new}"
    ok(["vehicles", "revoke", "vib-1", "--db", store_url])
    assert "vib-1\trevoked" in ok(["vehicles", "list", "--db", store_url])
    again = ok(["vehicles", "add", "vib-1", "--db", store_url]).strip()  # a revoked name, again
    assert again.startswith("vib-1.") and "vib-1\tactive" in ok(
        ["vehicles", "list", "--db", store_url]
    )
    err(["vehicles", "add", "vib-1", "--db", store_url], "registered already")
    err(["vehicles", "rotate", "vib-9", "--db", store_url], "no vehicle")
    listed = ok(["vehicles", "list", "--db", store_url])
    assert again.split(".", 1)[1] not in listed  # never a token


def test_operators_are_listed_their_passwords_changed_and_removed(site, store_url, monkeypatch):
    c, store = site
    store.add_operator("ana", "correct horse")
    browser = TestClient(create_app(store, public_read=True))
    assert (
        browser.post("/api/v1/login", json={"name": "ana", "password": "correct horse"}).status_code
        == 200
    )
    assert ok(["operators", "list", "--db", store_url]).startswith("ana\t")
    monkeypatch.setenv("VIBRACK_PASSWORD", "battery staple")
    ok(["operators", "passwd", "ana", "--db", store_url])
    assert browser.get("/api/v1/me").json()["operator"] is None  # the session ended
    assert (
        browser.post(
            "/api/v1/login", json={"name": "ana", "password": "battery staple"}
        ).status_code
        == 200
    )
    ok(["operators", "remove", "ana", "--db", store_url])
    assert browser.get("/api/v1/me").json()["operator"] is None
    err(["operators", "remove", "ana", "--db", store_url], "no operator")


def test_a_block_exports_as_csv_from_the_api_and_the_command_line(site, store_url, tmp_path):
    c, _ = site
    r = c.get("/api/v1/blocks/B7/insertions.csv")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    rows = list(csv.DictReader(io.StringIO(r.text)))
    assert [row["message_id"].split(":")[-1] for row in rows] == ["1", "2"]
    assert (
        rows[0]["status"] == "ok"
        and rows[0]["rods"] == "2"
        and rows[0]["start_utc"].endswith("+00:00")
    )
    kpis = {
        row["kpi"]: row["value"]
        for row in csv.DictReader(io.StringIO(c.get("/api/v1/blocks/B7/kpis.csv").text))
    }
    assert kpis["insertions"] == "2" and float(kpis["covered_pct"]) > 0
    assert c.get("/api/v1/blocks/B9/kpis.csv").status_code == 404
    ok(["export", "B7", "--out", str(tmp_path), "--db", store_url])
    assert (tmp_path / "B7-insertions.csv").read_text() == r.text
    err(["export", "B9", "--out", str(tmp_path), "--db", store_url], "no block")


def test_a_backup_restores_to_the_same_records(site, store_url, tmp_path):
    _, store = site
    out = tmp_path / "site.backup"
    ok(["backup", "--out", str(out), "--db", store_url])
    assert out.stat().st_size > 0
    if store_url.startswith("sqlite"):
        restored = Store(f"sqlite:///{out}")
    else:
        if shutil.which("pg_restore") is None:
            pytest.fail("pg_restore missing: PostgreSQL's client tools restore the backup")
        from sqlalchemy import create_engine, text

        from tests.server.conftest import PG_ADMIN

        admin = create_engine(PG_ADMIN, isolation_level="AUTOCOMMIT")
        name = store_url.rsplit("/", 1)[1] + "_restored"
        with admin.connect() as conn:
            conn.execute(text(f"DROP DATABASE IF EXISTS {name}"))
            conn.execute(text(f"CREATE DATABASE {name}"))
        url = f"postgresql://postgres@127.0.0.1:5432/{name}"
        proc = subprocess.run(
            ["pg_restore", "--no-owner", f"--dbname={url}", str(out)],
            capture_output=True,
            text=True,
        )
        assert proc.returncode == 0, proc.stderr
        restored = Store(f"postgresql+psycopg://postgres@127.0.0.1:5432/{name}")
    try:
        assert restored.counts().insertions == store.counts().insertions == 2
        assert [b["id"] for b in restored.blocks()] == ["B7"]
    finally:
        restored.close()
        if not store_url.startswith("sqlite"):
            with admin.connect() as conn:
                conn.execute(text(f"DROP DATABASE IF EXISTS {name} WITH (FORCE)"))
    err(["backup", "--out", str(out), "--db", "mysql://x@y/z"], "SQLite or PostgreSQL")
