"""Load on one monitoring server: N simulated vehicles x R messages/s for T seconds over
MQTT (the site's transport), against SQLite and PostgreSQL.

    python benchmarks/bench_ingest.py --vehicles 100 --rate 4 --seconds 300 --db both [--secure]

The server is a real ``vibrack serve --mqtt`` process (its CPU is measured with psutil);
the vehicles are paho clients split over ``--generator-procs`` processes (one Python
process's lock would otherwise delay a hundred clients' network threads and be measured
as the server's latency), each with its own token and its own phase of the period,
publishing at QoS 1 on ``vibrack/<m>/telemetry`` (every 60th message an insertion) and waiting for the
server's ack on ``vibrack/<m>/acks`` as a terminal does; a message without an ack for
15 s is resent (as the terminal's outbox does).  Latency = publish -> ack.  Lost = sent
and never stored (counted in the database by message id after the run).  Needs
Mosquitto on 127.0.0.1:1883 and, for PostgreSQL, the loopback server (trust auth).

``--secure``: as a secured site runs (docs/monitoring.md, "Securing the broker"): a
private Mosquitto with TLS, an account per vehicle and the ACL of ``vibrack broker-acl``
(``secure_broker.py``), the server on ``--mqtt-broker-acl``, and no token in any payload.
"""

from __future__ import annotations

import argparse
import heapq
import json
import multiprocessing
import os
import platform
import secrets
import socket
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from pathlib import Path

import numpy as np

PG_ADMIN = "postgresql+psycopg://postgres@127.0.0.1:5432/test"
RESEND_S = 15.0


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def fresh_db(kind: str, tmp: Path) -> str:
    if kind == "sqlite":
        return f"sqlite:///{tmp / 'bench.db'}"
    from sqlalchemy import create_engine, text

    name = f"vibrack_bench_{secrets.token_hex(4)}"
    with create_engine(PG_ADMIN, isolation_level="AUTOCOMMIT").connect() as conn:
        conn.execute(text(f"CREATE DATABASE {name}"))
    return f"postgresql+psycopg://postgres@127.0.0.1:5432/{name}"


def wait_subscribed(health_url: str, timeout_s: float = 60.0) -> None:
    """Until the server says its MQTT ingest is subscribed (messages published before
    that reach no subscriber and would only come back as resends)."""
    import httpx

    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        try:
            if httpx.get(health_url, timeout=2).json().get("mqtt") == "subscribed":
                return
        except (httpx.HTTPError, ValueError):
            pass
        time.sleep(0.2)
    raise SystemExit(f"the server did not subscribe within {timeout_s:.0f} s")


