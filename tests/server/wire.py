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
