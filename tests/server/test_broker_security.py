"""The broker's own security, on a private Mosquitto with TLS (a CA made by the test), a
password file and the ACL of ``vibrack broker-acl``: a vehicle cannot publish as
another, a stranger cannot connect, nobody reads another vehicle's acks, no token
travels in a payload, and a vehicle revoked mid-run is refused.  Before: every MQTT
message carried its vehicle's token in clear text, and anyone on the network could
subscribe to ``vibrack/#`` and read them."""

import json
import subprocess
import sys
import threading
import time

import pytest

from tests.conftest import REPO
from tests.server.test_faults import free_port, wait
from tests.server.wire import NOW

sys.path.insert(0, str(REPO / "benchmarks"))
from secure_broker import (  # noqa: E402
    MOSQUITTO,
    MOSQUITTO_PASSWD,
    OPENSSL,
    SecureBroker,
    make_ca_and_certificate,
)

mqtt = pytest.importorskip("paho.mqtt.client")
pytestmark = pytest.mark.skipif(
    None in (MOSQUITTO, OPENSSL, MOSQUITTO_PASSWD),
    reason="needs mosquitto, mosquitto_passwd and openssl (Debian: mosquitto, openssl)",
)
ACCOUNTS = {"vibrack-server": "server-secret-1", "vib-1": "vib-1-secret", "vib-2": "vib-2-secret"}


@pytest.fixture
def secure_broker(tmp_path):
    broker = SecureBroker(tmp_path, ACCOUNTS)
    broker.start()
    yield broker.port, broker.ca, tmp_path
    broker.stop()


def client(port, ca, user=None, password=None, tls=True):
    """A connected paho client and what it received ({topic: [payloads]})."""
    got: dict[str, list[bytes]] = {}
    lock = threading.Lock()
    connected = threading.Event()
    refused = []
    c = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id=f"t-{user}-{time.monotonic_ns()}")
    if tls:
        c.tls_set(ca_certs=str(ca))
    if user:
        c.username_pw_set(user, password)

    def on_connect(_c, _u, _f, reason, _p=None):
        (refused.append(reason) if reason.is_failure else connected.set())

    def on_message(_c, _u, msg):
        with lock:
            got.setdefault(msg.topic, []).append(msg.payload)

    c.on_connect, c.on_message = on_connect, on_message
    try:
        c.connect("127.0.0.1", port, keepalive=10)
    except OSError as err:
        refused.append(err)
    c.loop_start()
    return c, got, connected, refused


def test_a_vehicle_cannot_publish_as_another_nor_read_its_acks_and_strangers_stay_out(
    secure_broker,
):
    port, ca, _ = secure_broker
    server, seen, ok, _ = client(port, ca, "vibrack-server", ACCOUNTS["vibrack-server"])
    vib1, got1, ok1, _ = client(port, ca, "vib-1", ACCOUNTS["vib-1"])
    vib2, got2, ok2, _ = client(port, ca, "vib-2", ACCOUNTS["vib-2"])
    try:
        assert ok.wait(10) and ok1.wait(10) and ok2.wait(10)
        server.subscribe("vibrack/+/insertions", qos=1)
        vib1.subscribe("vibrack/vib-2/acks", qos=1)  # another vehicle's acks: denied
        vib2.subscribe("vibrack/vib-2/acks", qos=1)
        time.sleep(0.5)
        vib1.publish("vibrack/vib-2/insertions", b"forged", qos=1)  # as another vehicle
        vib1.publish("vibrack/vib-1/insertions", b"own", qos=1)
        server.publish("vibrack/vib-2/acks", b'{"ack": []}', qos=1)
        assert wait(lambda: "vibrack/vib-1/insertions" in seen and "vibrack/vib-2/acks" in got2)
        time.sleep(0.5)
        assert "vibrack/vib-2/insertions" not in seen  # the forged message never arrived
        assert "vibrack/vib-2/acks" not in got1
        # a stranger, a wrong password and a plain-text connection cannot connect
        for args in ((None, None), ("vib-1", "guess"), ("intruder", "x")):
            c, _, connected, refused = client(port, ca, *args)
            assert not connected.wait(2) and (refused or not c.is_connected()), args
            c.loop_stop()
        c, _, connected, _ = client(port, ca, "vib-1", ACCOUNTS["vib-1"], tls=False)
        assert not connected.wait(2)
        c.loop_stop()
    finally:
        for c in (server, vib1, vib2):
            c.loop_stop()
            c.disconnect()


