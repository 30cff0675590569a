"""Commands of the monitoring system: vehicles, blocks, serve, terminal."""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Annotated

import typer

from vibrack.cli.core import (
    CAMERA_HELP,
    DEFAULT_LOOKS,
    DEFAULT_REFINER,
    LOOKS_HELP,
    REFINER_HELP,
    app,
    camera_option,
    fail,
    looks_path,
    placement_option,
    refiner_path,
    shipped,
    user_errors,
)

vehicles_app = typer.Typer(help="Vehicle tokens for the monitoring server.", no_args_is_help=True)
app.add_typer(vehicles_app, name="vehicles")

TLS_CA_OPTION = typer.Option(help="the CA certificate of the broker's TLS listener (PEM)")
MQTT_USER_OPTION = typer.Option(help="this client's broker account")
MQTT_PASSWORD_OPTION = typer.Option(help="a file whose first line is the account's password")
SITE_TZ_OPTION = typer.Option(
    help="the site's time zone, e.g. Asia/Shanghai: reports' days and the dashboard's clock"
)
DB_OPTION = typer.Option(
    help="SQLAlchemy URL of the server's store (default: SQLite file vibrack.db)"
)


@vehicles_app.command("add")
def vehicles_add(
    name: Annotated[str, typer.Argument(help="vehicle name (letters, digits, _ . -)")],
    db: Annotated[str, DB_OPTION] = "sqlite:///vibrack.db",
) -> None:
    """Register a vehicle and print its token once (only a hash is stored)."""
    import re

    if not re.fullmatch(r"[A-Za-z0-9_.\-]{1,64}", name):
        fail(f"{name!r}: a vehicle name is 1-64 letters, digits, '_', '.' or '-'")
    with user_errors("the server needs its extra: pip install -e '.[server]'"):
        from vibrack.server.store import Store

        token = Store(db).add_vehicle(name)  # an existing name: one error line
    typer.echo(token)


@vehicles_app.command("revoke")
def vehicles_revoke(
    name: Annotated[str, typer.Argument(help="vehicle name")],
    db: Annotated[str, DB_OPTION] = "sqlite:///vibrack.db",
) -> None:
    """Revoke a vehicle's token: its messages are refused (401) from now on."""
    with user_errors("the server needs its extra: pip install -e '.[server]'"):
        from vibrack.server.store import Store

        if not Store(db).revoke(name):
            fail(f"no vehicle {name!r}")
    typer.echo(f"revoked {name}")


