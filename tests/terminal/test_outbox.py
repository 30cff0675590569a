"""The outbox keeps every message until acknowledged, across a restart."""

import threading

from vibrack.terminal.outbox import Outbox


def test_messages_survive_a_restart_until_acknowledged(tmp_path):
    box = Outbox(tmp_path / "outbox.db", "vib-1")
    ids = [box.put("insertion", {"n": i}) for i in range(5)]
    assert ids == [f"vib-1:{i}" for i in range(1, 6)]
    box.ack(ids[:2])
    box.close()  # the terminal restarts
    box = Outbox(tmp_path / "outbox.db", "vib-1")
    pending = box.pending()
    assert [m.message_id for m in pending] == ids[2:]
    assert pending[0].body == {"n": 2, "message_id": "vib-1:3", "machine": "vib-1", "seq": 3}
    assert box.put("telemetry", {}) == "vib-1:6"  # numbering goes on after the restart
    box.ack(ids[2:] + ids[2:])  # a repeated acknowledgement is harmless
    assert box.counts() == {"total": 6, "pending": 1, "acked": 5}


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
