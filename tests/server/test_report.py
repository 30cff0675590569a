"""The day's block report: HTML, PDF and PNG from the API and the CLI."""

import datetime as dt

import pytest

pytest.importorskip("fastapi")
from fastapi.testclient import TestClient  # noqa: E402
from typer.testing import CliRunner  # noqa: E402

from tests.server.wire import ids  # noqa: E402
from vibrack.cli import app as cli  # noqa: E402
from vibrack.server.app import create_app  # noqa: E402
from vibrack.server.report import build_report, day_window  # noqa: E402

# yesterday (UTC), 08:00: within the ingest's window of a week, whatever the date
_YESTERDAY = dt.datetime.now(dt.UTC).date() - dt.timedelta(days=1)
DAY = _YESTERDAY.isoformat()
T0 = dt.datetime(_YESTERDAY.year, _YESTERDAY.month, _YESTERDAY.day, 8, tzinfo=dt.UTC).timestamp()


def insertion(seq, x, t, dwell=20.0):
    return {
        **ids("vib-1", seq),
        "block_id": "B7",
        "start_s": t,
        "end_s": t + dwell + 5,
        "dwell_s": dwell,
        "rods_xy_m": [[x, 1.0], [x + 0.8, 1.0]],
        "depth_ok": [True, True],
        "max_depth_m": 0.6,
        "rack_angle_deg": 2.0,
        "angle_quality": 0.5,
    }


def telemetry(seq, t, fix=4):
    return {
        **ids("vib-1", seq),
        "t_s": t,
        "position_m": [0, 0, 0],
        "gnss_fix": fix,
        "heading_deg": 0,
        "boom_deg": 0,
        "stick_deg": 0,
    }


@pytest.fixture
def filled(store):
    store.add_block(
        "B7", "block 7", [[0, 0], [10, 0], [10, 3], [0, 3]], layer=12, created_s=T0 - 3 * 86400
    )
    c = TestClient(create_app(store, public_read=True))
    c.headers["Authorization"] = f"Bearer {store.add_vehicle('vib-1')}"
    c.post("/api/v1/insertions", json=insertion(1, 1.0, T0 - 86400))  # the day before
    c.post("/api/v1/insertions", json=insertion(2, 3.0, T0, dwell=8.0))
    c.post("/api/v1/insertions", json=insertion(3, 7.0, T0 + 60))
    for k in range(10):  # 10 s of telemetry with a 30 s gap, 2 of them float
        t = T0 + k + (30 if k >= 5 else 0)
        c.post("/api/v1/telemetry", json=telemetry(10 + k, t, fix=5 if k < 2 else 4))
    return c, store


def test_report_of_a_day_counts_that_day_and_the_block_up_to_its_end(filled):
    _, store = filled
    rep = build_report(store, "B7", DAY)
    assert [r["message_id"] for r in rep["insertions"]] == [
        ids("vib-1", k)["message_id"] for k in (2, 3)
    ]
    assert rep["kpis"]["insertions"] == 3  # the block's state includes the day before
    q = rep["quality"]["machines"]["vib-1"]
    assert q == {"telemetry": 10, "rtk_fixed_pct": 80.0, "gaps": 1, "longest_gap_s": 31.0}
    assert [a["kind"] for a in rep["alarms"]] == ["dwell_short", "left_under"]
    before = build_report(store, "B7", (_YESTERDAY - dt.timedelta(days=1)).isoformat())
    assert before["kpis"]["insertions"] == 1 and before["alarms"] == []
    with pytest.raises(ValueError, match="YYYY-MM-DD"):
        day_window("14.12.2026")


def test_report_formats_from_the_api(filled):
    c, _ = filled
    page = c.get(f"/api/v1/blocks/B7/report?day={DAY}")
    assert page.status_code == 200 and "data:image/png;base64," in page.text
    assert "dwell_short" in page.text and "Sign-off" in page.text and "80.0 %" in page.text
    pdf = c.get(f"/api/v1/blocks/B7/report?day={DAY}&format=pdf")
    assert pdf.headers["content-type"] == "application/pdf" and pdf.content.startswith(b"%PDF")
    png = c.get("/api/v1/blocks/B7/report?format=png")
    assert png.content.startswith(b"\x89PNG")
    assert c.get("/api/v1/blocks/NOPE/report").status_code == 404
    assert c.get("/api/v1/blocks/B7/report?format=doc").status_code == 422
    assert c.get("/api/v1/blocks/B7/report?day=yesterday").status_code == 422


def test_report_cli_writes_the_three_files(filled, tmp_path):
    _, store = filled
    out = tmp_path / "rep"
    r = CliRunner().invoke(
        cli, ["report", "B7", "--day", DAY, "--db", store.url, "--out", str(out)]
    )
    assert r.exit_code == 0, r.output
    assert "2 alarms" in r.output
    assert {p.name for p in out.iterdir()} == {"report.html", "report.pdf", "plan.png"}
    bad = CliRunner().invoke(cli, ["report", "NOPE", "--db", store.url, "--out", str(out)])
    assert bad.exit_code == 2 and "no block" in bad.output


def test_operators_add_from_the_cli(store):
    r = CliRunner().invoke(
        cli, ["operators", "add", "ana", "--db", store.url], input="short\nshort\n"
    )
    assert r.exit_code == 2 and "at least 8" in r.output
    r = CliRunner().invoke(
        cli,
        ["operators", "add", "ana", "--db", store.url],
        env={"VIBRACK_PASSWORD": "correct horse"},
    )
    assert r.exit_code == 0 and store.check_operator("ana", "correct horse")
    assert not store.check_operator("ana", "wrong")


def test_a_day_is_the_sites_day_in_its_time_zone(store):
    """``--site-tz``: the report's day runs midnight to midnight on the site's clock and
    its times are shown in it.  Before: reports used UTC days, the screen the browser's."""
    start, end, _ = day_window("2026-12-14", "Asia/Shanghai")
    assert start == dt.datetime(2026, 12, 13, 16, tzinfo=dt.UTC).timestamp()
    assert end - start == 86400.0
    start, end, _ = day_window("2026-03-29", "Europe/Berlin")  # clocks go forward: 23 h
    assert end - start == 23 * 3600.0
    with pytest.raises(ValueError, match="IANA name"):
        day_window("2026-12-14", "Mars/Olympus")
    store.add_block("B1", "b", [[0, 0], [10, 0], [10, 3]], created_s=T0 - 86400)
    c = TestClient(create_app(store, site_tz="Asia/Shanghai", public_read=True))
    assert c.get("/api/health").json()["site_tz"] == "Asia/Shanghai"
    page = c.get(f"/api/v1/blocks/B1/report?day={DAY}").text
    assert "(Asia/Shanghai)" in page
    out = CliRunner().invoke(cli, ["report", "B1", "--site-tz", "Nowhere/Town", "--db", store.url])
    assert out.exit_code == 2 and "IANA" in out.output
