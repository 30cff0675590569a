"""The store on both databases: idempotent ingest, time order, tokens, migrations."""

import pytest
from pydantic import ValidationError

from tests.server.wire import ids  # noqa: E402
from vibrack.server.messages import InsertionMessage, Telemetry


def insertion(seq, start, machine="vib-1", **kw):
    body = {
        **ids(machine, seq),
        "block_id": "B7",
        "start_s": start,
        "end_s": start + 25.0,
        "dwell_s": 20.0,
        "rods_xy_m": [[1.0, 2.0], [1.8, 2.0]],
        "depth_ok": [True, True],
        "max_depth_m": 0.6,
        "rack_angle_deg": 12.5,
    }
    body.update(kw)
    return InsertionMessage.model_validate(body)


def test_duplicates_are_ignored_and_order_follows_the_timestamps(store):
    assert store.add_insertion(insertion(2, 2000.0))
    assert store.add_insertion(insertion(1, 1000.0))  # arrived late
    assert not store.add_insertion(insertion(2, 2000.0))  # a resend
    rows = store.insertions("B7")
    assert [r["message_id"] for r in rows] == [ids("vib-1", k)["message_id"] for k in (1, 2)]
    assert rows[0]["rods_xy_m"] == [[1.0, 2.0], [1.8, 2.0]] and rows[0]["depth_ok"] == [True, True]
    assert store.counts().insertions == 2


def test_tokens_are_hashed_checked_and_revocable(store):
    token = store.add_vehicle("vib-1")
    assert store.vehicle_for_token(token) == "vib-1"
    assert store.vehicle_for_token(token + "x") is None
    assert store.vehicle_for_token("vib-2.whatever") is None
    assert store.revoke("vib-1")
    assert store.vehicle_for_token(token) is None
    from sqlalchemy import select

    from vibrack.server.store import vehicles

    with store.engine.connect() as conn:
        row = conn.execute(select(vehicles)).fetchone()
    assert token not in (row.token_hash, row.token_salt)  # no secret at rest


def test_rejections_are_counted(store):
    store.count_rejection("invalid_body")
    store.count_rejection("invalid_body")
    store.count_rejection("unauthenticated")
    assert store.counts().rejected == {"invalid_body": 2, "unauthenticated": 1}


def test_telemetry_is_idempotent_too(store):
    t = Telemetry.model_validate(
        {
            **ids("vib-1", 9),
            "t_s": 5.0,
            "position_m": [1, 2, 3],
            "gnss_fix": 4,
            "heading_deg": 10,
            "boom_deg": 30,
            "stick_deg": -60,
        }
    )
    assert store.add_telemetry(t) and not store.add_telemetry(t)


def test_migrations_are_recorded_and_rerun_safely(store):
    from vibrack.server.store import MIGRATIONS

    assert store.migrate() == max(MIGRATIONS)
    assert store.migrate() == max(MIGRATIONS)


@pytest.mark.parametrize(
    "change, message",
    [
        ({"message_id": ids("vib-1", 99)["message_id"]}, "message_id must be"),
        ({"message_id": "vib-1:99"}, "at least 36 characters"),
        ({"message_id": f"vib-1:{'0' * 32}:{2**63}", "seq": 2**63}, "less than or equal to 9223"),
        ({"seq": True}, "valid integer"),
        ({"start_s": "1000"}, "valid number"),
        ({"rods_xy_m": [[True, 2.0], [1.8, 2.0]]}, "valid number"),
        ({"block_id": "B7/../x"}, "should match pattern"),
        ({"depth_ok": [True]}, "2 rods but 1 depth_ok"),
        ({"dwell_s": -1}, "greater than or equal"),
        ({"rods_xy_m": [[0.0, 0.0]] * 30, "depth_ok": [True] * 30}, "at most 24"),
        ({"rack_angle_deg": 95.0}, "less than or equal to 90"),
        ({"surprise": 1}, "Extra inputs"),
        ({"start_s": "yesterday"}, "valid number"),
    ],
)
def test_bad_messages_are_rejected_with_the_field_named(change, message):
    """Strict: no coercion of strings or booleans into numbers; 64-bit sequence numbers."""
    with pytest.raises(ValidationError, match=message):
        InsertionMessage.model_validate({**insertion(1, 1000.0).model_dump(), **change})


def test_tokens_from_an_older_release_still_verify(store):
    # releases before the keyed digest stored scrypt hashes: those tokens keep working
    from sqlalchemy import update

    from vibrack.server.site_records import secret_hash
    from vibrack.server.store import vehicles

    token = store.add_vehicle("old-1")
    with store.engine.begin() as conn:
        salt = conn.execute(vehicles.select().where(vehicles.c.name == "old-1")).first().token_salt
        conn.execute(
            update(vehicles)
            .where(vehicles.c.name == "old-1")
            .values(token_hash=secret_hash(token, salt))
        )
    store._verified.clear()
    assert store.vehicle_for_token(token) == "old-1"
    assert store.vehicle_for_token(token + "x") is None


def test_a_fleet_is_checked_with_one_query_per_interval(store, store_url):
    """Each message's sender is checked (revoked? rotated?). Read per vehicle, a fleet of
    100 at 4 messages/s made one query per vehicle every interval on the ingest's network
    thread (a third of its time on PostgreSQL, under load); the roster is one query for
    all of them. A vehicle added by another process is known within ``ROSTER_MISS_S``; a
    flood of unknown names cannot make a query each."""
    from sqlalchemy import event

    from vibrack.server.store import Store
    from vibrack.server.vehicles import ROSTER_MISS_S

    tokens = {f"v{k:02d}": store.add_vehicle(f"v{k:02d}") for k in range(30)}
    queries = []
    event.listen(store.engine, "before_cursor_execute", lambda *a: queries.append(a[2]))
    for _ in range(5):
        for name, token in tokens.items():
            assert store.vehicle_active(name)
            assert store.vehicle_for_token(token) == name  # first time: its row, once
    assert len(queries) == 1 + len(tokens)
    queries.clear()
    for k in range(200):
        assert not store.vehicle_active(f"stranger-{k}")
    assert len(queries) <= 1  # within ROSTER_MISS_S of the last read: none, or one
    other = Store(store_url)
    other.add_vehicle("late-1")
    other.close()
    import time

    time.sleep(ROSTER_MISS_S + 0.05)
    assert store.vehicle_active("late-1")


def test_a_vehicle_added_after_the_roster_was_read_is_not_refused_on_its_next_message(
    store, store_url
):
    """Found by the fault test: the roster was read (another vehicle's check), then a new
    vehicle registered elsewhere; its first message verified against its row, its second
    was checked against the roster, which lacked it, and refused."""
    from vibrack.server.store import Store

    first = store.add_vehicle("vib-f")
    for _ in range(2):  # the second check reads the roster
        assert store.vehicle_for_token(first) == "vib-f"
    other = Store(store_url)
    token = other.add_vehicle("vib-r")
    other.close()
    assert store.vehicle_for_token(token) == "vib-r"
    assert store.vehicle_for_token(token) == "vib-r"