@app.command()
def serve(
    db: Annotated[str, DB_OPTION] = "sqlite:///vibrack.db",
    host: Annotated[str, typer.Option(help="address to listen on")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="port")] = 8000,
    mqtt: Annotated[
        str | None, typer.Option(help="broker HOST:PORT to ingest from (e.g. 127.0.0.1:1883)")
    ] = None,
    mqtt_group: Annotated[
        str | None, typer.Option(help="shared-subscription group, for several ingest workers")
    ] = None,
    mqtt_client_id: Annotated[
        str | None, typer.Option(help="this worker's MQTT client id (default: unique per process)")
    ] = None,
    max_age_days: Annotated[
        float, typer.Option(help="refuse messages older than this, by the server's clock")
    ] = 7.0,
    max_ahead_s: Annotated[
        float, typer.Option(help="refuse messages stamped more than this after the server's clock")
    ] = 300.0,
    outside_margin_m: Annotated[
        float, typer.Option(help="refuse insertions with a rod farther outside the block")
    ] = 2.0,
    outside_block: Annotated[
        str,
        typer.Option(
            help="an insertion outside its block: 'reject' it, or 'flag': store it flagged, "
            "out of coverage and maps (an alarm either way)"
        ),
    ] = "reject",
    offline_after_s: Annotated[
        float, typer.Option(help="a machine silent this long is offline (an alarm, no commands)")
    ] = 30.0,
    mqtt_tls_ca: Annotated[Path | None, TLS_CA_OPTION] = None,
    mqtt_user: Annotated[str | None, MQTT_USER_OPTION] = None,
    mqtt_password_file: Annotated[Path | None, MQTT_PASSWORD_OPTION] = None,
    mqtt_broker_acl: Annotated[
        bool,
        typer.Option(
            "--mqtt-broker-acl",
            help="the broker authenticates each vehicle and its ACL (vibrack broker-acl) "
            "limits it to its own topics: no tokens in MQTT payloads",
        ),
    ] = False,
    ssl_certfile: Annotated[
        Path | None, typer.Option(help="serve HTTPS with this certificate (PEM)")
    ] = None,
    ssl_keyfile: Annotated[Path | None, typer.Option(help="... and this key (PEM)")] = None,
    site_tz: Annotated[str | None, SITE_TZ_OPTION] = None,
    public_read: Annotated[
        bool,
        typer.Option(
            "--public-read",
            help="anyone on the network may read the dashboard (else a viewer's login)",
        ),
    ] = False,
) -> None:
    """The monitoring server: HTTP ingest + API (and MQTT ingest with --mqtt)."""
    with user_errors("the server needs its extra: pip install -e '.[server]'"):
        import uvicorn

        from vibrack.server.app import create_app
        from vibrack.server.ingest_rules import IngestPolicy
        from vibrack.server.store import Store

        try:
            policy = IngestPolicy(
                max_age_days * 86400.0, max_ahead_s, outside_margin_m, outside_block=outside_block
            )
        except ValueError as err:
            fail(f"--max-age-days / --max-ahead-s / --outside-margin-m / --outside-block: {err}")
        if not offline_after_s > 0:
            fail(f"--offline-after-s {offline_after_s}: give seconds > 0")
        from vibrack.server.broker import BrokerAccess

        access = BrokerAccess.from_options(
            mqtt_tls_ca, mqtt_user, mqtt_password_file, mqtt_broker_acl
        )
        from vibrack.server.report import site_zone

        try:
            site_zone(site_tz)
        except ValueError as err:
            fail(f"--site-tz: {err}")
        if (ssl_certfile is None) != (ssl_keyfile is None):
            fail("HTTPS needs both --ssl-certfile and --ssl-keyfile")
        for f in (ssl_certfile, ssl_keyfile):
            if f is not None and not f.is_file():
                fail(f"{f}: no such file")

        broker = None
        if mqtt:
            h, _, p = mqtt.rpartition(":")
            if not h or not p.isdigit():
                fail(f"--mqtt {mqtt!r}: give HOST:PORT")
            broker = (h, int(p))
        uvicorn.run(
            create_app(
                Store(db),
                broker,
                mqtt_group,
                policy,
                mqtt_client_id,
                offline_after_s,
                access,
                site_tz,
            ),  # fmt: skip
            host=host,
            port=port,
            log_level="info",
            ssl_certfile=None if ssl_certfile is None else str(ssl_certfile),
            ssl_keyfile=None if ssl_keyfile is None else str(ssl_keyfile),
        )


