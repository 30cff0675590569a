"""Message fields the tests share: an outbox identity and times near the server's clock
(the ingest refuses times more than a week old or minutes ahead)."""

import time

#: an outbox identity (``terminal.outbox``: 32 hex digits)
OUTBOX = "0123456789abcdef0123456789abcdef"
#: an hour ago at import: message times within the ingest's window
NOW = time.time() - 3600.0


def ids(machine: str, seq: int, outbox: str = OUTBOX) -> dict:
    """The identity fields of message ``seq`` of ``machine``'s outbox."""
    return {
        "message_id": f"{machine}:{outbox}:{seq}",
        "machine": machine,
        "outbox_id": outbox,
        "seq": seq,
    }


def outbox_insertion(n: int, block_id: str = "B1") -> dict:
    """The body of the ``n``-th insertion a test terminal queues: times within the
    ingest's window, rods on a 1 m grid inside a 50 m block."""
    return {
        "block_id": block_id,
        "start_s": NOW + 10.0 * n,
        "end_s": NOW + 10.0 * n + 5,
        "dwell_s": 4.0,
        "rods_xy_m": [[1.0 + (n % 40), 2.0 + n // 40]],
        "depth_ok": [True],
        "max_depth_m": 0.6,
    }


def queue_insertions(box, k: int, first: int | None = None) -> None:
    """Queue ``k`` insertions in a test terminal's outbox, numbered on from what it holds
    (or from ``first``)."""
    n = box.counts()["total"] if first is None else first
    for i in range(k):
        box.put("insertion", outbox_insertion(n + i))
