"""The outbox keeps every message until acknowledged or refused, across a restart, under
an identity of its own."""

import json
import sqlite3
import threading

from vibrack.terminal.outbox import Outbox, default_outbox_path


def test_messages_survive_a_restart_until_acknowledged(tmp_path):
    box = Outbox(tmp_path / "outbox.db", "vib-1")
    oid = box.outbox_id
    assert len(oid) == 32 and int(oid, 16) >= 0
    ids = [box.put("insertion", {"n": i}) for i in range(5)]
    assert ids == [f"vib-1:{oid}:{i}" for i in range(1, 6)]
    box.ack(ids[:2])
    box.close()  # the terminal restarts
    box = Outbox(tmp_path / "outbox.db", "vib-1")
    assert box.outbox_id == oid  # the identity is kept in the file
    pending = box.pending()
    assert [m.message_id for m in pending] == ids[2:]
    assert pending[0].body == {
        "n": 2,
        "message_id": f"vib-1:{oid}:3",
        "machine": "vib-1",
        "outbox_id": oid,
        "seq": 3,
    }
    assert box.put("telemetry", {}) == f"vib-1:{oid}:6"  # numbering goes on after the restart
    box.ack(ids[2:] + ids[2:])  # a repeated acknowledgement is harmless
    assert box.counts() == {"total": 6, "pending": 1, "acked": 5, "dead": 0}


def test_a_fresh_outbox_has_a_new_identity(tmp_path):
    """A terminal started on a new outbox numbers from 1 again; its ids must not be the
    old outbox's (the server would take them for resends and store nothing)."""
    first = Outbox(tmp_path / "a.db", "vib-1").put("insertion", {})
    again = Outbox(tmp_path / "b.db", "vib-1").put("insertion", {})
    assert first.endswith(":1") and again.endswith(":1") and first != again


def test_a_refused_message_is_a_dead_letter_and_does_not_block_the_rest(tmp_path):
    box = Outbox(tmp_path / "o.db", "vib-1")
    ids = [box.put("insertion", {"n": i}) for i in range(3)]
    box.reject(ids[0], "HTTP 422: unknown_block: no block 'B99'")
    assert [m.message_id for m in box.pending()] == ids[1:]
    (dead,) = box.dead_letters()
    assert dead.message_id == ids[0] and "unknown_block" in dead.reason
    assert box.counts() == {"total": 3, "pending": 2, "acked": 0, "dead": 1}
    assert box.dead_count() == 1


def test_an_outbox_file_from_before_identities_is_taken_over(tmp_path):
    """Files written before outboxes had an identity: their unsent messages take one on
    (the server accepts only ``<machine>:<outbox_id>:<seq>``); sent ones stay as they were."""
    path = tmp_path / "old.db"
    db = sqlite3.connect(path)
    db.executescript(
        "CREATE TABLE outbox (seq INTEGER PRIMARY KEY AUTOINCREMENT, message_id TEXT UNIQUE "
        "NOT NULL, kind TEXT NOT NULL, body TEXT NOT NULL, created_s REAL NOT NULL, attempts "
        "INTEGER NOT NULL DEFAULT 0, acked_s REAL);"
    )
    for seq, acked in ((1, 5.0), (2, None)):
        body = {"n": seq, "message_id": f"vib-1:{seq}", "machine": "vib-1", "seq": seq}
        db.execute(
            "INSERT INTO outbox VALUES (?, ?, 'insertion', ?, 0, 0, ?)",
            (seq, f"vib-1:{seq}", json.dumps(body), acked),
        )
    db.commit()
    db.close()
    box = Outbox(path, "vib-1")
    (left,) = box.pending()
    assert left.message_id == f"vib-1:{box.outbox_id}:2"
    assert left.body["outbox_id"] == box.outbox_id and left.body["message_id"] == left.message_id
    assert box.put("telemetry", {}) == f"vib-1:{box.outbox_id}:3"


def test_the_default_outbox_is_in_the_users_data_folder(tmp_path, monkeypatch):
    monkeypatch.delenv("VIBRACK_DATA", raising=False)
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "data"))
    assert default_outbox_path("vib-1") == tmp_path / "data" / "vibrack" / "outbox-vib-1.db"
    monkeypatch.chdir(tmp_path)
    box = Outbox(None, "vib-1")
    box.put("telemetry", {})
    assert box.path.is_file() and not (tmp_path / "outbox.db").exists()


def test_concurrent_producers_get_unique_sequence_numbers(tmp_path):
    box = Outbox(tmp_path / "o.db", "m")
    out = []

    def work():
        for _ in range(50):
            out.append(box.put("telemetry", {}))

    threads = [threading.Thread(target=work) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(set(out)) == 200 and box.counts()["pending"] == 200
