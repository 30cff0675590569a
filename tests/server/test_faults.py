"""Faults: the broker stops mid-run and comes back, the server is killed and restarted
(insertions made meanwhile), the terminal's link is down for a while, then it restarts
on a fresh outbox, and a second vehicle is revoked mid-run; afterwards the server holds
every insertion exactly once and none the revoked vehicle sent after, on SQLite and on
PostgreSQL.  Runs a private Mosquitto on a free loopback port (so the site broker is
left alone) and the server as its own process."""

import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.server.wire import queue_insertions

pytest.importorskip("paho.mqtt")
MOSQUITTO = shutil.which("mosquitto") or (
    "/usr/sbin/mosquitto" if Path("/usr/sbin/mosquitto").exists() else None
)
pytestmark = pytest.mark.skipif(
    MOSQUITTO is None, reason="no mosquitto binary to run a private broker"
)


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait(cond, timeout=15.0):
    end = time.time() + timeout
    while time.time() < end:
        if cond():
            return True
        time.sleep(0.1)
    return False


def start_broker(port, tmp_path):
    conf = tmp_path / "mosquitto.conf"
    conf.write_text(
        f"listener {port} 127.0.0.1\nallow_anonymous true\npersistence true\n"
        f"persistence_location {tmp_path}/\n"
    )
    return subprocess.Popen(
        [MOSQUITTO, "-c", str(conf)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )


def start_server(db, mqtt_port, http_port, log_dir, *extra):
    """``vibrack serve`` as its own process, ingesting from the private broker; ``extra``:
    more command-line options (``--mqtt-group``)."""
    args = ["vibrack", "serve", "--db", db, "--port", str(http_port)]
    args += ["--mqtt", f"127.0.0.1:{mqtt_port}", *extra]
    code = f"import sys; from vibrack.cli import main; sys.argv={args!r}; main()"
    log = open(Path(log_dir) / f"server-{http_port}.log", "a")  # noqa: SIM115 - the child keeps it
    return subprocess.Popen([sys.executable, "-c", code], stdout=log, stderr=log)


def test_every_insertion_arrives_exactly_once_through_faults(tmp_path, store_url):
    from vibrack.server.store import Store
    from vibrack.terminal.outbox import Outbox
    from vibrack.terminal.transport import MqttSender

    mqtt_port, http_port = free_port(), free_port()
    db = store_url
    store = Store(db)
    store.add_block("B1", "b", [[0, 0], [50, 0], [50, 50], [0, 50]])
    token = store.add_vehicle("vib-f")
    broker = start_broker(mqtt_port, tmp_path)
    server = start_server(db, mqtt_port, http_port, tmp_path)
    box = Outbox(tmp_path / "outbox.db", "vib-f")
    sender = MqttSender(box, token, "127.0.0.1", mqtt_port)
    sender.start()

    def pump(seconds):
        end = time.time() + seconds
        while time.time() < end:
            sender.flush()
            time.sleep(0.2)

    try:
        assert wait(sender.client.is_connected)
        time.sleep(1.5)  # the server's subscriber comes up
        queue_insertions(box, 10)
        pump(2)
        broker.terminate()
        broker.wait(5)  # the broker stops mid-run
        queue_insertions(box, 10)
        pump(2)
        broker = start_broker(mqtt_port, tmp_path)
        pump(4)
        server.kill()
        server.wait(5)  # the server dies
        queue_insertions(box, 10)
        pump(2)
        server = start_server(db, mqtt_port, http_port, tmp_path)
        time.sleep(2)
        sender.stop()  # the terminal's link is down
        queue_insertions(box, 10)
        time.sleep(2)
        sender = MqttSender(box, token, "127.0.0.1", mqtt_port)
        sender.start()
        assert wait(sender.client.is_connected)
        assert wait(
            lambda: (sender.flush() or True) and box.counts()["pending"] == 0, timeout=40
        ), box.counts()
        rows = Store(db).insertions("B1")
        ids = [r["message_id"] for r in rows]
        assert len(ids) == 40 and len(set(ids)) == 40
        # the terminal restarted on a fresh outbox (a replaced disk): it numbers from 1
        # again, under a new identity, and its messages are stored, not taken for resends
        sender.stop()
        box = Outbox(tmp_path / "fresh-outbox.db", "vib-f")
        queue_insertions(box, 5, first=40)  # other rods than the first outbox's
        assert box.pending()[0].message_id.endswith(":1")
        sender = MqttSender(box, token, "127.0.0.1", mqtt_port)
        sender.start()
        assert wait(sender.client.is_connected)
        assert wait(lambda: (sender.flush() or True) and box.counts()["pending"] == 0, timeout=40)
        ids = [r["message_id"] for r in Store(db).insertions("B1")]
        assert len(ids) == 45 and len(set(ids)) == 45
        # a second machine is revoked mid-run (``vibrack vehicles revoke`` from another
        # process): what it sent before stays, what it sends after is refused, and its
        # outbox keeps those (no acknowledgement), nothing stored for them
        from vibrack.server.vehicles import REVOCATION_CHECK_S

        token_r = store.add_vehicle("vib-r")
        box_r = Outbox(tmp_path / "revoked-outbox.db", "vib-r")
        sender_r = MqttSender(box_r, token_r, "127.0.0.1", mqtt_port)
        sender_r.start()
        assert wait(sender_r.client.is_connected)
        queue_insertions(box_r, 3, first=60)
        assert wait(lambda: (sender_r.flush() or True) and box_r.counts()["pending"] == 0)
        assert Store(db).revoke("vib-r")
        time.sleep(REVOCATION_CHECK_S + 0.5)
        queue_insertions(box_r, 3, first=70)
        end = time.time() + 4
        while time.time() < end:
            sender_r.flush()
            time.sleep(0.2)
        sender_r.stop()
        rows = [r for r in Store(db).insertions("B1") if r["machine"] == "vib-r"]
        assert len(rows) == 3 and box_r.counts()["pending"] == 3
        assert Store(db).counts().rejected.get("unauthenticated", 0) >= 3
    finally:
        sender.stop()
        server.kill()
        broker.terminate()
