"""MQTT ingest: the server's subscriber on the site broker (Mosquitto), QoS 1.

Topics (``<m>`` = machine):
    vibrack/<m>/insertions, vibrack/<m>/telemetry   terminal -> server, JSON messages
    vibrack/<m>/acks                                server -> terminal, {"ack": [ids]}
    vibrack/<m>/status                              the terminal's "online" / last-will "offline"

A message is acknowledged on ``acks`` only once it is stored (or recognised as a
duplicate), so the terminal's outbox drops it only then; the broker's own QoS 1
PUBACK only says the broker has it.  A message the server refuses for good (its
fields, the ingest rules, a conflicting resend) is answered on ``acks`` too, as
``{"rejected": {id: reason}}``, so the terminal keeps it as a dead letter instead of
resending it forever.

Who sent a message: with ``BrokerAccess.broker_acl`` the broker authenticates each
vehicle (its own account, TLS) and its ACL lets it publish only under
``vibrack/<its name>/`` (``server.broker``), so the topic names the sender and no token
travels; the vehicle must still be registered and not revoked here.  Without it every
message must carry its vehicle's token (``"token"``); a bad one is counted and dropped
without an answer.

Several workers: each connects over MQTT 5 with a client id of its own (the broker drops
a client when another connects with the same id) and subscribes with a shared
subscription (``$share/<group>/vibrack/+/...``), so the broker deals each message to one
of them; a message a dying worker took but never acknowledged is resent by the
terminal's outbox.

Throughput: the network thread only parses, authenticates and validates; a writer
thread stores what has queued up in one transaction per batch (up to ``BATCH`` messages,
one commit instead of hundreds: on PostgreSQL each commit waits for its WAL flush) and
then acknowledges the batch, one ``acks`` message per machine.
"""

from __future__ import annotations

import json
import logging
import os
import queue
import secrets
import socket
import threading
import time
from collections import defaultdict

import paho.mqtt.client as mqtt
from pydantic import ValidationError

from vibrack.server.broker import BrokerAccess
from vibrack.server.ingest_rules import IngestPolicy, Refused, check_message, outside_alarm
from vibrack.server.messages import InsertionMessage, Telemetry
from vibrack.server.store import Store

log = logging.getLogger(__name__)
KINDS = {"insertions": InsertionMessage, "telemetry": Telemetry}
BATCH = 500
#: a machine's unauthenticated messages are logged at most this often (s)
UNAUTHENTICATED_LOG_S = 60.0


