"""Nothing lost, nothing hidden, nothing wrong accepted: each finding of the site trial
(issue "A monitoring system a dam site can trust") as a test, on SQLite and PostgreSQL.

Before these rules: a terminal on a fresh outbox had its messages acknowledged as
duplicates and none stored; one rejected HTTP message blocked everything behind it; the
same id with new content was kept as the first version without a word; ``"20"`` and
booleans were coerced; years 1970, 2100 and rods 1 000 km outside a block were stored; a
``seq`` of 2**31 gave a 500 on PostgreSQL; block ids with ``/`` and self-intersecting
outlines were accepted; a revoked token kept working on a running server."""

import json
import time

import pytest

pytest.importorskip("fastapi")
from fastapi.testclient import TestClient  # noqa: E402

from tests.server.wire import NOW, ids  # noqa: E402
from vibrack.errors import VibrackError  # noqa: E402
from vibrack.server.app import create_app  # noqa: E402

OTHER_OUTBOX = "fedcba9876543210fedcba9876543210"


@pytest.fixture
def site(store):
    store.add_block("B7", "block 7", [[0, 0], [40, 0], [40, 20], [0, 20]])
    token = store.add_vehicle("vib-1")
    c = TestClient(create_app(store))
    c.headers["Authorization"] = f"Bearer {token}"
    return c, store, token


def insertion(seq, outbox=None, **kw):
    k = seq % 30  # times and places within the block and the ingest's window
    body = {
        **(ids("vib-1", seq, outbox) if outbox else ids("vib-1", seq)),
        "block_id": "B7",
        "start_s": NOW + 60.0 * k,
        "end_s": NOW + 60.0 * k + 25,
        "dwell_s": 20.0,
        "rods_xy_m": [[2.0 + k, 2.0], [2.8 + k, 2.0]],
        "depth_ok": [True, True],
        "max_depth_m": 0.6,
    }
    body.update(kw)
    return body


def post(c, body):
    return c.post("/api/v1/insertions", json=body)


def test_a_terminal_on_a_fresh_outbox_is_not_taken_for_resends(site):
    c, store, _ = site
    for seq in (1, 2, 3):
        assert post(c, insertion(seq)).json()["duplicate"] is False
    for seq in (1, 2, 3):  # a new outbox numbers from 1 again, under its own identity
        r = post(c, insertion(seq, OTHER_OUTBOX, start_s=NOW + 1000 + seq, end_s=NOW + 1030 + seq))
        assert r.status_code == 200 and r.json()["duplicate"] is False, r.text
    assert store.counts().insertions == 6


def test_the_same_id_with_other_content_is_a_conflict(site):
    c, store, _ = site
    assert post(c, insertion(1)).status_code == 200
    assert post(c, insertion(1)).json() == {"ack": ids("vib-1", 1)["message_id"], "duplicate": True}
    r = post(c, insertion(1, dwell_s=22.0))
    assert r.status_code == 409 and "conflict" in r.text
    (row,) = store.insertions("B7")
    assert row["dwell_s"] == 20.0 and store.counts().rejected["conflict"] == 1


@pytest.mark.parametrize(
    "change, reason",
    [
        ({"dwell_s": "20"}, "invalid_body"),  # a string is not a number
        ({"rods_xy_m": [[True, 2.0], [2.8, False]]}, "invalid_body"),  # nor is a boolean
        ({"block_id": "B7/x"}, "invalid_body"),  # block ids are slugs
        ({"start_s": 4102444800.0, "end_s": 4102444825.0}, "in_the_future"),  # 2100
        ({"start_s": 5.0, "end_s": 30.0}, "too_old"),  # 1970
        ({"rods_xy_m": [[1e6, 2.0], [1e6 + 0.8, 2.0]]}, "outside_block"),  # 1 000 km away
        ({"block_id": "B99"}, "unknown_block"),
    ],
)
def test_bad_input_is_refused_with_its_reason(site, change, reason):
    c, store, _ = site
    r = post(c, insertion(1, **change))
    assert r.status_code == 422, r.text
    assert store.counts().insertions == 0 and store.counts().rejected == {reason: 1}


