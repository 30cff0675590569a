"""The monitoring server's HTTP API (FastAPI; documented at /docs by its OpenAPI).

Ingest needs a vehicle's bearer token (``vibrack vehicles add NAME`` makes one);
without a valid one it is 401.  A body that fails validation is 422 with the field
named (types strict: no coercion), a body over ``MAX_BODY_BYTES`` is 413, a message
the ingest rules refuse (its times, its block, a rod outside it:
:mod:`vibrack.server.ingest_rules`) is 422 with the reason; each rejection is counted by
reason and nothing of it is stored.  A resent message (same ``message_id``, same
content) is acknowledged again and stored once; the same id with other content is 409.
Coverage is computed from the stored insertions of a block
(:mod:`vibrack.server.coverage`) and kept incrementally per block.
"""

from __future__ import annotations

import asyncio
import logging
import time
from contextlib import asynccontextmanager
from pathlib import Path

from fastapi import Depends, FastAPI, Header, HTTPException, Request
from fastapi.responses import FileResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles
from pydantic import ValidationError

from vibrack import __version__
from vibrack.server.block_state import SiteState, row_status
from vibrack.server.coverage import display_raster
from vibrack.server.dashboard_api import bearer_vehicle, reader
from vibrack.server.dashboard_api import router as dashboard_router
from vibrack.server.geojson import coverage_geojson
from vibrack.server.ingest_rules import IngestPolicy, Refused, check_message, outside_alarm
from vibrack.server.messages import InsertionMessage, Telemetry
from vibrack.server.presence import OFFLINE_AFTER_S, Presence
from vibrack.server.store import Store

MAX_BODY_BYTES = 64 * 1024
#: how often the server looks for machines gone silent (s)
PRESENCE_CHECK_S = 2.0
log = logging.getLogger(__name__)


def _attachment(block_id: str, what: str) -> dict:
    return {"Content-Disposition": f'attachment; filename="{block_id}-{what}.csv"'}


async def _watch_presence(presence: Presence) -> None:
    """Raise ``offline`` alarms while the app runs (the store's calls in a thread)."""
    while True:
        await asyncio.sleep(PRESENCE_CHECK_S)
        try:
            await asyncio.to_thread(presence.check)
        except Exception:  # noqa: BLE001 - a database hiccup must not end the watch
            log.exception("checking the machines' presence failed; trying again")


STATIC = Path(__file__).parent / "static"


def plotly_bundle() -> Path:
    """plotly.min.js of the installed plotly package (the server extra installs it)."""
    import plotly

    path = Path(plotly.__file__).parent / "package_data" / "plotly.min.js"
    if not path.is_file():
        raise HTTPException(500, "plotly.min.js is missing: pip install -e '.[server]'")
    return path


