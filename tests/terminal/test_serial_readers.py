"""Serial readers of a real machine (pyserial's loop:// port stands in for RS232), the
sensor hub's reading, stale values, bad lines counted, and the terminal on them."""

import math
import time

import pytest

serial = pytest.importorskip("serial", reason="pip install -e '.[server]' (pyserial)")

from vibrack.terminal.nmea import with_checksum  # noqa: E402
from vibrack.terminal.serial_readers import (  # noqa: E402
    SensorHub,
    SerialLineReader,
    lonlat_to_plan,
    parse_devices_line,
    parse_gnss_line,
)

ORIGIN = (106.5, 29.5)  # lon, lat of plan (0, 0)


def gga(lat_deg, lon_deg, quality=4, alt=312.0):
    # RTK receivers write 7-8 decimals of minutes (1e-7 min = 0.2 mm)
    lat = f"{int(lat_deg):02d}{(lat_deg % 1) * 60:011.8f}"
    lon = f"{int(lon_deg):03d}{(lon_deg % 1) * 60:011.8f}"
    return with_checksum(f"GNGGA,081500.00,{lat},N,{lon},E,{quality},18,0.7,{alt},M,0,M,,")


def wait_for(cond, timeout=5.0):
    end = time.time() + timeout
    while time.time() < end and not cond():
        time.sleep(0.02)
    return cond()


def test_plan_metres_round_trip_with_the_geojson_export():
    import numpy as np

    from vibrack.server.geojson import plan_to_lonlat

    lon, lat = plan_to_lonlat(np.array([12.5, -40.0]), ORIGIN)
    assert lonlat_to_plan(lon, lat, ORIGIN) == pytest.approx((12.5, -40.0), abs=1e-6)


def test_readers_on_loop_ports_give_one_reading_and_count_bad_lines():
    gnss = SerialLineReader("loop://", parse_gnss_line).start()
    dev = SerialLineReader("loop://", parse_devices_line).start()
    try:
        assert wait_for(lambda: gnss.port is not None and dev.port is not None)
        # 10 m east, 20 m north of the origin
        lon = ORIGIN[0] + math.degrees(10.0 / (6_378_137.0 * math.cos(math.radians(ORIGIN[1]))))
        lat = ORIGIN[1] + math.degrees(20.0 / 6_378_137.0)
        lines = [gga(lat, lon), with_checksum("GNHDT,93.5,T"), "$GNGGA,garbage*00"]
        gnss.port.write(("\r\n".join(lines) + "\r\n").encode())
        dev_lines = [
            with_checksum("VBINC,boom,-21.5,0.3"),
            with_checksum("VBINC,stick,48.0,-0.1"),
            with_checksum("VBLSR,laser0,1.85,80"),
            with_checksum("VBLSR,laser1,1.90,0"),  # no signal: not a range
            with_checksum("VBLSR,laser1,abc,80"),
        ]
        dev.port.write(("\r\n".join(dev_lines) + "\r\n").encode())
        assert wait_for(lambda: gnss.stats.lines + gnss.stats.bad_lines == 3)
        assert wait_for(lambda: dev.stats.lines + dev.stats.bad_lines == 5)
        hub = SensorHub(gnss, dev, ORIGIN, origin_alt_m=300.0)
        r = hub.reading()
        assert r.gnss_fix == 4 and r.gnss_m == pytest.approx([10.0, 20.0, 12.0], abs=0.02)
        assert r.heading_deg == 93.5 and r.inclinometer_boom_deg == -21.5
        assert r.inclinometer_stick_deg == 48.0
        assert r.laser_m[0] == 1.85 and math.isnan(r.laser_m[1])
        assert gnss.stats.bad_lines == 1 and dev.stats.bad_lines == 1
        assert "checksum" in gnss.stats.last_error or "GGA" in gnss.stats.last_error
        stale = hub.reading(now=time.time() + 10)  # nothing new for 10 s
        assert stale.gnss_fix == 0 and math.isnan(stale.heading_deg)
        assert math.isnan(stale.inclinometer_boom_deg) and math.isnan(stale.gnss_m[0])
    finally:
        gnss.stop()
        dev.stop()


def test_a_port_that_cannot_open_is_retried_not_fatal():
    r = SerialLineReader("socket://127.0.0.1:9", parse_gnss_line).start()  # nothing listens
    try:
        assert wait_for(lambda: r.stats.reopened >= 1)
        assert "127.0.0.1:9" in r.stats.last_error
    finally:
        r.stop()


def test_terminal_with_stale_sensors_sends_valid_telemetry_and_places_no_rods(tmp_path):
    import numpy as np

    from vibrack.pipeline.sources import Frame
    from vibrack.server.messages import Telemetry
    from vibrack.terminal.outbox import Outbox
    from vibrack.terminal.rods import MachineGeometry
    from vibrack.terminal.run import TerminalConfig, TerminalLoop
    from vibrack.terminal.serial_readers import HubReading

    class FixedAngle:
        def process(self, frame):
            from types import SimpleNamespace

            return SimpleNamespace(
                filtered_deg=5.0, result=SimpleNamespace(ok=True, angle_std_deg=0.5)
            )

    box = Outbox(tmp_path / "o.db", "m1")
    loop = TerminalLoop(TerminalConfig("m1", "B", MachineGeometry()), FixedAngle(), box)
    nan = float("nan")
    loop.step(
        Frame(0, 100.0, np.zeros((4, 4, 3), np.uint8)),
        HubReading(nan, nan, nan, [nan] * 3, 0, [nan, nan]),
    )
    msg = box.pending(10)[0]
    t = Telemetry.model_validate(msg.body)  # what the server will accept
    assert t.position_m is None and t.heading_deg is None and t.rods_xy_m == []
    assert loop.stats["no_sensors"] == 1 and loop.stats["no_rtk"] == 1


def test_terminal_cli_on_a_real_machine_setup_keeps_its_messages_when_the_server_is_down(tmp_path):
    from pathlib import Path

    import cv2
    import numpy as np
    from typer.testing import CliRunner

    from vibrack.cli import app

    weights = Path(__file__).parents[2] / "weights" / "rack_pose.onnx"
    if not weights.is_file():
        pytest.skip("no shipped weights")
    video = tmp_path / "cab.mp4"
    w = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 4, (320, 240))
    for k in range(12):
        w.write(np.full((240, 320, 3), 40 + 10 * k, np.uint8))
    w.release()
    args = ["terminal", "--machine", "m1", "--token", "m1.x", "--block", "B"]
    args += ["--server", "http://127.0.0.1:9", "--weights", str(weights)]
    args += ["--outbox", str(tmp_path / "o.db"), "--camera", str(video)]
    bad = CliRunner().invoke(app, args)
    assert bad.exit_code == 2 and "--gnss-port" in bad.output
    args += ["--gnss-port", "loop://", "--device-port", "loop://", "--origin", "106.5,29.5"]
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 0, r.output
    assert "sensor lines" in r.output and "still in the outbox" in r.output
    assert "0 acknowledged" in r.output