def test_a_rod_just_outside_the_edge_is_within_the_margin(site):
    c, store, _ = site
    assert post(c, insertion(1, rods_xy_m=[[-1.5, 2.0], [40.5, 19.0]])).status_code == 200


def test_a_64_bit_sequence_number_is_stored(site):
    c, store, _ = site
    r = post(c, insertion(2**40))
    assert r.status_code == 200, r.text
    assert store.insertions("B7")[0]["seq"] == 2**40


def test_a_rejected_message_does_not_block_the_queue(site, tmp_path):
    """HTTP: the refused message becomes a dead letter with the server's reason; the
    messages behind it are stored; ``vibrack terminal --status`` lists it."""
    from typer.testing import CliRunner

    from vibrack.cli import app as cli
    from vibrack.terminal.outbox import Outbox
    from vibrack.terminal.transport import HttpSender

    c, store, token = site
    box = Outbox(tmp_path / "o.db", "vib-1")
    for k in range(4):
        body = {key: v for key, v in insertion(k + 1).items() if key not in ids("vib-1", 1)}
        box.put("insertion", {**body, "block_id": "B99" if k == 0 else "B7"})
    assert HttpSender(box, token, "http://testserver", client=c).flush() == 3
    assert box.counts() == {"total": 4, "pending": 0, "acked": 3, "dead": 1}
    assert store.counts().insertions == 3
    out = CliRunner().invoke(
        cli, ["terminal", "--machine", "vib-1", "--outbox", str(box.path), "--status"]
    )
    assert out.exit_code == 0 and "1 refused" in out.output and "unknown_block" in out.output


def test_a_revoked_vehicle_is_refused_within_seconds_by_a_running_server(site, store_url):
    """Revoked from another process (another Store on the same database, as ``vibrack
    vehicles revoke`` is): the running server refuses it within REVOCATION_CHECK_S."""
    from vibrack.server.store import REVOCATION_CHECK_S, Store

    c, store, _ = site
    assert post(c, insertion(1)).status_code == 200
    other = Store(store_url)
    assert other.revoke("vib-1")
    other.close()
    time.sleep(REVOCATION_CHECK_S + 0.1)
    assert post(c, insertion(2)).status_code == 401
    assert store.counts().insertions == 1


@pytest.mark.parametrize(
    "block_id, outline, match",
    [
        ("B7/../x", [[0, 0], [1, 0], [1, 1]], "block id"),
        ("B8", [[0, 0], [10, 10], [10, 0], [0, 10]], "not a simple polygon"),  # a bow tie
        ("B8", [[0, 0], [1, 1], [2, 2]], "not a simple polygon"),  # no area
        ("B8", [[0, 0], [1, 0]], "3 or more"),
        ("B7", [[0, 0], [1, 0], [1, 1]], "exists already"),
    ],
)
def test_blocks_are_slugs_with_simple_outlines(site, block_id, outline, match):
    _, store, _ = site
    with pytest.raises(VibrackError, match=match):
        store.add_block(block_id, "x", outline)


def test_block_and_vehicle_mistakes_on_the_command_line_are_one_line(site, store_url):
    from typer.testing import CliRunner

    from vibrack.cli import app as cli

    run = CliRunner().invoke
    for args in (
        ["blocks", "add", "B7", "--outline", "0,0;5,0;5,5", "--db", store_url],
        ["blocks", "add", "B9", "--outline", "0,0;5,5;5,0;0,5", "--db", store_url],
        ["vehicles", "add", "vib-1", "--db", store_url],
    ):
        out = run(cli, args)
        assert out.exit_code == 2 and "Traceback" not in out.output, out.output
        assert len(out.output.strip().splitlines()) == 1, out.output