def test_over_tls_with_accounts_no_token_travels_and_a_revoked_vehicle_is_refused(
    secure_broker, store_url
):
    from vibrack.server.broker import BrokerAccess
    from vibrack.server.mqtt_ingest import MqttIngest
    from vibrack.server.store import REVOCATION_CHECK_S, Store
    from vibrack.terminal.outbox import Outbox
    from vibrack.terminal.transport import MqttSender

    port, ca, d = secure_broker
    store = Store(store_url)
    store.add_block("B1", "b", [[0, 0], [40, 0], [40, 40], [0, 40]])
    store.add_vehicle("vib-1")  # registered; its token is not used over MQTT
    server_access = BrokerAccess.from_options(
        ca, "vibrack-server", d / "vibrack-server.password", True
    )
    ingest = MqttIngest(store, "127.0.0.1", port, access=server_access)
    sniffer, sniffed, ok, _ = client(port, ca, "vibrack-server", ACCOUNTS["vibrack-server"])
    box = Outbox(d / "outbox.db", "vib-1")
    sender = MqttSender(
        box, None, "127.0.0.1", port, resend_after_s=2.0,
        access=BrokerAccess.from_options(ca, "vib-1", d / "vib-1.password"),
    )  # fmt: skip

    def put(k):
        box.put("insertion", {"block_id": "B1", "start_s": NOW + 10.0 * k, "end_s": NOW + 10.0 * k + 5,
                              "dwell_s": 4.0, "rods_xy_m": [[1.0 + k, 2.0]], "depth_ok": [True],
                              "max_depth_m": 0.6})  # fmt: skip

    try:
        ingest.start()
        assert ok.wait(10)
        sniffer.subscribe("vibrack/+/insertions", qos=1)
        sender.start()
        assert wait(lambda: sender.client.is_connected() and ingest.subscribed, 15)
        time.sleep(0.5)
        for k in range(5):
            put(k)
        assert wait(lambda: (sender.flush() or True) and box.counts()["pending"] == 0, 20)
        assert store.counts().insertions == 5
        payloads = [json.loads(p) for p in sniffed.get("vibrack/vib-1/insertions", [])]
        assert payloads and all("token" not in p for p in payloads)
        # revoked mid-run: its later messages are refused (not stored, never acknowledged)
        Store(store_url).revoke("vib-1")
        time.sleep(REVOCATION_CHECK_S + 0.2)
        put(5)
        sender.flush()
        assert wait(lambda: store.counts().rejected.get("unauthenticated", 0) >= 1, 10)
        assert store.counts().insertions == 5 and box.counts()["pending"] == 1
    finally:
        sender.stop()
        ingest.stop()
        sniffer.loop_stop()
        store.close()


def test_the_server_speaks_https(tmp_path):
    """``vibrack serve --ssl-certfile --ssl-keyfile``: the dashboard and the HTTP ingest
    over TLS, verified against the site's CA."""
    import sys

    import httpx

    ca = make_ca_and_certificate(tmp_path)
    port = free_port()
    args = ["vibrack", "serve", "--db", f"sqlite:///{tmp_path / 's.db'}", "--port", str(port),
            "--ssl-certfile", str(tmp_path / "server.pem"), "--ssl-keyfile", str(tmp_path / "server.key")]  # fmt: skip
    code = f"import sys; from vibrack.cli import main; sys.argv={args!r}; main()"
    proc = subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    try:

        def up():
            try:
                return (
                    httpx.get(
                        f"https://127.0.0.1:{port}/api/health", verify=str(ca), timeout=2
                    ).status_code
                    == 200
                )
            except httpx.HTTPError:
                return False

        assert wait(up, 30)
        with pytest.raises(httpx.HTTPError):  # plain HTTP on the TLS port gets no answer
            httpx.get(f"http://127.0.0.1:{port}/api/health", timeout=2).raise_for_status()
    finally:
        proc.kill()
