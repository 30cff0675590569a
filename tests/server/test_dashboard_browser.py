"""The dashboard in a real headless Chromium (Playwright driving Debian's /usr/bin/chromium;
no browser is downloaded): it loads, shows an insertion the moment it is stored, lets a
logged-in operator acknowledge a live alarm, and saves a screenshot (README figure:
``VIBRACK_SCREENSHOT_DIR=docs/images python -m pytest tests/server/test_dashboard_browser.py``).
"""

import os
import socket
import threading
import time
from pathlib import Path

import pytest

from tests.server.wire import NOW, ids  # noqa: E402

pytest.importorskip("fastapi")
sync_api = pytest.importorskip("playwright.sync_api", reason="pip install -e '.[test]'")
CHROMIUM = Path("/usr/bin/chromium")
pytestmark = pytest.mark.skipif(
    not CHROMIUM.exists(), reason="no /usr/bin/chromium: apt-get install chromium (.ci/run does)"
)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def insertion(seq, x, y, dwell=20.0, deep=True, t0=NOW):
    rods = [[x + dx, y + dy] for dx in (0.0, 0.8, 1.6) for dy in (0.0, 0.6)]
    return {
        **ids("vib-1", seq),
        "block_id": "B7-L12",
        "start_s": t0 + 40 * seq,
        "end_s": t0 + 40 * seq + dwell + 6,
        "dwell_s": dwell,
        "rods_xy_m": rods,
        "depth_ok": [deep] * 6,
        "max_depth_m": 0.62,
        "rack_angle_deg": 3.0,
        "angle_quality": 0.4,
    }


def telemetry(seq, rods, t0=NOW):
    return {
        **ids("vib-1", seq),
        "t_s": t0 + seq,
        "position_m": [0.0, 0.0, 0.0],
        "gnss_fix": 4,
        "heading_deg": 12.0,
        "boom_deg": -18.0,
        "stick_deg": 35.0,
        "rack_angle_deg": 3.0,
        "angle_quality": 0.4,
        "rods_xy_m": rods,
        "depth_m": 0.3,
        "phase": "vibrate",
        "simulated": True,
    }


def cab_camera_jpeg() -> bytes | None:
    """One cab-camera frame of the simulator (None without MuJoCo)."""
    try:
        os.environ.setdefault("MUJOCO_GL", "egl")
        import cv2

        from vibrack.sim.episode import Episode
        from vibrack.sim.scenario import Scenario
    except ImportError:
        return None
    ep = Episode(Scenario(seed=3), index=0)
    try:
        f = next(ep.frames(1, start_s=30.0))
    finally:
        ep.close()
    ok, jpeg = cv2.imencode(".jpg", cv2.cvtColor(f.image, cv2.COLOR_RGB2BGR))
    return jpeg.tobytes() if ok else None


@pytest.fixture
def server(tmp_path, store_url):
    import httpx
    import uvicorn

    from vibrack.server.app import create_app
    from vibrack.server.store import Store

    store = Store(store_url)
    store.add_block("B7-L12", "block 7 lift 12", [[0, 0], [16, 0], [16, 8], [0, 8]], cell_m=0.05)
    token = store.add_vehicle("vib-1")
    store.add_operator("ana", "correct horse")
    store.add_block(
        "Z9.x_odd-1", "a block id with every allowed odd character", [[0, 0], [4, 0], [4, 4]]
    )
    port = free_port()
    app = create_app(store, public_read=True)  # a screen on the site network
    srv = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=srv.run, daemon=True)
    thread.start()
    url = f"http://127.0.0.1:{port}"
    client = httpx.Client(base_url=url, headers={"Authorization": f"Bearer {token}"})
    deadline = time.time() + 20
    while time.time() < deadline:
        try:
            if client.get("/api/health").status_code == 200:
                break
        except httpx.TransportError:
            time.sleep(0.1)
    # a morning's work on the block: two strips, one short dwell
    seq = 0
    for row, y in enumerate((0.6, 2.55)):
        xs = [0.5 + 2.35 * k for k in range(6)]
        for x in xs if row == 0 else xs[::-1]:
            seq += 1
            r = client.post(
                "/api/v1/insertions", json=insertion(seq, x, y, 9.0 if seq == 4 else 20.0)
            )
            assert r.status_code == 200, r.text
    yield url, client, store, seq, app
    client.close()
    srv.should_exit = True
    thread.join(timeout=10)
    store.close()