class Vehicle:
    """One simulated terminal: a paho client, its token, its unacknowledged messages."""

    def __init__(self, name: str, token: str, stats: dict, port: int = 1883, access=None):
        import paho.mqtt.client as mqtt

        self.name, self.token, self.seq = name, token, 0
        self.outbox_id = uuid.uuid4().hex  # each simulated terminal an outbox of its own
        self.sent_at: dict[str, float] = {}  # message id -> first publish (monotonic)
        self.last_try: dict[str, tuple[float, str, str]] = {}
        self.latency_ms: list[float] = []
        self.acked_at: list[float] = []  # monotonic time of each latency_ms entry's ack
        self.lock = threading.Lock()
        self.stats = stats
        self.c = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id=f"bench-{name}")
        if access is not None:  # TLS and its own account: the topic names it, no token
            access.apply(self.c)
            self.token = None
        self.ready = threading.Event()  # subscribed to its acks
        self.c.on_connect = lambda c, *_: c.subscribe(f"vibrack/{name}/acks", qos=1)
        self.c.on_subscribe = lambda *_: self.ready.set()
        self.c.on_message = self._ack
        self.c.connect("127.0.0.1", port, keepalive=30)
        self.c.loop_start()

    def _ack(self, _c, _u, msg) -> None:
        now = time.monotonic()
        for mid in json.loads(msg.payload)["ack"]:
            with self.lock:
                t0 = self.sent_at.pop(mid, None)
                self.last_try.pop(mid, None)
            if t0 is not None:
                self.latency_ms.append(1000 * (now - t0))
                self.acked_at.append(now)

    def send(self, block_id: str) -> None:
        self.seq += 1
        mid = f"{self.name}:{self.outbox_id}:{self.seq}"
        now = time.time()
        if self.seq % 60 == 0:
            topic = "insertions"
            x = (self.seq // 60) % 40 * 2.35
            body = {
                "block_id": block_id,
                "start_s": now - 26,
                "end_s": now,
                "dwell_s": 20.0,
                "rods_xy_m": [[x, 1.0], [x + 0.8, 1.0], [x, 1.6], [x + 0.8, 1.6]],
                "depth_ok": [True] * 4,
                "max_depth_m": 0.6,
                "rack_angle_deg": 2.0,
                "angle_quality": 0.5,
            }
        else:
            topic = "telemetry"
            body = {
                "t_s": now,
                "position_m": [1.0, 2.0, 3.0],
                "gnss_fix": 4,
                "heading_deg": 10.0,
                "boom_deg": -20.0,
                "stick_deg": 30.0,
                "rack_angle_deg": 2.0,
                "angle_quality": 0.5,
            }
        payload = json.dumps(
            {
                "message_id": mid,
                "machine": self.name,
                "outbox_id": self.outbox_id,
                "seq": self.seq,
                **({} if self.token is None else {"token": self.token}),
                **body,
            }
        )
        with self.lock:
            self.sent_at[mid] = time.monotonic()
            self.last_try[mid] = (time.monotonic(), topic, payload)
        self.c.publish(f"vibrack/{self.name}/{topic}", payload, qos=1)
        self.stats["sent"] += 1

    def resend_due(self) -> None:
        now = time.monotonic()
        with self.lock:
            due = [(m, t, p) for m, (t0, t, p) in self.last_try.items() if now - t0 >= RESEND_S]
            for m, t, p in due:
                self.last_try[m] = (now, t, p)
        for _m, t, p in due:
            self.c.publish(f"vibrack/{self.name}/{t}", p, qos=1)
            self.stats["resent"] += 1

    def close(self) -> None:
        self.c.loop_stop()
        self.c.disconnect()


def drive_fleet(part, access, port, rate_hz, seconds, start_at, results) -> None:
    """One load-generator process: its share of the fleet, [(name, token, phase s)], a
    paho client each, each vehicle sending at its own phase of the period (independent
    terminals are not in step) from wall-clock ``start_at`` for ``seconds``,
    then waiting for the last acks. Puts {sent, resent, latency_ms, acked_s} on
    ``results`` (``acked_s``: wall-clock s of each ack), or {error}."""
    try:
        stats = {"sent": 0, "resent": 0}
        fleet = [Vehicle(n, t, stats, port, access.get(n)) for n, t, _phase in part]
        for v in fleet:
            if not v.ready.wait(30):
                raise RuntimeError(f"{v.name} did not subscribe to its acks")
        period = 1.0 / rate_hz
        due = [(start_at + phase_s, k) for k, (_n, _t, phase_s) in enumerate(part)]
        heapq.heapify(due)
        end = start_at + seconds
        while due:
            t, k = heapq.heappop(due)
            if t >= end:
                continue
            time.sleep(max(0.0, t - time.time()))
            fleet[k].send("LOAD")
            fleet[k].resend_due()
            heapq.heappush(due, (t + period, k))
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and any(v.sent_at for v in fleet):
            for v in fleet:
                v.resend_due()
            time.sleep(0.5)
        for v in fleet:
            v.close()
        lat = np.concatenate([np.asarray(v.latency_ms) for v in fleet])
        mono_to_wall = time.time() - time.monotonic()
        acked = np.concatenate([np.asarray(v.acked_at) for v in fleet]) + mono_to_wall
        results.put({**stats, "latency_ms": lat, "acked_s": acked})
    except Exception as err:  # noqa: BLE001 - reported by the parent, which then stops
        results.put({"error": f"{type(err).__name__}: {err}"})


def run(
    kind: str,
    vehicles: int,
    rate_hz: float,
    seconds: float,
    secure: bool = False,
    generator_procs: int = 4,
) -> dict:
    import psutil

    from vibrack.server.broker import SERVER_USER, BrokerAccess
    from vibrack.server.store import Store

    tmp = Path(tempfile.mkdtemp(prefix="vibrack-bench-"))
    url = fresh_db(kind, tmp)
    store = Store(url)
    store.add_block("LOAD", "load block", [[-1, -1], [100, -1], [100, 30], [-1, 30]])
    tokens = {f"v{k:03d}": store.add_vehicle(f"v{k:03d}") for k in range(vehicles)}
    port = free_port()
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    broker, mqtt_port, access = None, 1883, {}
    if secure:
        from secure_broker import SecureBroker

        accounts = {
            SERVER_USER: secrets.token_hex(12),
            **{n: secrets.token_hex(12) for n in tokens},
        }
        broker = SecureBroker(tmp, accounts)
        broker.start()
        mqtt_port = broker.port
        access = {
            n: BrokerAccess.from_options(broker.ca, n, broker.password_file(n)) for n in tokens
        }
    cmd = [sys.executable, "-m", "vibrack.cli", "serve", "--db", url, "--port", str(port)]
    cmd += ["--mqtt", f"127.0.0.1:{mqtt_port}", "--mqtt-group", f"bench{secrets.token_hex(3)}"]
    if secure:
        cmd += ["--mqtt-tls-ca", str(broker.ca), "--mqtt-user", SERVER_USER, "--mqtt-broker-acl",
                "--mqtt-password-file", str(broker.password_file(SERVER_USER))]  # fmt: skip
    server = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    proc = psutil.Process(server.pid)
    wait_subscribed(f"http://127.0.0.1:{port}/api/health")
    procs = max(1, min(generator_procs, vehicles))
    fleet = [(n, t, i / vehicles / rate_hz) for i, (n, t) in enumerate(tokens.items())]
    share = [fleet[k::procs] for k in range(procs)]
    ctx = multiprocessing.get_context("fork")  # the vehicles' accesses come along unpickled
    results = ctx.Queue()
    start_at = time.time() + 3.0 + 0.05 * vehicles  # every process connected by then
    gens = [
        ctx.Process(
            target=drive_fleet,
            args=(part, access, mqtt_port, rate_hz, seconds, start_at, results),
        )
        for part in share
    ]
    for g in gens:
        g.start()
    time.sleep(max(0.0, start_at - time.time()))
    cpu0, wall0 = proc.cpu_times(), time.monotonic()
    psutil.cpu_percent(None)
    parts = [results.get(timeout=seconds + 180) for _ in gens]
    for g in gens:
        g.join(timeout=30)
    failed = [p["error"] for p in parts if "error" in p]
    if failed:
        raise SystemExit(f"a load generator failed: {failed[0]}")
    wall = time.monotonic() - wall0
    cpu1 = proc.cpu_times()
    machine_cpu = psutil.cpu_percent(None)
    server_cpu = 100 * ((cpu1.user - cpu0.user) + (cpu1.system - cpu0.system)) / wall
    stats = {k: sum(p[k] for p in parts) for k in ("sent", "resent")}
    server.terminate()
    server.wait(timeout=20)
    if broker is not None:
        broker.stop()
    counts = store.counts()
    stored = counts.insertions + counts.telemetry
    lat = np.concatenate([p["latency_ms"] for p in parts])
    acked_s = np.concatenate([p["acked_s"] for p in parts]) - start_at
    store.close()
    return {
        "db": kind + (" (TLS, accounts, ACL)" if secure else ""),
        "vehicles": vehicles,
        "rate_hz": rate_hz,
        "seconds": seconds,
        "sent": stats["sent"],
        "stored": stored,
        "lost": stats["sent"] - stored,
        "resent": stats["resent"],
        "rejected": sum(counts.rejected.values()),
        "p50_ms": float(np.percentile(lat, 50)) if len(lat) else None,
        "p99_ms": float(np.percentile(lat, 99)) if len(lat) else None,
        "server_cpu_pct_of_one_core": server_cpu,
        "machine_cpu_pct": machine_cpu,
        "p99_ms_by_window": windowed_p99(acked_s, lat, WINDOW_S),
    }


WINDOW_S = 30.0


def windowed_p99(acked_s: np.ndarray, latency_ms: np.ndarray, window_s: float) -> list[float]:
    """p99 latency of the acks in each ``window_s`` of the run: a tail that is one stall
    shows as one window, a queue that grows as a rising series."""
    if not len(acked_s):
        return []
    which = (acked_s // window_s).astype(int)
    return [
        float(np.percentile(latency_ms[which == k], 99)) if (which == k).any() else float("nan")
        for k in range(which.max() + 1)
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicles", type=int, default=100)
    ap.add_argument("--rate", type=float, default=4.0, help="messages per second per vehicle")
    ap.add_argument("--seconds", type=float, default=300.0)
    ap.add_argument("--db", choices=["sqlite", "postgresql", "both"], default="both")
    ap.add_argument("--json", type=Path, help="also write the rows here")
    ap.add_argument("--secure", action="store_true", help="TLS, an account per vehicle, the ACL")
    ap.add_argument(
        "--generator-procs", type=int, default=4,
        help="load-generator processes (the vehicles' clients split between them)",
    )  # fmt: skip
    a = ap.parse_args()
    kinds = ["sqlite", "postgresql"] if a.db == "both" else [a.db]
    rows = [run(k, a.vehicles, a.rate, a.seconds, a.secure, a.generator_procs) for k in kinds]
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores")
    print(
        "| store | vehicles x msg/s | seconds | sent | stored | lost | resent | p50 ms | p99 ms "
        "| server CPU (% of one core) | machine CPU % |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['db']} | {r['vehicles']} x {r['rate_hz']:g} | {r['seconds']:.0f} | {r['sent']} "
            f"| {r['stored']} | {r['lost']} | {r['resent']} | {r['p50_ms']:.1f} | {r['p99_ms']:.1f} "
            f"| {r['server_cpu_pct_of_one_core']:.0f} | {r['machine_cpu_pct']:.0f} |"
        )
    print(f"\np99 ms in each {WINDOW_S:.0f} s of the run (by ack time)")
    print("| store | " + " | ".join(f"{k * WINDOW_S:.0f} s" for k in range(max(
        len(r["p99_ms_by_window"]) for r in rows))) + " |")  # fmt: skip
    print("|---|" + "---|" * max(len(r["p99_ms_by_window"]) for r in rows))
    for r in rows:
        print(f"| {r['db']} | " + " | ".join(f"{v:.0f}" for v in r["p99_ms_by_window"]) + " |")
    if a.json:
        a.json.write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    from results import recorded

    with recorded("bench_ingest"):
        main()
