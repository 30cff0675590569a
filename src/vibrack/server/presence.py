"""Which machines are reporting: each machine's age since its last message, offline after
a silence, and an ``offline`` alarm once per silence.

A machine is *online* while its last telemetry is at most ``offline_after_s`` old (the
terminal sends one a second). An offline machine is shown so on the dashboard with the
age of its last message (its last RTK fix and angle are history, not the present) and
takes no operator commands. Each silence raises one ``offline`` alarm, on the block the
machine last worked (its latest insertion's; the site's only block; else none named).
"""

from __future__ import annotations

import time

#: seconds of silence after which a machine is offline (``vibrack serve --offline-after-s``)
OFFLINE_AFTER_S = 30.0


class Presence:
    """Ages and offline alarms over a :class:`~vibrack.server.live.LiveFeed`'s machines."""

    def __init__(self, store, feed, offline_after_s: float = OFFLINE_AFTER_S):
        if not offline_after_s > 0:
            raise ValueError(f"offline_after_s = {offline_after_s}: give seconds > 0")
        self.store, self.feed, self.offline_after_s = store, feed, offline_after_s
        self._alarmed: set[str] = set()  # silences alarmed by this process (their keys)

    def age_s(self, machine: str, now_s: float | None = None) -> float | None:
        """Seconds since the machine's last message reached this server (None: never)."""
        t = self.feed.machines.get(machine)
        return None if t is None else (time.time() if now_s is None else now_s) - t["received_s"]

    def online(self, machine: str, now_s: float | None = None) -> bool:
        age = self.age_s(machine, now_s)
        return age is not None and age <= self.offline_after_s

    def check(self, now_s: float | None = None) -> list[dict]:
        """Raise an ``offline`` alarm for each machine silent past the limit, once per
        silence (its key names the last message's time); returns the new alarms."""
        now_s = time.time() if now_s is None else now_s
        raised = []
        for machine, t in list(self.feed.machines.items()):
            age = now_s - t["received_s"]
            key = f"offline:{machine}:{t['received_s']:.3f}"
            if age <= self.offline_after_s or key in self._alarmed:
                continue
            self._alarmed.add(key)  # the store's unique key keeps it once across workers
            position = t.get("position_m")
            alarm = self.store.add_alarm(
                key,
                self._block_of(machine),
                machine,
                "offline",
                now_s,
                f"{machine}: no message for {age:.0f} s (offline after {self.offline_after_s:.0f} s)",
                None if not position else (position[0], position[1]),
            )
            if alarm is not None:
                raised.append(alarm)
        return raised

    def _block_of(self, machine: str) -> str:
        last = self.store.last_block_of(machine)
        if last is not None:
            return last
        blocks = self.store.blocks()
        return blocks[0]["id"] if len(blocks) == 1 else ""