def open_dashboard(p, url):
    """(browser, page, page errors) with the dashboard loaded and its live feed on."""
    browser = p.chromium.launch(
        executable_path=str(CHROMIUM), args=["--no-sandbox", "--disable-background-networking"]
    )
    page = browser.new_page(viewport={"width": 1400, "height": 1500})
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(url)
    sync_api.expect(page.locator("#live")).to_have_text("live", timeout=15000)
    return browser, page, errors


def test_dashboard_shows_an_insertion_live_and_an_operator_acknowledges_an_alarm(server, tmp_path):
    url, client, store, seq, _ = server
    shots = Path(os.environ.get("VIBRACK_SCREENSHOT_DIR") or tmp_path)
    with sync_api.sync_playwright() as p:
        browser, page, errors = open_dashboard(p, url)
        expect = sync_api.expect
        expect(page.locator("#insertion-count")).to_have_text(str(seq))
        assert page.locator("#plan-map .main-svg").count() > 0  # Plotly drew the plan

        # a new insertion appears without a reload, with its status
        r = client.post("/api/v1/insertions", json=insertion(seq + 1, 12.25, 4.5, dwell=42.0))
        assert r.status_code == 200
        expect(page.locator("#insertion-count")).to_have_text(str(seq + 1), timeout=10000)
        row = ids("vib-1", seq + 1)["message_id"]
        expect(page.locator(f'#insertions tr[data-id="{row}"] td').nth(4)).to_have_text("long")
        # its dwell-too-long alarm arrives live; only a logged-in operator can acknowledge
        alarm = page.locator("#alarms li", has_text="above 30 s")
        expect(alarm).to_have_count(1, timeout=10000)
        expect(alarm.locator("button")).to_have_count(0)
        page.fill("#login-name", "ana")
        page.fill("#login-password", "correct horse")
        page.click("#login button")
        expect(page.locator("#who-name")).to_have_text("operator ana")
        page.locator("#alarms li", has_text="above 30 s").locator("button").click()
        expect(page.locator("#alarms li.acked", has_text="above 30 s")).to_have_count(1)
        assert any(a["ack_by"] == "ana" for a in store.alarms())

        # the machine's telemetry brings up the operator panel of a simulated machine
        rods = [[12.25 + dx, 4.5 + dy] for dx in (0, 0.8, 1.6) for dy in (0, 0.6)]
        client.post("/api/v1/telemetry", json=telemetry(seq + 2, rods))
        frame = cab_camera_jpeg()
        if frame is not None:
            assert client.put("/api/v1/machines/vib-1/camera", content=frame).status_code == 200
            client.post("/api/v1/telemetry", json=telemetry(seq + 3, rods))
        expect(page.locator("#operator-panel")).to_be_visible(timeout=10000)
        page.fill("#goto-x", "9.5")
        page.click("#goto button[type=submit]")
        expect(page.locator("#cmd-status")).to_contain_text("sent")
        assert store.commands("vib-1")[0]["body"]["x_m"] == 9.5
        time.sleep(1.5)  # the plan redraw is throttled to 0.5 s
        shots.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(shots / "dashboard.png"), full_page=True)
        browser.close()
    assert not errors, errors
    assert (shots / "dashboard.png").stat().st_size > 20_000


def test_the_angle_chart_has_points_and_an_offline_machine_is_shown_offline(server):
    """Before: the angle chart drew one point per machine as a line, so it stayed empty,
    and a machine whose terminal had stopped still showed RTK "fixed" with no age."""
    url, client, store, seq, app = server
    recent = time.time() - 20
    for k in range(5):  # the last seconds of vib-1's angles
        client.post("/api/v1/telemetry", json=telemetry(seq + 10 + k, [], t0=recent + k - seq - 10))
    token2 = store.add_vehicle("vib-2")
    t2 = {**telemetry(1, [], t0=recent - 1), **ids("vib-2", 1)}
    r = client.post("/api/v1/telemetry", json=t2, headers={"Authorization": f"Bearer {token2}"})
    assert r.status_code == 200, r.text
    app.state.site.feed.machines["vib-2"]["received_s"] -= 600  # its terminal stopped
    with sync_api.sync_playwright() as p:
        browser, page, errors = open_dashboard(p, url)
        expect = sync_api.expect
        expect(page.locator('#machines tr[data-machine="vib-2"] td').nth(1)).to_have_text("offline")
        expect(page.locator('#machines tr[data-machine="vib-2"] td').nth(5)).to_contain_text(
            "min ago"
        )
        expect(page.locator('#machines tr[data-machine="vib-1"] td').nth(1)).to_have_text("fixed")
        points = page.locator("#angle-chart .scatterlayer path.point")
        expect(points.first).to_be_visible(timeout=10000)
        assert points.count() >= 5, points.count()
        # a block id with odd (allowed) characters selects and draws like any other
        page.select_option("#block", "Z9.x_odd-1")
        expect(page.locator("#insertion-count")).to_have_text("0", timeout=10000)
        browser.close()
    assert not errors, errors


