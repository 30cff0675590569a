"""The HTTP API: authentication, validation, idempotency, coverage."""

import json

import pytest

fastapi = pytest.importorskip("fastapi")
from fastapi.testclient import TestClient  # noqa: E402

from tests.server.wire import NOW, ids  # noqa: E402
from vibrack.server.app import MAX_BODY_BYTES, create_app  # noqa: E402


@pytest.fixture
def client(store):
    store.add_block("B7", "block 7, lift 12", [[0, 0], [10, 0], [10, 6], [0, 6]], layer=12)
    token = store.add_vehicle("vib-1")
    c = TestClient(create_app(store, public_read=True))
    c.headers.update({"Authorization": f"Bearer {token}"})
    return c, store


def body(seq, **kw):
    b = {
        **ids("vib-1", seq),
        "block_id": "B7",
        "start_s": NOW + 100.0 * seq,
        "end_s": NOW + 100.0 * seq + 25,
        "dwell_s": 20.0,
        "rods_xy_m": [[2.0, 2.0], [2.8, 2.0]],
        "depth_ok": [True, True],
        "max_depth_m": 0.6,
    }
    b.update(kw)
    return b


def test_ingest_is_idempotent_and_feeds_coverage(client):
    c, store = client
    r = c.post("/api/v1/insertions", json=body(1))
    assert r.status_code == 200 and r.json() == {
        "ack": ids("vib-1", 1)["message_id"],
        "duplicate": False,
    }
    assert c.post("/api/v1/insertions", json=body(1)).json()["duplicate"] is True
    cov = c.get("/api/v1/blocks/B7/coverage").json()
    assert cov["kpis"]["insertions"] == 1 and cov["kpis"]["covered_pct"] > 0
    assert store.counts().insertions == 1


@pytest.mark.parametrize(
    "headers, status, reason",
    [
        ({"Authorization": ""}, 401, "unauthenticated"),
        ({"Authorization": "Bearer vib-1.nope"}, 401, "unauthenticated"),
    ],
)
def test_unauthenticated_is_401_and_stores_nothing(client, headers, status, reason):
    c, store = client
    r = c.post("/api/v1/insertions", json=body(1), headers=headers)
    assert r.status_code == status
    assert store.counts().insertions == 0 and store.counts().rejected[reason] == 1


@pytest.mark.parametrize(
    "payload, status, reason",
    [
        (b"{not json", 422, "invalid_json"),
        (json.dumps(body(1, dwell_s="long")).encode(), 422, "invalid_body"),
        (json.dumps(body(1, block_id="B99")).encode(), 422, "unknown_block"),
        (json.dumps({**body(1), **ids("vib-2", 1)}).encode(), 403, "wrong_vehicle"),
        (b" " * (MAX_BODY_BYTES + 1), 413, "too_large"),
    ],
)
def test_bad_bodies_are_rejected_counted_and_not_stored(client, payload, status, reason):
    c, store = client
    r = c.post("/api/v1/insertions", content=payload, headers={"Content-Type": "application/json"})
    assert r.status_code == status, r.text
    assert store.counts().insertions == 0 and store.counts().rejected.get(reason) == 1


def test_health_and_openapi(client):
    c, _ = client
    assert c.get("/api/health").json()["status"] == "ok"
    paths = c.get("/openapi.json").json()["paths"]
    assert "/api/v1/insertions" in paths and "/api/v1/blocks/{block_id}/coverage" in paths


def test_http_sender_drains_the_outbox_and_survives_a_dead_link(client, tmp_path):
    import httpx

    from vibrack.terminal.outbox import Outbox
    from vibrack.terminal.transport import HttpSender

    c, store = client
    box = Outbox(tmp_path / "o.db", "vib-1")
    for k in range(5):
        box.put(
            "insertion",
            {
                "block_id": "B7",
                "start_s": NOW + 10.0 * k,
                "end_s": NOW + 10.0 * k + 5,
                "dwell_s": 4.0,
                "rods_xy_m": [[1.0, 2.0]],
                "depth_ok": [True],
                "max_depth_m": 0.6,
            },
        )

    class Dead(httpx.Client):
        def post(self, *a, **k):
            raise httpx.ConnectError("link down")

    token = c.headers["Authorization"].split(" ", 1)[1]
    assert HttpSender(box, token, "http://x", client=Dead()).flush() == 0
    assert box.counts()["pending"] == 5  # nothing lost while the link is down
    assert HttpSender(box, token, "http://testserver", client=c).flush() == 5
    assert box.counts()["pending"] == 0 and store.counts().insertions == 5


def test_coverage_geojson_is_rfc7946(store):
    store.add_block("G1", "geo", [[0, 0], [8, 0], [8, 4], [0, 4]], origin_lonlat=(102.5, 26.9))
    token = store.add_vehicle("vib-1")
    c = TestClient(create_app(store, public_read=True))
    c.headers.update({"Authorization": f"Bearer {token}"})
    assert c.post("/api/v1/insertions", json=body(1, block_id="G1")).status_code == 200
    r = c.get("/api/v1/blocks/G1/coverage.geojson")
    assert r.headers["content-type"].startswith("application/geo+json")
    doc = r.json()
    assert doc["type"] == "FeatureCollection"
    kinds = [f["properties"]["kind"] for f in doc["features"]]
    assert kinds[0] == "block" and "missed_zone" in kinds and kinds.count("rod") == 2
    ring = doc["features"][0]["geometry"]["coordinates"][0]
    assert ring[0] == ring[-1] and all(
        102.4 < lon < 102.6 and 26.8 < lat < 27.0 for lon, lat in ring
    )
    area2 = sum(x0 * y1 - x1 * y0 for (x0, y0), (x1, y1) in zip(ring, ring[1:], strict=False))
    assert area2 > 0  # counter-clockwise exterior ring


def test_geojson_zones_have_holes_and_every_status_is_exported(client):
    """Before: missed zones were outer outlines only, so an ok insertion in the middle of
    a block sat inside a "missed" polygon; under and over zones were not exported."""
    from shapely.geometry import Point, shape

    c, _ = client
    ok = body(1, rods_xy_m=[[5.0, 3.0], [5.8, 3.0]], depth_ok=[True, True])
    short = body(2, rods_xy_m=[[1.5, 1.5]], depth_ok=[True], dwell_s=5.0, end_s=NOW + 230)
    long_ = body(3, rods_xy_m=[[8.5, 1.5]], depth_ok=[True], dwell_s=80.0, end_s=NOW + 390)
    for b in (ok, short, long_):
        assert c.post("/api/v1/insertions", json=b).status_code == 200, b
    features = c.get("/api/v1/blocks/B7/coverage.geojson").json()["features"]
    kinds = {f["properties"]["kind"] for f in features}
    assert {"missed_zone", "under_zone", "over_zone"} <= kinds
    missed = [shape(f["geometry"]) for f in features if f["properties"]["kind"] == "missed_zone"]
    assert all(z.is_valid for z in missed)
    assert any(
        f["properties"]["holes"] >= 1 for f in features if f["properties"]["kind"] == "missed_zone"
    )
    for x, y in ok["rods_xy_m"]:
        assert not any(z.contains(Point(x, y)) for z in missed), (x, y)
    under = [shape(f["geometry"]) for f in features if f["properties"]["kind"] == "under_zone"]
    assert any(z.contains(Point(1.5, 1.5)) for z in under)
