"""Roles: reading needs at least a viewer's login unless the site serves it openly
(``--public-read``); acknowledging and commanding need an operator or an admin.
Before: reading and the live feed were open to anyone, and there were no roles."""

import pytest

pytest.importorskip("fastapi")
from fastapi.testclient import TestClient  # noqa: E402
from typer.testing import CliRunner  # noqa: E402

from tests.server.test_dashboard_api import insertion  # noqa: E402
from vibrack.cli import app as cli  # noqa: E402
from vibrack.server.app import create_app  # noqa: E402

READS = ["/api/v1/blocks", "/api/v1/blocks/B7/coverage", "/api/v1/blocks/B7/insertions",
         "/api/v1/blocks/B7/kpis.csv", "/api/v1/machines", "/api/v1/alarms", "/api/v1/angles"]  # fmt: skip


@pytest.fixture
def site(store):
    store.add_block("B7", "block 7", [[0, 0], [20, 0], [20, 6], [0, 6]])
    vib1 = {"Authorization": f"Bearer {store.add_vehicle('vib-1')}"}
    for name, role in (("vic", "viewer"), ("ana", "operator"), ("adam", "admin")):
        store.add_operator(name, "correct horse", role)
    return store, vib1


def as_(store, name=None, **kw):
    c = TestClient(create_app(store, **kw))
    if name:
        assert (
            c.post("/api/v1/login", json={"name": name, "password": "correct horse"}).status_code
            == 200
        )
    return c


def test_reading_needs_a_login_unless_the_site_serves_it_openly(site):
    store, vib1 = site
    nobody = as_(store)
    assert all(nobody.get(path).status_code == 401 for path in READS)
    assert nobody.get("/api/health").status_code == 200 and nobody.get("/").status_code == 200
    assert nobody.get("/api/v1/me").json() == {"operator": None, "role": None, "public_read": False}
    viewer = as_(store, "vic")
    assert all(viewer.get(path).status_code == 200 for path in READS)
    assert viewer.get("/api/v1/me").json()["role"] == "viewer"
    assert all(as_(store, public_read=True).get(path).status_code == 200 for path in READS)


def test_a_viewer_may_not_acknowledge_an_operator_and_an_admin_may(site):
    store, vib1 = site
    ingest = as_(store)
    assert (
        ingest.post("/api/v1/insertions", json=insertion(1, dwell=45.0), headers=vib1).status_code
        == 200
    )
    viewer, operator, admin = as_(store, "vic"), as_(store, "ana"), as_(store, "adam")
    (alarm,) = [a for a in viewer.get("/api/v1/alarms").json() if a["kind"] == "dwell_long"]
    r = viewer.post(f"/api/v1/alarms/{alarm['id']}/ack")
    assert r.status_code == 403 and "operator role" in r.text
    assert operator.post(f"/api/v1/alarms/{alarm['id']}/ack").json()["ack_by"] == "ana"
    assert admin.post(f"/api/v1/alarms/{alarm['id']}/ack").status_code == 404  # acked already


def test_roles_from_the_command_line(site, store_url):
    store, _ = site
    run = CliRunner().invoke
    out = run(cli, ["operators", "list", "--db", store_url])
    assert "vic\tviewer" in out.output and "adam\tadmin" in out.output
    assert run(cli, ["operators", "role", "vic", "operator", "--db", store_url]).exit_code == 0
    assert store.operator_role("vic") == "operator"
    bad = run(cli, ["operators", "role", "vic", "boss", "--db", store_url])
    assert bad.exit_code == 2 and "choose one of viewer, operator, admin" in bad.output
    made = run(
        cli,
        ["operators", "add", "zoe", "--role", "viewer", "--db", store_url],
        env={"VIBRACK_PASSWORD": "long enough"},
    )
    assert made.exit_code == 0 and store.operator_role("zoe") == "viewer"
