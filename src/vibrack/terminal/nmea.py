"""Sensor lines: NMEA GGA from the GNSS receiver, and the inclinometer / laser line protocol.

NMEA 0183 GGA (``$GPGGA`` / ``$GNGGA`` ...): time, latitude, longitude, fix quality
(4 = RTK fixed, 5 = RTK float, 1 = autonomous...), satellites, HDOP, altitude.  Only RTK
fixed positions are trusted for rods; the rest are parsed and flagged (``trusted`` False).

Our serial line protocol for the other devices, NMEA-style (ASCII, ``*`` + two hex digits
of the XOR of the characters between ``$`` and ``*``, CR LF):

    $VBINC,<device>,<pitch_deg>,<roll_deg>*hh      inclinometer (boom, stick)
    $VBLSR,<device>,<range_m>,<signal 0-100>*hh    laser range finder (laser0, laser1)

A line that fails its checksum or its fields raises :class:`SensorLineError` (the reader
counts it and goes on).
"""

from __future__ import annotations

from dataclasses import dataclass

from vibrack.errors import VibrackError

RTK_FIXED, RTK_FLOAT = 4, 5


class SensorLineError(VibrackError):
    """A sensor line that cannot be used."""


def checksum(body: str) -> str:
    c = 0
    for ch in body:
        c ^= ord(ch)
    return f"{c:02X}"


def _split(line: str) -> list[str]:
    line = line.strip()
    if not line.startswith("$") or "*" not in line:
        raise SensorLineError("invalid_line", f"not an NMEA-style line: {line[:40]!r}")
    body, _, cs = line[1:].partition("*")
    if checksum(body) != cs[:2].upper():
        raise SensorLineError(
            "bad_checksum", f"checksum {cs[:2]!r} does not match {checksum(body)!r}: {line[:40]!r}"
        )
    return body.split(",")


def with_checksum(body: str) -> str:
    """A complete line for ``body`` (without $ and *)."""
    return f"${body}*{checksum(body)}"


@dataclass(frozen=True)
class GgaFix:
    utc: str
    lat_deg: float
    lon_deg: float
    quality: int
    satellites: int
    hdop: float
    altitude_m: float

    @property
    def trusted(self) -> bool:
        """Only an RTK-fixed position is good enough for R = 0.5 m."""
        return self.quality == RTK_FIXED


def parse_gga(line: str) -> GgaFix:
    f = _split(line)
    if not f[0].endswith("GGA") or len(f) < 10:
        raise SensorLineError("invalid_line", f"not a GGA sentence: {f[0]!r}")
    try:
        lat = int(f[2][:2]) + float(f[2][2:]) / 60.0
        lon = int(f[4][:3]) + float(f[4][3:]) / 60.0
        lat = -lat if f[3] == "S" else lat
        lon = -lon if f[5] == "W" else lon
        return GgaFix(
            f[1], lat, lon, int(f[6]), int(f[7] or 0), float(f[8] or "nan"), float(f[9] or "nan")
        )
    except (ValueError, IndexError):
        raise SensorLineError("invalid_line", f"GGA fields do not parse: {line[:60]!r}") from None


def parse_hdt(line: str) -> float:
    """True heading (degrees) of a dual-antenna receiver's HDT sentence (``$GNHDT,h,T``)."""
    f = _split(line)
    if not f[0].endswith("HDT") or len(f) < 3 or not f[1]:
        raise SensorLineError("invalid_line", f"not an HDT sentence with a heading: {line[:40]!r}")
    try:
        return float(f[1])
    except ValueError:
        raise SensorLineError(
            "invalid_line", f"HDT heading does not parse: {line[:40]!r}"
        ) from None


@dataclass(frozen=True)
class InclinometerReading:
    device: str
    pitch_deg: float
    roll_deg: float


@dataclass(frozen=True)
class LaserReading:
    device: str
    range_m: float
    signal: int


def parse_device_line(line: str) -> InclinometerReading | LaserReading:
    f = _split(line)
    try:
        if f[0] == "VBINC" and len(f) == 4:
            return InclinometerReading(f[1], float(f[2]), float(f[3]))
        if f[0] == "VBLSR" and len(f) == 4:
            sig = int(f[3])
            if not 0 <= sig <= 100:
                raise ValueError
            return LaserReading(f[1], float(f[2]), sig)
    except ValueError:
        raise SensorLineError("invalid_line", f"fields do not parse: {line[:60]!r}") from None
    raise SensorLineError("invalid_line", f"unknown sentence {f[0]!r} (expected VBINC or VBLSR)")