def create_app(
    store: Store,
    mqtt_broker: tuple[str, int] | None = None,
    mqtt_group: str | None = None,
    policy: IngestPolicy | None = None,
    mqtt_client_id: str | None = None,
    offline_after_s: float = OFFLINE_AFTER_S,
    mqtt_access=None,
    site_tz: str | None = None,
    public_read: bool = False,
) -> FastAPI:
    """The app over ``store``; with ``mqtt_broker`` (host, port) an MQTT ingest subscriber
    runs for the app's lifetime (``mqtt_group``: a shared-subscription group);
    ``policy``: the ingest rules' limits (defaults: ``IngestPolicy()``); a machine silent
    for ``offline_after_s`` is offline (``vibrack.server.presence``); ``mqtt_access``: TLS,
    the server's broker account, and whether the broker vouches for vehicles
    (``vibrack.server.broker.BrokerAccess``); ``site_tz``: the site's time zone (IANA name)
    of reports' days and the dashboard's clock (None: UTC); ``public_read``: anyone on the
    network may read the dashboard's data (else a viewer's login)."""
    policy = policy or IngestPolicy()

    @asynccontextmanager
    async def lifespan(app_: FastAPI):
        ingest = None
        if mqtt_broker is not None:
            from vibrack.server.mqtt_ingest import MqttIngest

            ingest = MqttIngest(
                store, *mqtt_broker, shared_group=mqtt_group, client_id=mqtt_client_id,
                policy=policy, access=mqtt_access,
            )  # fmt: skip
            ingest.start()
        app_.state.mqtt = ingest
        watch = asyncio.create_task(_watch_presence(app_.state.presence))
        yield
        watch.cancel()
        if ingest is not None:
            ingest.stop()

    app = FastAPI(title="vibrack monitoring server", version=__version__, lifespan=lifespan)
    from vibrack.server.report import site_zone

    site_zone(site_tz)  # an unknown zone fails here, at start, not in a report
    app.state.site_tz = site_tz or "UTC"
    app.state.public_read = public_read
    app.state.store = store
    app.state.site = SiteState(store)
    app.state.presence = Presence(store, app.state.site.feed, offline_after_s)
    app.state.camera = {}  # machine -> (latest JPEG, received s)
    app.include_router(dashboard_router)

    @app.get("/static/vendor/plotly.min.js", include_in_schema=False)
    def plotly_js():
        # served from the installed plotly package: the dashboard needs no CDN
        return FileResponse(plotly_bundle(), media_type="text/javascript")

    app.mount("/static", StaticFiles(directory=STATIC), name="static")

    def vehicle(authorization: str | None = Header(default=None)) -> str:
        return bearer_vehicle(store, authorization)

    async def parse(request: Request, model):
        body = await request.body()
        if len(body) > MAX_BODY_BYTES:
            store.count_rejection("too_large")
            raise HTTPException(413, f"body of {len(body)} bytes; the limit is {MAX_BODY_BYTES}")
        try:
            return model.model_validate_json(body)  # JSON mode, strict: no coercion
        except ValidationError as err:
            first = err.errors()[0]
            if first["type"] == "json_invalid":
                store.count_rejection("invalid_json")
                raise HTTPException(422, "the body is not JSON") from None
            store.count_rejection("invalid_body")
            where = ".".join(str(p) for p in first["loc"]) or "body"
            raise HTTPException(422, f"{where}: {first['msg']}") from None

    def store_one(msg) -> dict:
        block = store.block(msg.block_id) if isinstance(msg, InsertionMessage) else None
        try:
            flag = check_message(msg, block, time.time(), policy)
        except Refused as err:
            store.count_rejection(err.reason)
            if err.reason == "outside_block":
                outside_alarm(store, msg.model_dump(), f"{err.reason}: {err}", stored=False)
            raise HTTPException(422, f"{err.reason}: {err}") from None
        result = store.store_batch([msg], {msg.message_id: flag} if flag else None)
        if msg.message_id in result.conflicts:
            raise HTTPException(
                409, f"conflict: {msg.message_id} was stored before with other content"
            )
        return {"ack": msg.message_id, "duplicate": msg.message_id in result.duplicates}

    def same_vehicle(name: str, msg) -> None:
        if msg.machine != name:
            store.count_rejection("wrong_vehicle")
            raise HTTPException(403, f"token of {name!r} cannot send for {msg.machine!r}")

    @app.get("/api/health")
    def health():
        c = store.counts()
        ingest = getattr(app.state, "mqtt", None)  # set by the lifespan
        return {
            "status": "ok",
            # None: no broker configured; else whether the ingest is subscribed
            "mqtt": None
            if ingest is None
            else ("subscribed" if ingest.subscribed else "connecting"),
            "mqtt_stored": None if ingest is None else ingest.stored,
            "mqtt_client_id": None if ingest is None else ingest.client_id,
            "version": __version__,
            "site_tz": app.state.site_tz,
            "insertions": c.insertions,
            "telemetry": c.telemetry,
            "rejected": c.rejected,
        }

    @app.post("/api/v1/telemetry")
    async def post_telemetry(request: Request, name: str = Depends(vehicle)):
        msg = await parse(request, Telemetry)
        same_vehicle(name, msg)
        return store_one(msg)

    @app.post("/api/v1/insertions")
    async def post_insertion(request: Request, name: str = Depends(vehicle)):
        msg = await parse(request, InsertionMessage)
        same_vehicle(name, msg)
        return store_one(msg)

    @app.get("/api/v1/blocks", dependencies=[Depends(reader)])
    def get_blocks():
        return store.blocks()

    @app.get("/api/v1/blocks/{block_id}/coverage", dependencies=[Depends(reader)])
    def get_coverage(block_id: str, raster: bool = False, max_side: int | None = None):
        """KPIs; with ``raster`` the cell statuses (-1 outside, 0 missed, 1 under, 2 ok,
        3 over), thinned to ``max_side`` cells a side when given (the dashboard's map)."""
        g = app.state.site.grid(block_id)
        out = {
            "block_id": block_id,
            "kpis": g.kpis(),
            "cell_m": g.cell_m,
            "origin_m": [float(g.x0), float(g.y0)],
            "shape": list(g.shape),
            "outline_xy_m": g.outline_xy_m.tolist(),
        }
        if raster:
            s, cell = display_raster(g, max_side) if max_side else (g.status_raster(), g.cell_m)
            out.update(status=s.tolist(), raster_cell_m=cell)
        return JSONResponse(out)

    @app.get("/api/v1/blocks/{block_id}/insertions", dependencies=[Depends(reader)])
    def get_insertions(block_id: str):
        """The block's insertions in time order, each with its marker status (``flagged``:
        stored outside the block, on no map; ``flag`` says why)."""
        g = app.state.site.grid(block_id)
        rows = store.insertions(block_id)
        for r in rows:
            r["status"] = row_status(r, g.rules)
        return rows

    @app.get("/api/v1/blocks/{block_id}/insertions.csv", dependencies=[Depends(reader)])
    def get_insertions_csv(block_id: str):
        """The block's insertions as CSV (``vibrack.server.export``)."""
        from vibrack.server.export import insertions_csv

        if not store.has_block(block_id):
            raise HTTPException(404, f"no block {block_id!r}")
        body = insertions_csv(store, app.state.site.grid(block_id), block_id)
        return Response(
            body, media_type="text/csv; charset=utf-8", headers=_attachment(block_id, "insertions")
        )

    @app.get("/api/v1/blocks/{block_id}/kpis.csv", dependencies=[Depends(reader)])
    def get_kpis_csv(block_id: str):
        from vibrack.server.export import kpis_csv

        if not store.has_block(block_id):
            raise HTTPException(404, f"no block {block_id!r}")
        body = kpis_csv(app.state.site.grid(block_id), block_id)
        return Response(
            body, media_type="text/csv; charset=utf-8", headers=_attachment(block_id, "kpis")
        )

    @app.get("/api/v1/blocks/{block_id}/report", dependencies=[Depends(reader)])
    def get_report(block_id: str, day: str | None = None, format: str = "html"):
        """The day's report (UTC day YYYY-MM-DD; all to date without it): plan map, KPIs,
        alarm log, data quality, sign-off; ``format`` html, pdf or png (the map)."""
        from vibrack.server.report import build_report, plan_map_png, report_html, report_pdf

        if format not in ("html", "pdf", "png"):
            raise HTTPException(422, f"format {format!r}: use html, pdf or png")
        try:
            rep = build_report(store, block_id, day, app.state.site_tz)
        except KeyError as err:
            raise HTTPException(404, str(err.args[0])) from None
        except ValueError as err:
            raise HTTPException(422, str(err)) from None
        if format == "html":
            return Response(report_html(rep), media_type="text/html")
        if format == "pdf":
            return Response(report_pdf(rep), media_type="application/pdf")
        return Response(plan_map_png(rep), media_type="image/png")

    @app.get("/", include_in_schema=False)
    def dashboard():
        return FileResponse(STATIC / "dashboard.html")

    @app.get("/api/v1/blocks/{block_id}/coverage.geojson", dependencies=[Depends(reader)])
    def get_coverage_geojson(block_id: str):
        g = app.state.site.grid(block_id)
        block = next(b for b in store.blocks() if b["id"] == block_id)
        origin = tuple(block["origin_lonlat"]) if block.get("origin_lonlat") else None
        return JSONResponse(
            coverage_geojson(g, block_id, origin), media_type="application/geo+json"
        )

    return app