@app.command()
def terminal(
    machine: Annotated[
        str, typer.Option(help="this machine's name (as registered with vibrack vehicles add)")
    ],
    token: Annotated[
        str | None, typer.Option(help="the machine's token", envvar="VIBRACK_TOKEN")
    ] = None,
    block: Annotated[str | None, typer.Option(help="the pour block being worked")] = None,
    server: Annotated[
        str | None, typer.Option(help="HTTP server URL, e.g. http://127.0.0.1:8000")
    ] = None,
    mqtt: Annotated[
        str | None, typer.Option(help="MQTT broker HOST:PORT (preferred over --server)")
    ] = None,
    weights: Annotated[Path | None, typer.Option(help="ONNX pose model for the camera")] = None,
    refiner: Annotated[str, typer.Option(help=REFINER_HELP)] = DEFAULT_REFINER,
    looks_detector: Annotated[str, typer.Option(help=LOOKS_HELP)] = DEFAULT_LOOKS,
    oracle: Annotated[
        bool, typer.Option("--oracle", help="simulator only: exact keypoints instead of a model")
    ] = False,
    seconds: Annotated[
        float, typer.Option(help="seconds to run (simulated, or wall on a real machine)")
    ] = 120.0,
    seed: Annotated[int, typer.Option(help="simulator seed")] = 0,
    outbox: Annotated[
        Path | None,
        typer.Option(
            help="the durable outbox file (default: outbox-MACHINE.db in the user's data folder)"
        ),
    ] = None,
    status: Annotated[
        bool,
        typer.Option("--status", help="print the outbox's counts and dead letters, then exit"),
    ] = False,
    camera: Annotated[
        str | None,
        typer.Option(help="a real machine: its camera (RTSP URL, device index, video file)"),
    ] = None,
    gnss_port: Annotated[
        str | None, typer.Option(help="real machine: GNSS serial port (GGA + HDT), pyserial URL")
    ] = None,
    device_port: Annotated[
        str | None, typer.Option(help="real machine: inclinometer / laser serial port")
    ] = None,
    origin: Annotated[
        str | None, typer.Option(help="real machine: WGS-84 'lon,lat' of the plan's (0, 0)")
    ] = None,
    operated: Annotated[
        bool,
        typer.Option(
            "--operated",
            help="run in real time under the dashboard's operator panel (needs --server)",
        ),
    ] = False,
    camera_left_of_arm_m: Annotated[
        float | None,
        typer.Option(
            help="real machine: the camera's measured distance left of the boom/stick "
            "plane, metres (negative: right); the simulator's is known"
        ),
    ] = None,
    mqtt_tls_ca: Annotated[Path | None, TLS_CA_OPTION] = None,
    mqtt_user: Annotated[
        str | None,
        typer.Option(help="the machine's broker account (then no token travels over MQTT)"),
    ] = None,
    mqtt_password_file: Annotated[Path | None, MQTT_PASSWORD_OPTION] = None,
    calibration: Annotated[Path | None, typer.Option(help=CAMERA_HELP)] = None,
) -> None:
    """The vehicle terminal: camera + sensors -> insertions -> server (simulated machine by
    default; a real one with --camera and the serial ports)."""
    if status:
        outbox_status(machine, outbox)
        return
    if block is None:
        fail("give --block")
    if token is None and not (mqtt and mqtt_user):
        fail("give --token (or VIBRACK_TOKEN), or --mqtt with the machine's --mqtt-user")
    if (server is None) == (mqtt is None):
        fail("give one transport: --mqtt HOST:PORT or --server URL")
    if operated and server is None:
        fail("--operated fetches the panel's commands over HTTP: give --server URL")
    weights = shipped(weights) if weights is not None else None
    if not oracle and (weights is None or not weights.is_file()):
        fail("give --weights MODEL.onnx for the camera (or --oracle on the simulator)")
    real = camera is not None
    measured = placement_option(camera_left_of_arm_m)
    lens = camera_option(calibration)
    if real and (gnss_port is None or device_port is None or origin is None or oracle):
        fail("a real machine needs --camera, --gnss-port, --device-port, --origin and --weights")
    if real:
        try:
            lon, lat = (float(v) for v in origin.split(","))
        except ValueError:
            fail(f"--origin {origin!r}: give 'lon,lat' in degrees")
    with user_errors(
        "the terminal needs the sim, detect and server extras: pip install -e '.[test]'"
    ):
        import time

        from vibrack.pipeline import AnglePipeline, oracle_keypoints
        from vibrack.pipeline.sources import SimulatorSource
        from vibrack.sim.model import installed_camera_placement
        from vibrack.sim.scenario import Scenario
        from vibrack.terminal.outbox import Outbox
        from vibrack.terminal.rods import MachineGeometry
        from vibrack.terminal.run import TerminalConfig, TerminalLoop

        sc = Scenario(seed=seed, frames=int(seconds * 2.0))
        layer_m = sc.block.layer_m
        # the simulated machine's camera placement is known; a real one's only if taped
        placement = measured or (None if real else installed_camera_placement(sc))
        if oracle:
            keypoints = oracle_keypoints
        else:
            from vibrack.pipeline.detector_choice import site_keypoints

            looks = looks_path(looks_detector)
            keypoints = site_keypoints(weights, refiner_path(refiner), looks)
        box = Outbox(outbox, machine)
        if mqtt:
            from vibrack.server.broker import BrokerAccess
            from vibrack.terminal.transport import MqttSender

            h, _, p = mqtt.rpartition(":")
            access = BrokerAccess.from_options(mqtt_tls_ca, mqtt_user, mqtt_password_file)
            sender = MqttSender(box, token, h, int(p), access=access)
            sender.start()
        else:
            from vibrack.terminal.transport import HttpSender

            sender = HttpSender(box, token, server)
        loop = TerminalLoop(
            TerminalConfig(machine, block, MachineGeometry(), layer_m + 0.05, simulated=not real),
            AnglePipeline(keypoints, sequence=machine, placement=placement, calibration=lens),
            box,
        )
        if operated:
            from vibrack.sim.episode import Episode
            from vibrack.terminal.operated import OperatedTerminal

            typer.echo(f"{machine}: operated from the dashboard at {server} (Ctrl-C stops)")
            with contextlib.suppress(KeyboardInterrupt):
                OperatedTerminal(Episode(sc, 0), loop, sender, sender.client, machine).run(seconds)
        last_flush = 0.0
        if real:
            from vibrack.pipeline.sources import open_source
            from vibrack.terminal.serial_readers import open_hub

            hub = open_hub(gnss_port, device_port, (lon, lat))
            t_end = time.time() + seconds
            with contextlib.suppress(KeyboardInterrupt):
                for frame in open_source(camera):
                    loop.step(frame, hub.reading())
                    if time.time() - last_flush >= 1.0:
                        sender.flush()
                        last_flush = time.time()
                    if time.time() > t_end:
                        break
            typer.echo(f"{machine}: sensor lines {hub.stats()}")
        for frame in [] if operated or real else SimulatorSource(sc):
            loop.step(frame, frame.meta["sim"].sensors, frame.meta["sim"].phase)
            if frame.t_s - last_flush >= 1.0:
                sender.flush()
                last_flush = frame.t_s
        deadline = time.time() + 10
        while box.counts()["pending"] and time.time() < deadline:
            sender.flush()
            time.sleep(0.2)
        if mqtt:
            sender.stop()
    c = box.counts()
    typer.echo(
        f"{machine}: {loop.stats['insertions']} insertions, {loop.stats['telemetry']} telemetry; "
        f"{c['acked']} acknowledged, {c['pending']} still in the outbox, {c['dead']} refused "
        f"by the server ({box.path}; vibrack terminal --machine {machine} --status lists them)"
    )


