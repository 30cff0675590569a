import pytest

from vibrack.terminal.nmea import (
    InclinometerReading,
    LaserReading,
    SensorLineError,
    parse_device_line,
    parse_gga,
    with_checksum,
)


def test_gga_rtk_fixed_and_float():
    line = "$GNGGA,023634.00,2654.1234567,N,10230.7654321,E,4,24,0.6,612.345,M,-30.1,M,1.0,0000*7F"
    body = line[1:].split("*")[0]
    fix = parse_gga(with_checksum(body))
    assert fix.quality == 4 and fix.trusted and fix.satellites == 24
    assert fix.lat_deg == pytest.approx(26 + 54.1234567 / 60) and fix.lon_deg == pytest.approx(
        102 + 30.7654321 / 60
    )
    floating = parse_gga(with_checksum(body.replace(",E,4,", ",E,5,")))
    assert floating.quality == 5 and not floating.trusted


@pytest.mark.parametrize(
    "line, reason",
    [
        ("GNGGA,1,2", "invalid_line"),
        ("$GNGGA,023634.00,2654.12,N,10230.76,E,4,24,0.6,612.3,M*00", "bad_checksum"),
        (with_checksum("GNRMC,023634.00,A"), "invalid_line"),
        (with_checksum("GNGGA,023634.00,xx,N,10230.76,E,4,24,0.6,612.3,M"), "invalid_line"),
    ],
)
def test_bad_gga_lines_are_named(line, reason):
    with pytest.raises(SensorLineError) as err:
        parse_gga(line)
    assert err.value.reason == reason


def test_device_lines():
    assert parse_device_line(with_checksum("VBINC,boom,31.25,-0.40")) == InclinometerReading(
        "boom", 31.25, -0.40
    )
    assert parse_device_line(with_checksum("VBLSR,laser0,0.352,87")) == LaserReading(
        "laser0", 0.352, 87
    )
    with pytest.raises(SensorLineError, match="unknown sentence"):
        parse_device_line(with_checksum("VBXYZ,a,1,2"))
    with pytest.raises(SensorLineError):
        parse_device_line(with_checksum("VBLSR,laser0,0.35,140"))
