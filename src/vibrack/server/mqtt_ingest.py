"""MQTT ingest: the server's subscriber on the site broker (Mosquitto), QoS 1.

Topics (``<m>`` = machine):
    vibrack/<m>/insertions, vibrack/<m>/telemetry   terminal -> server, JSON messages
    vibrack/<m>/acks                                server -> terminal, {"ack": [ids]}
    vibrack/<m>/status                              the terminal's "online" / last-will "offline"

A message is acknowledged on ``acks`` only once it is stored (or recognised as a
duplicate), so the terminal's outbox drops it only then; the broker's own QoS 1
PUBACK only says the broker has it.  Every message must carry its vehicle's token
(``"token"`` field) because MQTT topics are not authenticated per vehicle here; a bad
one is counted and dropped without an ack.  For several ingest workers behind one
broker cluster, subscribe with a shared subscription (``$share/ingest/vibrack/+/...``).

Throughput: the network thread only parses, authenticates and validates; a writer
thread stores what has queued up in one transaction per batch (up to ``BATCH`` messages,
one commit instead of hundreds: on PostgreSQL each commit waits for its WAL flush) and
then acknowledges the batch, one ``acks`` message per machine.
"""

from __future__ import annotations

import json
import logging
import queue
import threading
from collections import defaultdict

import paho.mqtt.client as mqtt
from pydantic import ValidationError

from vibrack.server.messages import InsertionMessage, Telemetry
from vibrack.server.store import Store

log = logging.getLogger(__name__)
KINDS = {"insertions": InsertionMessage, "telemetry": Telemetry}
BATCH = 500


class MqttIngest:
    """Subscribes to the terminals' topics and stores what they send.

    Args:
        store: the server's store.
        host, port: the broker.
        shared_group: a shared-subscription group name (several workers), or None.
    """

    def __init__(
        self,
        store: Store,
        host: str = "127.0.0.1",
        port: int = 1883,
        shared_group: str | None = None,
        client_id: str = "vibrack-ingest",
    ):
        self.store = store
        self.host, self.port = host, port
        prefix = f"$share/{shared_group}/" if shared_group else ""
        self.topics = [f"{prefix}vibrack/+/{kind}" for kind in KINDS]
        self.client = mqtt.Client(
            mqtt.CallbackAPIVersion.VERSION2, client_id=client_id, clean_session=False
        )
        self.client.on_connect = self._on_connect
        self.client.on_message = self._on_message
        self.client.on_subscribe = self._on_subscribe
        self.client.on_disconnect = self._on_disconnect
        self.subscribed = False  # health: messages are only delivered once subscribed
        self.client.reconnect_delay_set(min_delay=1, max_delay=16)
        self.stored = 0
        self.queue: queue.Queue = queue.Queue()
        self._writer = threading.Thread(
            target=self._write_loop, name="mqtt-ingest-writer", daemon=True
        )

    def start(self) -> None:
        self._writer.start()
        self.client.connect(self.host, self.port, keepalive=30)
        self.client.loop_start()

    def stop(self) -> None:
        self.queue.put(None)  # the writer stores and acknowledges what is queued, then ends
        self._writer.join(timeout=30)
        self.client.loop_stop()  # after the writer: its last acks still go out
        self.client.disconnect()

    def _write_loop(self) -> None:
        while True:
            first = self.queue.get()
            if first is None:
                return
            batch = [first]
            while len(batch) < BATCH:
                try:
                    item = self.queue.get_nowait()
                except queue.Empty:
                    break
                if item is None:
                    self.queue.put(None)  # stop after this batch
                    break
                batch.append(item)
            try:
                new = self.store.add_batch(batch)
            except Exception:  # noqa: BLE001 - database down: no ack, terminals resend
                log.exception("storing a batch of %d failed; it will be resent", len(batch))
                continue
            self.stored += len(new)
            acks = defaultdict(list)
            for msg in batch:
                acks[msg.machine].append(msg.message_id)
            for machine, ids in acks.items():
                self.client.publish(f"vibrack/{machine}/acks", json.dumps({"ack": ids}), qos=1)

    def _on_subscribe(self, _client, _userdata, _mid, _reasons, _props=None):
        self.subscribed = True

    def _on_disconnect(self, *_args):
        self.subscribed = False

    def _on_connect(self, client, _userdata, _flags, reason, _props=None):
        if reason.is_failure:
            log.error("broker refused the ingest connection: %s", reason)
            return
        client.subscribe([(t, 1) for t in self.topics])

    def _on_message(self, client, _userdata, message):
        try:
            _, machine, kind = message.topic.split("/")[-3:]
            raw = json.loads(message.payload)
            token = raw.pop("token", None)
            if not isinstance(token, str) or self.store.vehicle_for_token(token) != machine:
                self.store.count_rejection("unauthenticated")
                return
            msg = KINDS[kind].model_validate(raw)
            if msg.machine != machine:
                self.store.count_rejection("wrong_vehicle")
                return
            if kind == "insertions" and not self.store.has_block(msg.block_id):
                self.store.count_rejection("unknown_block")
                return
            self.queue.put(msg)
        except (ValueError, KeyError, ValidationError, json.JSONDecodeError):
            self.store.count_rejection("invalid_body")