def outbox_status(machine: str, path: Path | None) -> None:
    """``vibrack terminal --status``: the outbox's counts and every dead letter."""
    from vibrack.terminal.outbox import Outbox, default_outbox_path

    path = path or default_outbox_path(machine)
    if not path.is_file():
        fail(f"{path}: no outbox for {machine!r} (give --outbox FILE)")
    box = Outbox(path, machine)
    c = box.counts()
    typer.echo(
        f"{machine}: outbox {path} ({box.outbox_id}): {c['total']} messages, {c['acked']} "
        f"acknowledged, {c['pending']} to send, {c['dead']} refused by the server"
    )
    for d in box.dead_letters():
        typer.echo(f"  refused {d.message_id} ({d.kind}): {d.reason}")
    box.close()


blocks_app = typer.Typer(help="Pour blocks on the monitoring server.", no_args_is_help=True)
app.add_typer(blocks_app, name="blocks")


@blocks_app.command("add")
def blocks_add(
    block_id: Annotated[str, typer.Argument(help="block id, e.g. B7-L12")],
    outline: Annotated[str, typer.Option(help="corners in plan metres: 'x,y;x,y;x,y;...'")],
    name: Annotated[str, typer.Option(help="a readable name")] = "",
    layer: Annotated[int, typer.Option(help="layer number")] = 1,
    cell_m: Annotated[float, typer.Option(help="coverage raster cell, metres")] = 0.05,
    origin: Annotated[
        str | None, typer.Option(help="WGS-84 'lon,lat' of plan (0, 0), for GeoJSON")
    ] = None,
    db: Annotated[str, DB_OPTION] = "sqlite:///vibrack.db",
) -> None:
    """Add a pour block (its outline in the site's plan grid)."""
    try:
        corners = [tuple(float(v) for v in p.split(",")) for p in outline.split(";") if p.strip()]
        if len(corners) < 3 or any(len(c) != 2 for c in corners):
            raise ValueError
        lonlat = tuple(float(v) for v in origin.split(",")) if origin else None
        if lonlat is not None and len(lonlat) != 2:
            raise ValueError
    except ValueError:
        fail("--outline needs at least 3 'x,y' corners separated by ';' (and --origin 'lon,lat')")
    with user_errors("the server needs its extra: pip install -e '.[server]'"):
        from vibrack.server.store import Store

        Store(db).add_block(
            block_id, name or block_id, corners, layer=layer, cell_m=cell_m, origin_lonlat=lonlat
        )
    typer.echo(f"added block {block_id} ({len(corners)} corners)")
