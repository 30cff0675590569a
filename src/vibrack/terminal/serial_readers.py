"""Serial-port readers of a real machine's sensors (pyserial), and the hub that turns
their latest lines into one sensor reading per camera frame.

Ports are pyserial URLs: ``/dev/ttyUSB0`` (RS232 through a USB adapter), ``socket://
host:port`` (a serial-to-Ethernet server) or ``loop://`` (tests).  Each reader is a
thread that reads lines, parses them (``nmea.py``: GGA and HDT from the GNSS receiver;
``$VBINC`` inclinometers and ``$VBLSR`` lasers from the device port), keeps the latest
value per device with the time it came, and counts good and bad lines; a port that
fails is reopened with backoff (1, 2, 4 ... 16 s), so a loose plug costs readings, not
the terminal.

:class:`SensorHub` snapshots them in the form the terminal loop takes (the same fields
as the simulator's ``SensorReading``).  A value older than ``stale_s`` is not used: a
stale GNSS fix reads as quality 0 (untrusted: no rods placed), stale angles and ranges
as NaN.  Positions: WGS-84 -> plan metres on the local tangent plane about the block's
origin (the inverse of ``server.geojson.plan_to_lonlat``).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from vibrack.server.geojson import EARTH_RADIUS_M
from vibrack.terminal.nmea import (
    GgaFix,
    InclinometerReading,
    LaserReading,
    SensorLineError,
    parse_device_line,
    parse_gga,
    parse_hdt,
)

log = logging.getLogger(__name__)


def lonlat_to_plan(lon_deg: float, lat_deg: float, origin_lonlat: tuple[float, float]):
    """Plan metres (x east, y north) of a WGS-84 point about the block's origin."""
    lon0, lat0 = origin_lonlat
    y = math.radians(lat_deg - lat0) * EARTH_RADIUS_M
    x = math.radians(lon_deg - lon0) * EARTH_RADIUS_M * math.cos(math.radians(lat0))
    return x, y


def parse_gnss_line(line: str):
    """A GNSS port carries GGA (position) and HDT (heading) sentences."""
    head = line.strip()[3:6]
    if head == "HDT":
        return ("heading", parse_hdt(line))
    return ("fix", parse_gga(line))


def parse_devices_line(line: str):
    r = parse_device_line(line)
    return (r.device, r)


@dataclass
class ReaderStats:
    lines: int = 0
    bad_lines: int = 0
    reopened: int = 0
    last_error: str = ""


@dataclass
class SerialLineReader:
    """A thread reading ``url`` line by line into ``latest`` (key -> (value, time s))."""

    url: str
    parse: Callable[[str], tuple[str, object]]
    baudrate: int = 115200
    latest: dict = field(default_factory=dict)
    stats: ReaderStats = field(default_factory=ReaderStats)

    def __post_init__(self) -> None:
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"serial {self.url}", daemon=True)
        self.port = None

    def start(self) -> SerialLineReader:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=3)
        if self.port is not None:
            self.port.close()

    def open(self):
        import serial

        return serial.serial_for_url(self.url, baudrate=self.baudrate, timeout=0.5)

    def feed(self, raw: bytes) -> None:
        """One line as read from the port."""
        line = raw.decode("ascii", errors="replace").strip()
        if not line:
            return
        try:
            key, value = self.parse(line)
        except SensorLineError as err:
            self.stats.bad_lines += 1
            self.stats.last_error = str(err)
            return
        self.stats.lines += 1
        self.latest[key] = (value, time.time())

    def _run(self) -> None:
        import serial

        delay = 1.0
        while not self._stop.is_set():
            try:
                if self.port is None:
                    self.port = self.open()
                    delay = 1.0
                raw = self.port.readline()
                if raw:
                    self.feed(raw)
            except (serial.SerialException, OSError) as err:
                self.stats.last_error = f"{self.url}: {err}"
                log.warning("%s; reopening in %.0f s", self.stats.last_error, delay)
                if self.port is not None:
                    self.port.close()
                    self.port = None
                self.stats.reopened += 1
                self._stop.wait(delay)
                delay = min(delay * 2, 16.0)


@dataclass
class HubReading:
    """The fields :class:`~vibrack.terminal.run.TerminalLoop` reads."""

    inclinometer_boom_deg: float
    inclinometer_stick_deg: float
    heading_deg: float
    gnss_m: list[float]
    gnss_fix: int
    laser_m: list[float]


class SensorHub:
    """The latest of every device, as one reading.

    Args:
        gnss: reader of the GNSS port (GGA + HDT).
        devices: reader of the device port (inclinometers ``boom`` / ``stick``, lasers
            ``laser0`` / ``laser1``).
        origin_lonlat: WGS-84 lon / lat of plan (0, 0) (the block's ``origin_lonlat``).
        origin_alt_m: altitude of plan z = 0.
        stale_s: older values are not used.
    """

    def __init__(
        self,
        gnss: SerialLineReader,
        devices: SerialLineReader,
        origin_lonlat: tuple[float, float],
        origin_alt_m: float = 0.0,
        stale_s: float = 2.0,
        lasers: tuple[str, ...] = ("laser0", "laser1"),
    ):
        self.gnss, self.devices = gnss, devices
        self.origin, self.origin_alt_m = origin_lonlat, origin_alt_m
        self.stale_s = stale_s
        self.lasers = lasers

    def _fresh(self, latest: dict, key: str, now: float):
        v = latest.get(key)
        return v[0] if v is not None and now - v[1] <= self.stale_s else None

    def reading(self, now: float | None = None) -> HubReading:
        now = time.time() if now is None else now
        fix: GgaFix | None = self._fresh(self.gnss.latest, "fix", now)
        heading = self._fresh(self.gnss.latest, "heading", now)
        boom: InclinometerReading | None = self._fresh(self.devices.latest, "boom", now)
        stick: InclinometerReading | None = self._fresh(self.devices.latest, "stick", now)
        ranges = []
        for name in self.lasers:
            r: LaserReading | None = self._fresh(self.devices.latest, name, now)
            ranges.append(r.range_m if r is not None and r.signal > 0 else float("nan"))
        if fix is None:
            pos, quality = [float("nan")] * 3, 0
        else:
            x, y = lonlat_to_plan(fix.lon_deg, fix.lat_deg, self.origin)
            pos, quality = [x, y, fix.altitude_m - self.origin_alt_m], fix.quality
        return HubReading(
            inclinometer_boom_deg=boom.pitch_deg if boom else float("nan"),
            inclinometer_stick_deg=stick.pitch_deg if stick else float("nan"),
            heading_deg=float(heading) if heading is not None else float("nan"),
            gnss_m=pos,
            gnss_fix=quality,
            laser_m=ranges,
        )

    def stats(self) -> dict:
        return {"gnss": vars(self.gnss.stats), "devices": vars(self.devices.stats)}


def open_hub(gnss_url: str, devices_url: str, origin_lonlat, **kw) -> SensorHub:
    """Start both readers and return their hub."""
    g = SerialLineReader(gnss_url, parse_gnss_line).start()
    d = SerialLineReader(devices_url, parse_devices_line).start()
    return SensorHub(g, d, origin_lonlat, **kw)
