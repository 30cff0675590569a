"""The dashboard's API: operator login for write actions, alarms as they happen,
commands to a simulated machine, camera frames, the live feed, schema migration."""

import asyncio

import cv2
import numpy as np
import pytest

fastapi = pytest.importorskip("fastapi")
from fastapi.testclient import TestClient  # noqa: E402

from tests.server.wire import NOW, ids  # noqa: E402
from vibrack.server.app import create_app  # noqa: E402
from vibrack.server.live import LiveFeed  # noqa: E402


@pytest.fixture
def site(store):
    store.add_block("B7", "block 7", [[0, 0], [20, 0], [20, 6], [0, 6]])
    token = store.add_vehicle("vib-1")
    other = store.add_vehicle("vib-2")
    store.add_operator("ana", "correct horse")
    c = TestClient(create_app(store, public_read=True))
    return c, store, {"Authorization": f"Bearer {token}"}, {"Authorization": f"Bearer {other}"}


def insertion(seq, x=3.0, dwell=20.0, deep=True):
    return {
        **ids("vib-1", seq),
        "block_id": "B7",
        "start_s": NOW + 60 * seq,
        "end_s": NOW + 60 * seq + dwell + 5,
        "dwell_s": dwell,
        "rods_xy_m": [[x, 2.0], [x + 0.8, 2.0], [x, 2.6], [x + 0.8, 2.6]],
        "depth_ok": [deep] * 4,
        "max_depth_m": 0.6,
    }


def telemetry(seq, simulated=True):
    return {
        **ids("vib-1", seq),
        "t_s": NOW + seq,
        "position_m": [0.0, 0.0, 0.0],
        "gnss_fix": 4,
        "heading_deg": 10.0,
        "boom_deg": -20.0,
        "stick_deg": 30.0,
        "rack_angle_deg": 5.0,
        "simulated": simulated,
    }


def login(c, password="correct horse"):
    return c.post("/api/v1/login", json={"name": "ana", "password": password})


def test_page_and_vendored_plotly_are_served(site):
    c, *_ = site
    page = c.get("/")
    assert page.status_code == 200 and 'src="/static/vendor/plotly.min.js"' in page.text
    js = c.get("/static/vendor/plotly.min.js")
    assert js.status_code == 200 and len(js.content) > 1_000_000 and b"plotly" in js.content[:2000]
    assert c.get("/static/dashboard.js").status_code == 200


def test_alarms_raised_once_and_acknowledged_only_by_a_logged_in_operator(site):
    c, store, vib1, _ = site
    assert (
        c.post("/api/v1/insertions", json=insertion(1, dwell=45.0), headers=vib1).status_code == 200
    )
    assert c.post("/api/v1/insertions", json=insertion(1, dwell=45.0), headers=vib1).json()[
        "duplicate"
    ]
    c.post("/api/v1/insertions", json=insertion(2, x=6.0, deep=False), headers=vib1)
    kinds = [a["kind"] for a in c.get("/api/v1/alarms?block_id=B7").json()]
    assert kinds == ["dwell_long", "shallow"]
    c.post("/api/v1/insertions", json=insertion(3, x=12.0), headers=vib1)  # moves on
    kinds = [a["kind"] for a in c.get("/api/v1/alarms?block_id=B7").json()]
    assert kinds == ["dwell_long", "shallow", "left_under"]  # the shallow spot stays missed
    alarm = c.get("/api/v1/alarms").json()[0]
    assert c.post(f"/api/v1/alarms/{alarm['id']}/ack").status_code == 401
    assert login(c, "wrong password").status_code == 401
    assert login(c).status_code == 200 and c.get("/api/v1/me").json()["operator"] == "ana"
    assert c.post(f"/api/v1/alarms/{alarm['id']}/ack").json()["ack_by"] == "ana"
    assert c.post(f"/api/v1/alarms/{alarm['id']}/ack").status_code == 404  # already
    c.post("/api/v1/logout")
    assert c.get("/api/v1/me").json()["operator"] is None