class MqttIngest:
    """Subscribes to the terminals' topics and stores what they send.

    Args:
        store: the server's store.
        host, port: the broker.
        shared_group: a shared-subscription group name (several workers), or None.
        client_id: the MQTT client id (default: unique to this process, ``worker_id()``).
        policy: the ingest rules' limits.
    """

    def __init__(
        self,
        store: Store,
        host: str = "127.0.0.1",
        port: int = 1883,
        shared_group: str | None = None,
        client_id: str | None = None,
        policy: IngestPolicy | None = None,
        access: BrokerAccess | None = None,
    ):
        self.store = store
        self.access = access or BrokerAccess()
        self.policy = policy or IngestPolicy()
        self.host, self.port = host, port
        prefix = f"$share/{shared_group}/" if shared_group else ""
        self.topics = [f"{prefix}vibrack/+/{kind}" for kind in KINDS]
        self.client_id = client_id or worker_id()
        self.client = mqtt.Client(
            mqtt.CallbackAPIVersion.VERSION2, client_id=self.client_id, protocol=mqtt.MQTTv5
        )
        self.access.apply(self.client)
        self.client.on_connect = self._on_connect
        self.client.on_message = self._on_message
        self.client.on_subscribe = self._on_subscribe
        self.client.on_disconnect = self._on_disconnect
        self.subscribed = False  # health: messages are only delivered once subscribed
        self.client.reconnect_delay_set(min_delay=1, max_delay=16)
        self.stored = 0
        self._logged_unauthenticated: dict[str, float] = {}  # machine -> monotonic s
        self.queue: queue.Queue = queue.Queue()  # (message, flag or None), None: stop
        self._writer = threading.Thread(
            target=self._write_loop, name="mqtt-ingest-writer", daemon=True
        )

    def start(self) -> None:
        self._writer.start()
        self.client.connect(self.host, self.port, keepalive=30, clean_start=True)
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
            flags = {m.message_id: flag for m, flag in batch if flag}
            batch = [m for m, _flag in batch]
            try:
                result = self.store.store_batch(batch, flags)
            except Exception:  # noqa: BLE001 - database down: no ack, terminals resend
                log.exception("storing a batch of %d failed; it will be resent", len(batch))
                continue
            self.stored += len(result.new)
            answers = defaultdict(lambda: {"ack": [], "rejected": {}})
            for msg in batch:
                if msg.message_id in result.conflicts:
                    answers[msg.machine]["rejected"][msg.message_id] = (
                        "conflict: stored before with other content"
                    )
                else:
                    answers[msg.machine]["ack"].append(msg.message_id)
            for machine, answer in answers.items():
                self._answer(machine, answer)

    def _answer(self, machine: str, answer: dict) -> None:
        if not answer.get("rejected"):
            answer = {"ack": answer["ack"]}
        self.client.publish(f"vibrack/{machine}/acks", json.dumps(answer), qos=1)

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
        except (ValueError, UnicodeDecodeError):
            raw = None
        if not isinstance(raw, dict):
            self.store.count_rejection("invalid_json")
            return
        token = raw.pop("token", None)
        if self.access.broker_acl:  # the broker vouched for the topic's machine
            known = self.store.vehicle_active(machine)
        else:
            known = isinstance(token, str) and self.store.vehicle_for_token(token) == machine
        if not known:
            self._unauthenticated(message.topic, machine)
            return
        message_id = raw.get("message_id") if isinstance(raw.get("message_id"), str) else None
        try:
            msg = KINDS[kind].model_validate(raw)  # strict (the models' config), as over HTTP
        except (KeyError, ValidationError) as err:
            self._refuse(machine, message_id, "invalid_body", err)
            return
        if msg.machine != machine:
            self._refuse(machine, message_id, "wrong_vehicle", "sent on another machine's topic")
            return
        block = self.store.block(msg.block_id) if isinstance(msg, InsertionMessage) else None
        try:
            flag = check_message(msg, block, time.time(), self.policy)
        except Refused as err:
            if err.reason == "outside_block":
                outside_alarm(self.store, msg.model_dump(), f"{err.reason}: {err}", stored=False)
            self._refuse(machine, message_id, err.reason, err)
            return
        self.queue.put((msg, flag))

    def _unauthenticated(self, topic: str, machine: str) -> None:
        """Count a message from no registered, unrevoked vehicle (dropped unanswered) and
        log it, once a minute per machine name (a flood must not flood the log too)."""
        self.store.count_rejection("unauthenticated")
        now = time.monotonic()
        if now - self._logged_unauthenticated.get(machine, -1e9) >= UNAUTHENTICATED_LOG_S:
            self._logged_unauthenticated[machine] = now
            how = "not registered or revoked" if self.access.broker_acl else "no valid token"
            log.warning("refused messages on %s: %s (counted as unauthenticated)", topic, how)

    def _refuse(self, machine: str, message_id: str | None, reason: str, detail) -> None:
        """Count a refusal and tell the authenticated terminal its message is refused for
        good (when it has an id to name it by)."""
        self.store.count_rejection(reason)
        if message_id is None:
            return
        if isinstance(detail, ValidationError):
            first = detail.errors()[0]
            detail = f"{'.'.join(str(p) for p in first['loc']) or 'body'}: {first['msg']}"
        self._answer(machine, {"ack": [], "rejected": {message_id: f"{reason}: {detail}"}})


def worker_id() -> str:
    """An MQTT client id unique to this process: host, pid and a random suffix."""
    return f"vibrack-ingest-{socket.gethostname()[:24]}-{os.getpid()}-{secrets.token_hex(3)}"
