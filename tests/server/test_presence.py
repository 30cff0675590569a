"""A machine that stops reporting is offline: its age shown, an ``offline`` alarm once per
silence, and no operator commands.  Before: a stopped machine kept showing RTK "fixed"
with no age and accepted commands 13 minutes after its terminal stopped; no alarm."""

import pytest

pytest.importorskip("fastapi")
from fastapi.testclient import TestClient  # noqa: E402

from tests.server.test_dashboard_api import login, telemetry  # noqa: E402
from vibrack.server.app import create_app  # noqa: E402


@pytest.fixture
def site(store):
    store.add_block("B7", "block 7", [[0, 0], [20, 0], [20, 6], [0, 6]])
    vib1 = {"Authorization": f"Bearer {store.add_vehicle('vib-1')}"}
    store.add_operator("ana", "correct horse")
    app = create_app(store, offline_after_s=30.0, public_read=True)
    return TestClient(app), app, store, vib1


def silence(app, machine, seconds):
    app.state.site.feed.machines[machine]["received_s"] -= seconds


def test_a_silent_machine_is_offline_refuses_commands_and_raises_one_alarm(site):
    c, app, store, vib1 = site
    login(c)
    assert c.post("/api/v1/telemetry", json=telemetry(1), headers=vib1).status_code == 200
    (m,) = c.get("/api/v1/machines").json()
    assert m["online"] is True and m["age_s"] < 5
    cmd = {"action": "cycle", "dwell_s": 20.0}
    assert c.post("/api/v1/machines/vib-1/commands", json=cmd).status_code == 200
    silence(app, "vib-1", 31.0)
    (m,) = c.get("/api/v1/machines").json()
    assert m["online"] is False and m["age_s"] > 30
    r = c.post("/api/v1/machines/vib-1/commands", json=cmd)
    assert r.status_code == 409 and "offline" in r.text
    presence = app.state.presence
    (alarm,) = presence.check()
    assert alarm["kind"] == "offline" and alarm["block_id"] == "B7" and alarm["machine"] == "vib-1"
    assert presence.check() == []  # once per silence
    assert [a["kind"] for a in c.get("/api/v1/alarms").json()] == ["offline"]
    # back, then silent again: a second alarm
    assert c.post("/api/v1/telemetry", json=telemetry(2), headers=vib1).status_code == 200
    assert c.get("/api/v1/machines").json()[0]["online"] is True and presence.check() == []
    silence(app, "vib-1", 40.0)
    assert len(presence.check()) == 1


def test_the_angle_history_serves_the_chart(site):
    c, app, store, vib1 = site
    import time

    from tests.server.wire import ids

    for k in range(3):
        body = {**telemetry(10 + k), **ids("vib-1", 10 + k), "t_s": time.time() - 10 + k}
        assert c.post("/api/v1/telemetry", json=body, headers=vib1).status_code == 200
    history = c.get("/api/v1/angles?minutes=1").json()
    assert [a for _, a in history["vib-1"]] == [5.0, 5.0, 5.0]
    assert c.get("/api/v1/angles?minutes=0").status_code == 422


def test_over_vibration_that_builds_up_across_insertions_raises_an_alarm(site):
    """Three insertions on the same spot, each within the dwell window (25 s), add up to
    75 s there, past the cell limit (60 s): an ``over_vibrated`` alarm, once.  Before:
    3 750 over-vibrated cells and no alarm."""
    from tests.server.test_ingest_rules import insertion

    c, app, store, vib1 = site
    for seq in (1, 2, 3):
        body = {**insertion(seq), "block_id": "B7", "rods_xy_m": [[5.0, 3.0], [5.8, 3.0]]}
        body.update(
            start_s=body["start_s"] + 100 * seq, end_s=body["end_s"] + 100 * seq, dwell_s=25.0
        )
        assert c.post("/api/v1/insertions", json=body, headers=vib1).status_code == 200
    kinds = [a["kind"] for a in c.get("/api/v1/alarms?block_id=B7").json()]
    assert kinds.count("over_vibrated") == 1 and "dwell_long" not in kinds, kinds