def test_a_short_dwell_left_behind_is_an_under_vibrated_spot(site):
    c, _, vib1, _ = site
    c.post("/api/v1/insertions", json=insertion(1, dwell=8.0), headers=vib1)
    c.post("/api/v1/insertions", json=insertion(2, x=3.8), headers=vib1)  # next to it: not left
    assert [a["kind"] for a in c.get("/api/v1/alarms").json()] == ["dwell_short"]
    c.post("/api/v1/insertions", json=insertion(3, x=12.0), headers=vib1)
    left = [a for a in c.get("/api/v1/alarms").json() if a["kind"] == "left_under"]
    assert len(left) == 1 and left[0]["x_m"] < 4.0  # at the first insertion, not the second
    statuses = [i["status"] for i in c.get("/api/v1/blocks/B7/insertions").json()]
    assert statuses == ["short", "ok", "ok"]


def test_commands_need_an_operator_and_a_simulated_machine(site):
    c, _, vib1, vib2 = site
    cmd = {"action": "goto", "x_m": 9.0, "y_m": 1.0, "angle_deg": 20.0}
    assert c.post("/api/v1/machines/vib-1/commands", json=cmd).status_code == 401
    login(c)
    assert c.post("/api/v1/machines/vib-1/commands", json=cmd).status_code == 409  # not seen
    c.post("/api/v1/telemetry", json=telemetry(1, simulated=False), headers=vib1)
    assert c.post("/api/v1/machines/vib-1/commands", json=cmd).status_code == 409  # real
    c.post("/api/v1/telemetry", json=telemetry(2), headers=vib1)
    assert c.post("/api/v1/machines/vib-1/commands", json={"action": "goto"}).status_code == 422
    assert c.post("/api/v1/machines/vib-1/commands", json={"action": "fly"}).status_code == 422
    cid = c.post("/api/v1/machines/vib-1/commands", json=cmd).json()["id"]
    got = c.get("/api/v1/machines/vib-1/commands?after=0", headers=vib1).json()
    assert [g["id"] for g in got] == [cid] and got[0]["body"]["angle_deg"] == 20.0
    assert got[0]["by"] == "ana"
    assert c.get(f"/api/v1/machines/vib-1/commands?after={cid}", headers=vib1).json() == []
    assert c.get("/api/v1/machines/vib-1/commands", headers=vib2).status_code == 403
    assert c.get("/api/v1/machines/vib-1/commands").status_code == 401
    m = c.get("/api/v1/machines").json()
    assert m[0]["machine"] == "vib-1" and m[0]["simulated"] is True


def test_camera_frames_are_jpeg_from_the_machine_itself(site):
    c, _, vib1, vib2 = site
    ok, jpeg = cv2.imencode(".jpg", np.full((32, 32, 3), 128, np.uint8))
    assert ok
    url = "/api/v1/machines/vib-1/camera"
    assert c.get(url + ".jpg").status_code == 404
    assert c.put(url, content=jpeg.tobytes(), headers=vib2).status_code == 403
    assert c.put(url, content=b"not a jpeg", headers=vib1).status_code == 422
    assert c.put(url, content=jpeg.tobytes(), headers=vib1).status_code == 200
    got = c.get(url + ".jpg")
    assert got.headers["content-type"] == "image/jpeg" and got.content == jpeg.tobytes()


def test_live_feed_streams_in_order_and_resumes_after_last_event_id():
    feed = LiveFeed(ring=10)
    for k in range(3):
        feed.publish("telemetry", {"machine": "m", "t_s": k})

    async def read(last_id, n):
        out, calls = [], 0

        async def disconnected():
            nonlocal calls
            calls += 1
            return calls > n

        async for chunk in feed.stream(last_id, disconnected):
            out.append(chunk)
        return "".join(out)

    text = asyncio.run(read(1, 1))
    assert "id: 2\nevent: telemetry" in text and "id: 3\n" in text and "id: 1\n" not in text
    assert feed.machines["m"]["t_s"] == 2
    for k in range(20):  # the ring keeps the last 10
        feed.publish("alarm", {"k": k})
    assert [e[0] for e in feed.since(0)] == list(range(14, 24))


def test_a_version_1_database_is_migrated(tmp_path):
    from sqlalchemy import create_engine, insert, inspect

    from vibrack.server import store as store_mod

    url = f"sqlite:///{tmp_path / 'old.db'}"
    eng = create_engine(url)
    store_mod.schema_version.create(eng)
    for table in store_mod.MIGRATIONS[1]:
        table.create(eng)
    with eng.begin() as conn:
        conn.execute(insert(store_mod.schema_version).values(version=1))
    s = store_mod.Store(url)
    assert (
        s.migrate() == max(store_mod.MIGRATIONS) and "alarms" in inspect(s.engine).get_table_names()
    )
    s.close()