def test_a_version_2_database_gains_digests_and_64_bit_sequence_numbers(store_url):
    """Migration 3 on a database made before it: columns added, seq widened (PostgreSQL)."""
    from sqlalchemy import create_engine, inspect, text

    from vibrack.server import store as store_mod

    s = store_mod.Store(store_url)
    s.close()
    eng = create_engine(store_url)
    with eng.begin() as conn:  # back to version 2's columns
        for table, column in (
            ("insertions", "digest"),
            ("telemetry", "digest"),
            ("blocks", "created_s"),
        ):
            conn.execute(text(f"ALTER TABLE {table} DROP COLUMN {column}"))
        if conn.dialect.name == "postgresql":
            conn.execute(text("ALTER TABLE insertions ALTER COLUMN seq TYPE INTEGER"))
        conn.execute(text("DELETE FROM schema_version WHERE version >= 3"))
    eng.dispose()
    s = store_mod.Store(store_url)
    assert s.migrate() == max(store_mod.MIGRATIONS)
    cols = {c["name"] for c in inspect(s.engine).get_columns("insertions")}
    assert "digest" in cols
    s.add_block("B1", "b", [[0, 0], [10, 0], [10, 10]])
    from vibrack.server.messages import InsertionMessage

    msg = InsertionMessage.model_validate_json(
        json.dumps(
            {**insertion(2**40), "block_id": "B1", "rods_xy_m": [[1.0, 1.0]], "depth_ok": [True]}
        )
    )
    assert s.add_insertion(msg)
    s.close()


FAR = [[1e6, 2.0], [1e6 + 0.8, 2.0]]  # 1 000 km east of the block: a wrong origin


def test_an_insertion_outside_its_block_raises_an_alarm_when_refused(site):
    c, store, _ = site
    assert post(c, insertion(1, rods_xy_m=FAR)).status_code == 422
    assert post(c, insertion(1, rods_xy_m=FAR)).status_code == 422  # resent: one alarm
    (alarm,) = store.alarms("B7")
    assert alarm["kind"] == "outside_block" and "refused" in alarm["message"]
    assert alarm["x_m"] is None  # off the map: the message says where


def test_a_site_that_keeps_every_record_stores_it_flagged_off_coverage_and_maps(store):
    """``--outside-block flag``: the insertion is stored with its reason, raises its
    alarm, counts in no KPI, is drawn on no map (the map stays the block) and is listed
    beside the map and in the CSV."""
    from vibrack.server.export import insertions_csv
    from vibrack.server.ingest_rules import IngestPolicy
    from vibrack.server.report import build_report, plan_map_png, report_html

    store.add_block("B7", "block 7", [[0, 0], [40, 0], [40, 20], [0, 20]])
    c = TestClient(create_app(store, policy=IngestPolicy(outside_block="flag"), public_read=True))
    c.headers["Authorization"] = f"Bearer {store.add_vehicle('vib-1')}"
    assert post(c, insertion(1)).status_code == 200
    r = post(c, insertion(2, rods_xy_m=FAR))
    assert r.status_code == 200 and r.json()["duplicate"] is False
    rows = {row["seq"]: row for row in c.get("/api/v1/blocks/B7/insertions").json()}
    assert rows[2]["status"] == "flagged" and rows[2]["flag"].startswith("outside_block: a rod")
    assert rows[1]["status"] == "ok" and rows[1]["flag"] is None
    kpis = c.get("/api/v1/blocks/B7/coverage").json()["kpis"]
    assert kpis["insertions"] == 1
    (alarm,) = store.alarms("B7")
    assert alarm["kind"] == "outside_block" and "stored flagged" in alarm["message"]
    day = time.strftime("%Y-%m-%d", time.gmtime(NOW))
    rep = build_report(store, "B7", day)
    assert rep["kpis"]["insertions"] == 1
    assert [r["seq"] for r in rep["off_map"]] == [2]
    assert "Insertions off the map" in report_html(rep) and plan_map_png(rep)[:4] == b"\x89PNG"
    csv_rows = insertions_csv(store, c.app.state.site.grid("B7"), "B7").splitlines()
    assert csv_rows[0].endswith(",status,flag")
    assert sum(",flagged,outside_block: a rod" in line for line in csv_rows) == 1


def test_the_outside_block_choice_is_checked(store):
    from vibrack.server.ingest_rules import IngestPolicy

    with pytest.raises(ValueError, match="outside_block = 'keep'"):
        IngestPolicy(outside_block="keep")
