"""Two ingest workers behind one broker, as "Scaling past one machine" runs them: both
stay connected, the broker deals the messages between them (MQTT 5 shared subscription,
a client id of its own each), one is killed mid-run, and every message is stored exactly
once, on SQLite and PostgreSQL.  Before: both workers used the client id
``vibrack-ingest`` over MQTT 3.1.1, and the broker dropped one for the other again and
again (46 times in 40 s)."""

import pytest

from tests.server.test_faults import MOSQUITTO, free_port, start_broker, start_server, wait
from tests.server.wire import queue_insertions

pytest.importorskip("paho.mqtt")
httpx = pytest.importorskip("httpx")
pytestmark = pytest.mark.skipif(
    MOSQUITTO is None, reason="no mosquitto binary to run a private broker"
)


def health(port):
    try:
        return httpx.get(f"http://127.0.0.1:{port}/api/health", timeout=2).json()
    except (httpx.HTTPError, ValueError):
        return {}


def test_two_workers_share_the_messages_and_lose_none_when_one_dies(tmp_path, store_url):
    from vibrack.server.store import Store
    from vibrack.terminal.outbox import Outbox
    from vibrack.terminal.transport import MqttSender

    store = Store(store_url)
    store.add_block("B1", "b", [[0, 0], [50, 0], [50, 50], [0, 50]])
    token = store.add_vehicle("vib-w")
    mqtt_port = free_port()
    ports = [free_port(), free_port()]
    broker = start_broker(mqtt_port, tmp_path)
    workers = [
        start_server(store_url, mqtt_port, p, tmp_path, "--mqtt-group", "ingest") for p in ports
    ]
    box = Outbox(tmp_path / "outbox.db", "vib-w")
    sender = MqttSender(box, token, "127.0.0.1", mqtt_port, resend_after_s=3.0)

    def drained(timeout):
        return wait(lambda: (sender.flush() or True) and box.counts()["pending"] == 0, timeout)

    try:
        assert wait(lambda: all(health(p).get("mqtt") == "subscribed" for p in ports), 60)
        ids = {health(p)["mqtt_client_id"] for p in ports}
        assert len(ids) == 2  # a client id each
        sender.start()
        assert wait(sender.client.is_connected)
        queue_insertions(box, 40)
        assert drained(30), box.counts()
        stored = [health(p)["mqtt_stored"] for p in ports]
        assert sum(stored) == 40 and min(stored) > 0, stored  # dealt between the two
        # both stayed connected all along: neither was dropped for the other
        assert all(health(p)["mqtt"] == "subscribed" for p in ports)
        workers[0].kill()  # one worker dies mid-run
        workers[0].wait(5)
        queue_insertions(box, 40)
        assert drained(60), box.counts()
        assert health(ports[1])["mqtt"] == "subscribed"
        rows = Store(store_url).insertions("B1")
        message_ids = [r["message_id"] for r in rows]
        assert len(message_ids) == 80 and len(set(message_ids)) == 80  # exactly once
    finally:
        sender.stop()
        for w in workers:
            w.kill()
        broker.terminate()
        store.close()