def test_a_stray_insertion_is_listed_and_the_map_stays_the_block(server):
    """Before: an insertion 1 000 km away rescaled the plan map to 1 000 km and hid the
    block. Stored flagged (``--outside-block flag``), it is listed beside the map, and
    the map's axes stay the block's grid."""
    from vibrack.server.messages import InsertionMessage

    url, client, store, seq, _ = server
    far = insertion(seq + 20, 1e6, 2.0)
    msg = InsertionMessage.model_validate(far)
    store.store_batch([msg], {msg.message_id: "outside_block: a rod 999984.0 m outside"})
    with sync_api.sync_playwright() as p:
        browser, page, errors = open_dashboard(p, url)
        expect = sync_api.expect
        expect(page.locator("#off-map li")).to_have_count(1, timeout=10000)
        expect(page.locator("#off-map li")).to_contain_text("outside_block")
        expect(page.locator("#off-map-box")).to_be_visible()
        x_range = page.evaluate("document.getElementById('plan-map').layout.xaxis.range")
        assert -2 < x_range[0] < 0.5 and 15.5 < x_range[1] < 18, x_range  # the 16 m block
        browser.close()
    assert not errors, errors


def test_without_public_read_the_page_asks_for_a_login_first(store_url):
    """A site that does not serve its dashboard openly: the page shows nothing of the
    site until someone logs in; a viewer then sees it, with no acknowledge buttons."""
    import httpx
    import uvicorn

    from vibrack.server.app import create_app
    from vibrack.server.store import Store

    store = Store(store_url)
    store.add_block("B7-L12", "block 7 lift 12", [[0, 0], [16, 0], [16, 8], [0, 8]])
    vib1 = {"Authorization": f"Bearer {store.add_vehicle('vib-1')}"}
    store.add_operator("vic", "correct horse", "viewer")
    port = free_port()
    srv = uvicorn.Server(
        uvicorn.Config(create_app(store), host="127.0.0.1", port=port, log_level="warning")
    )
    thread = threading.Thread(target=srv.run, daemon=True)
    thread.start()
    url = f"http://127.0.0.1:{port}"
    try:
        assert wait_up(url)
        r = httpx.post(
            f"{url}/api/v1/insertions", json=insertion(1, 0.5, 0.6, dwell=45.0), headers=vib1
        )
        assert r.status_code == 200, r.text
        with sync_api.sync_playwright() as p:
            browser = p.chromium.launch(
                executable_path=str(CHROMIUM),
                args=["--no-sandbox", "--disable-background-networking"],
            )
            page = browser.new_page()
            page.goto(url)
            expect = sync_api.expect
            expect(page.locator("#live")).to_have_text("log in to see the site", timeout=15000)
            assert page.locator("#block option").count() == 0
            page.fill("#login-name", "vic")
            page.fill("#login-password", "correct horse")
            page.click("#login button")
            expect(page.locator("#who-name")).to_have_text("viewer vic")
            expect(page.locator("#live")).to_have_text("live", timeout=15000)
            expect(page.locator("#insertion-count")).to_have_text("1")
            expect(page.locator("#alarms li", has_text="above 30 s")).to_have_count(1)
            expect(page.locator("#alarms li button")).to_have_count(0)  # a viewer only reads
            browser.close()
    finally:
        srv.should_exit = True
        thread.join(timeout=10)
        store.close()


def wait_up(url, timeout=20.0):
    import httpx

    end = time.time() + timeout
    while time.time() < end:
        try:
            if httpx.get(f"{url}/api/health").status_code == 200:
                return True
        except httpx.TransportError:
            time.sleep(0.1)
    return False
