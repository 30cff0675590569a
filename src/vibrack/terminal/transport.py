"""Sending the outbox: MQTT (QoS 1, last-will "offline") or HTTP POST as the fallback.

Both send the pending messages oldest first and mark them acknowledged only on the
server's word (the MQTT ``acks`` topic, or a 200 answer), so a dropped link, a broker
restart or a server restart loses nothing: the outbox still holds the message and the
next :meth:`flush` sends it again (the server ignores the duplicate).  A message the
server refuses for good (its content, not the link or the token) becomes a dead letter
in the outbox with the server's reason, and the messages behind it go on.
"""

from __future__ import annotations

import json
import threading
import time

from vibrack.terminal.outbox import Outbox

TOPIC_FOR_KIND = {"insertion": "insertions", "telemetry": "telemetry"}
#: HTTP answers that refuse a message for good: a conflicting resend (409), too large
#: (413), invalid for the server (422: a field, the block, the time window, a rod
#: outside the block).  401 (our token) and 5xx are not the message's fault: retried.
PERMANENT_HTTP = frozenset({409, 413, 422})


class MqttSender:
    """Publishes the outbox to ``vibrack/<machine>/<kind>`` and listens for acks.

    ``access`` (``server.broker.BrokerAccess``): TLS and the vehicle's broker account.
    With an account the broker vouches for the topic, and the token is left out of every
    payload (the server runs with ``--mqtt-broker-acl``); without one each message
    carries ``token``."""

    def __init__(
        self,
        outbox: Outbox,
        token: str | None,
        host: str = "127.0.0.1",
        port: int = 1883,
        resend_after_s: float = 15.0,
        access=None,
    ):
        import paho.mqtt.client as mqtt

        if token is None and (access is None or access.username is None):
            raise ValueError("give the vehicle's token, or a broker account (access)")
        self.outbox = outbox
        self.token = None if access is not None and access.username else token
        m = outbox.machine
        self.client = mqtt.Client(
            mqtt.CallbackAPIVersion.VERSION2, client_id=f"vibrack-terminal-{m}", clean_session=False
        )
        self.client.will_set(f"vibrack/{m}/status", "offline", qos=1, retain=True)
        if access is not None:
            access.apply(self.client)
        self.client.on_connect = self._on_connect
        self.client.on_message = self._on_ack
        self.client.reconnect_delay_set(min_delay=1, max_delay=16)
        self.acked = threading.Event()
        self.host, self.port = host, port
        # message id -> when it was last published: a message waiting for its ack is not
        # published again before resend_after_s (else a slow server drowns in duplicates)
        self.inflight: dict[str, float] = {}
        self.resend_after_s = resend_after_s

    def start(self) -> None:
        self.client.connect_async(self.host, self.port, keepalive=15)
        self.client.loop_start()

    def stop(self) -> None:
        self.client.loop_stop()
        self.client.disconnect()

    def _on_connect(self, client, *_):
        m = self.outbox.machine
        client.subscribe(f"vibrack/{m}/acks", qos=1)
        client.publish(f"vibrack/{m}/status", "online", qos=1, retain=True)
        self.inflight.clear()  # after a reconnect, send whatever is still pending

    def _on_ack(self, _client, _userdata, message) -> None:
        """``{"ack": [ids], "rejected": {id: reason}}`` from the server's ingest."""
        try:
            answer = json.loads(message.payload)
            ids = [i for i in answer.get("ack", []) if isinstance(i, str)]
            rejected = {
                i: str(r) for i, r in (answer.get("rejected") or {}).items() if isinstance(i, str)
            }
        except (ValueError, AttributeError, TypeError):
            return
        self.outbox.ack(ids)
        for i, reason in rejected.items():
            self.outbox.reject(i, reason)
        for i in [*ids, *rejected]:
            self.inflight.pop(i, None)
        self.acked.set()

    def flush(self, limit: int = 200) -> int:
        """Publish up to ``limit`` pending messages; returns how many were handed to the client."""
        if not self.client.is_connected():
            return 0
        now = time.monotonic()
        pending = [
            m
            for m in self.outbox.pending(limit)
            if now - self.inflight.get(m.message_id, -1e9) >= self.resend_after_s
        ]
        for msg in pending:
            self.inflight[msg.message_id] = now
            body = msg.body if self.token is None else {**msg.body, "token": self.token}
            self.client.publish(
                f"vibrack/{self.outbox.machine}/{TOPIC_FOR_KIND[msg.kind]}", json.dumps(body), qos=1
            )
        self.outbox.mark_attempt([m.message_id for m in pending])
        return len(pending)


class HttpSender:
    """POSTs the outbox to the server (``/api/v1/insertions`` | ``/api/v1/telemetry``)."""

    def __init__(
        self, outbox: Outbox, token: str, base_url: str, client=None, timeout_s: float = 5.0
    ):
        import httpx

        self.outbox = outbox
        self.client = client or httpx.Client(base_url=base_url, timeout=timeout_s)
        self.client.headers["Authorization"] = f"Bearer {token}"

    def flush(self, limit: int = 200) -> int:
        """Send pending messages until the link or the server fails; returns how many the
        server acknowledged.  A message refused for good (``PERMANENT_HTTP``, or 403: sent
        for another machine) is kept as a dead letter and the next one is sent."""
        import httpx

        sent = 0
        for msg in self.outbox.pending(limit):
            path = f"/api/v1/{TOPIC_FOR_KIND[msg.kind]}"
            try:
                r = self.client.post(path, json=msg.body)
            except httpx.HTTPError:
                break  # link down: keep everything for the next flush
            self.outbox.mark_attempt([msg.message_id])
            if r.status_code == 200:
                self.outbox.ack([msg.message_id])
                sent += 1
            elif r.status_code in PERMANENT_HTTP or r.status_code == 403:
                self.outbox.reject(msg.message_id, f"HTTP {r.status_code}: {_detail(r)}")
            else:
                break  # 401 (our token) or 5xx: nothing behind it would pass either
        return sent


def _detail(response) -> str:
    try:
        return str(response.json().get("detail", response.text))[:300]
    except ValueError:
        return response.text[:300]
