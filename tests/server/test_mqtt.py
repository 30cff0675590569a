"""MQTT ingest through the real Mosquitto on loopback: acked once stored, nothing lost,
resends stored once, a bad token dropped."""

import time

import pytest

from tests.server.conftest import broker_up
from tests.server.wire import NOW

pytest.importorskip("paho.mqtt")


pytestmark = pytest.mark.skipif(
    not broker_up(), reason="no MQTT broker on 127.0.0.1:1883 (Mosquitto)"
)


def wait(cond, timeout=10.0):
    end = time.time() + timeout
    while time.time() < end:
        if cond():
            return True
        time.sleep(0.05)
    return False


def deliver(sender, ingest, box) -> None:
    """Once the terminal and the ingest are both on the broker, send the outbox and wait
    until the server has answered for every message (acknowledged or refused)."""
    assert wait(lambda: sender.client.is_connected() and ingest.subscribed)
    time.sleep(0.3)
    sender.flush()
    assert wait(lambda: box.counts()["pending"] == 0), box.counts()


def test_outbox_over_mqtt_is_stored_once_and_acknowledged(tmp_path, store_url):
    from vibrack.server.mqtt_ingest import MqttIngest
    from vibrack.server.store import Store
    from vibrack.terminal.outbox import Outbox
    from vibrack.terminal.transport import MqttSender

    store = Store(store_url)
    store.add_block("B1", "b", [[0, 0], [10, 0], [10, 10], [0, 10]])
    machine = f"vib-{int(time.time() * 1000) % 100000}"
    token = store.add_vehicle(machine)
    ingest = MqttIngest(store, client_id=f"ingest-{machine}")
    ingest.start()
    box = Outbox(tmp_path / "o.db", machine)
    for k in range(20):
        box.put(
            "insertion",
            {
                "block_id": "B1",
                "start_s": NOW + 10.0 * k,
                "end_s": NOW + 10.0 * k + 5,
                "dwell_s": 4.0,
                "rods_xy_m": [[1.0 + k * 0.3, 2.0]],
                "depth_ok": [True],
                "max_depth_m": 0.6,
            },
        )
    sender = MqttSender(box, token)
    sender.start()
    try:
        assert wait(lambda: sender.client.is_connected() and ingest.client.is_connected())
        time.sleep(0.3)  # let both subscriptions settle
        sender.flush()
        assert wait(lambda: box.counts()["pending"] == 0), box.counts()
        assert store.counts().insertions == 20
        # a resend of everything (as after a lost ack) stores nothing new
        for m in box._db.execute("SELECT message_id FROM outbox").fetchall():
            box._db.execute("UPDATE outbox SET acked_s = NULL WHERE message_id = ?", m)
        sender.flush()
        assert wait(lambda: box.counts()["pending"] == 0)
        assert store.counts().insertions == 20
        # a message with a wrong token is dropped and counted, never acknowledged
        bad = MqttSender(Outbox(tmp_path / "b.db", machine), token + "x")
        bad.outbox.put(
            "insertion",
            {
                "block_id": "B1",
                "start_s": NOW + 1.0,
                "end_s": NOW + 2.0,
                "dwell_s": 1.0,
                "rods_xy_m": [[1.0, 1.0]],
                "depth_ok": [True],
                "max_depth_m": 0.6,
            },
        )
        bad.start()
        assert wait(bad.client.is_connected)
        bad.flush()
        assert wait(lambda: store.counts().rejected.get("unauthenticated", 0) >= 1)
        assert bad.outbox.counts()["pending"] == 1 and store.counts().insertions == 20
        bad.stop()
    finally:
        sender.stop()
        ingest.stop()


def test_a_refused_message_comes_back_as_a_dead_letter_and_the_rest_go_on(tmp_path, store_url):
    """Over MQTT the ingest answers a message it refuses for good (here: no such block, a
    rod 1 000 km away) with its reason; the terminal keeps it as a dead letter instead of
    resending it forever, and the messages behind it are stored."""
    from vibrack.server.mqtt_ingest import MqttIngest
    from vibrack.server.store import Store
    from vibrack.terminal.outbox import Outbox
    from vibrack.terminal.transport import MqttSender

    store = Store(store_url)
    store.add_block("B1", "b", [[0, 0], [10, 0], [10, 10], [0, 10]])
    machine = f"vib-d{int(time.time() * 1000) % 100000}"
    token = store.add_vehicle(machine)
    ingest = MqttIngest(store)
    ingest.start()
    box = Outbox(tmp_path / "o.db", machine)
    for k, (block, x) in enumerate([("B9", 1.0), ("B1", 1e6), ("B1", 1.0), ("B1", 2.0)]):
        box.put(
            "insertion",
            {
                "block_id": block,
                "start_s": NOW + 10.0 * k,
                "end_s": NOW + 10.0 * k + 5,
                "dwell_s": 4.0,
                "rods_xy_m": [[x, 2.0]],
                "depth_ok": [True],
                "max_depth_m": 0.6,
            },
        )
    sender = MqttSender(box, token)
    sender.start()
    try:
        deliver(sender, ingest, box)
        assert box.counts() == {"total": 4, "pending": 0, "acked": 2, "dead": 2}
        reasons = sorted(d.reason.split(":")[0] for d in box.dead_letters())
        assert reasons == ["outside_block", "unknown_block"]
        assert store.counts().insertions == 2
    finally:
        sender.stop()
        ingest.stop()
        store.close()


def test_a_site_that_keeps_every_record_gets_an_outside_insertion_stored_flagged(
    tmp_path, store_url
):
    """``--outside-block flag`` over MQTT: the insertion 1 000 km off is acknowledged,
    stored with its flag and its alarm, and kept off the coverage grid."""
    from vibrack.server.block_state import SiteState
    from vibrack.server.ingest_rules import IngestPolicy
    from vibrack.server.mqtt_ingest import MqttIngest
    from vibrack.server.store import Store
    from vibrack.terminal.outbox import Outbox
    from vibrack.terminal.transport import MqttSender

    store = Store(store_url)
    store.add_block("B1", "b", [[0, 0], [10, 0], [10, 10], [0, 10]])
    machine = f"vib-g{int(time.time() * 1000) % 100000}"
    token = store.add_vehicle(machine)
    site = SiteState(store)
    ingest = MqttIngest(store, policy=IngestPolicy(outside_block="flag"))
    ingest.start()
    box = Outbox(tmp_path / "o.db", machine)
    for k, x in enumerate((1.0, 1e6)):
        box.put("insertion", {"block_id": "B1", "start_s": NOW + 10.0 * k,
                              "end_s": NOW + 10.0 * k + 5, "dwell_s": 4.0,
                              "rods_xy_m": [[x, 2.0]], "depth_ok": [True], "max_depth_m": 0.6})  # fmt: skip
    sender = MqttSender(box, token)
    sender.start()
    try:
        deliver(sender, ingest, box)
        assert box.counts()["acked"] == 2 and box.counts()["dead"] == 0
        flags = sorted(bool(r["flag"]) for r in store.insertions("B1"))
        assert flags == [False, True]
        assert site.grid("B1").kpis()["insertions"] == 1
        assert [a["kind"] for a in store.alarms("B1")].count("outside_block") == 1
    finally:
        sender.stop()
        ingest.stop()
        store.close()
