"""The live feed behind the dashboard: stored events, in order, to every browser.

The store calls :meth:`LiveFeed.publish` after it stores something new (an insertion,
a telemetry message, an alarm, an acknowledgement, a command), from whichever thread
stored it (HTTP handler or the MQTT ingest's network thread), so the feed is a
lock-protected ring of numbered events.  Browsers read it as Server-Sent Events
(``GET /api/v1/events``): each event carries its number as the SSE ``id``, so a
browser that reconnects (``Last-Event-ID``) gets what it missed while the ring still
holds it.  The latest telemetry of each machine is kept for the machines panel.
"""

from __future__ import annotations

import asyncio
import json
import threading
import time
from collections import deque
from collections.abc import AsyncIterator

#: events kept for reconnecting browsers (about a minute and a half of 10 machines)
RING_EVENTS = 2000
POLL_S = 0.2
KEEPALIVE_S = 15.0


class LiveFeed:
    """Numbered events (id, kind, data) and the machines' latest telemetry."""

    def __init__(self, ring: int = RING_EVENTS):
        self._lock = threading.Lock()
        self._events: deque[tuple[int, str, dict]] = deque(maxlen=ring)
        self._next_id = 1
        self.machines: dict[str, dict] = {}

    def publish(self, kind: str, data: dict) -> int:
        with self._lock:
            eid = self._next_id
            self._next_id += 1
            self._events.append((eid, kind, data))
            if kind == "telemetry":
                self.machines[data["machine"]] = {**data, "received_s": time.time()}
        return eid

    @property
    def last_id(self) -> int:
        with self._lock:
            return self._next_id - 1

    def since(self, last_id: int) -> list[tuple[int, str, dict]]:
        """Events after ``last_id`` still in the ring, oldest first."""
        with self._lock:
            return [e for e in self._events if e[0] > last_id]

    async def stream(self, last_id: int, is_disconnected) -> AsyncIterator[str]:
        """SSE text for one browser, from ``last_id`` on, until it disconnects."""
        yield "retry: 2000\n\n"
        quiet_since = time.monotonic()
        while not await is_disconnected():
            batch = self.since(last_id)
            for eid, kind, data in batch:
                yield f"id: {eid}\nevent: {kind}\ndata: {json.dumps(data, default=float)}\n\n"
                last_id = eid
            if batch:
                quiet_since = time.monotonic()
            elif time.monotonic() - quiet_since > KEEPALIVE_S:
                yield ": keep-alive\n\n"  # proxies close silent connections
                quiet_since = time.monotonic()
            await asyncio.sleep(POLL_S)
