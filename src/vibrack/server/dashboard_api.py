"""The dashboard's API: operator login, live events, machines, alarms, commands, camera.

Reading (the dashboard's data, the reports, the live feed) needs a session of at least
the ``viewer`` role, unless the site serves it openly (``vibrack serve --public-read``,
a monitoring screen on a closed network); write actions (acknowledging an alarm,
commanding a simulated machine) need ``operator`` or ``admin``.  A session comes from ``POST /api/v1/login`` with a name and password made by ``vibrack
operators add`` sets an HttpOnly, SameSite=Strict cookie.  Sessions are kept in the store
(``vibrack.server.sessions``: a restart keeps them, every worker shares them), and
logins are throttled per name (5 wrong passwords lock it for 5 minutes: 429).  A
terminal fetches its commands and uploads its latest camera frame with its vehicle token.
"""

from __future__ import annotations

import time
from typing import Literal

from fastapi import APIRouter, Cookie, Depends, Header, HTTPException, Request, Response
from fastapi.responses import StreamingResponse
from pydantic import BaseModel, ConfigDict, Field

from vibrack.server.sessions import SESSION_S
from vibrack.server.site_records import role_at_least

SESSION_COOKIE = "vibrack_session"
MAX_JPEG_BYTES = 512 * 1024

router = APIRouter()


class Login(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: str = Field(min_length=1, max_length=64)
    password: str = Field(min_length=1, max_length=256)


class Command(BaseModel):
    """An operator's command to a simulated machine (the paper's UGUI panel)."""

    model_config = ConfigDict(extra="forbid")
    action: Literal["cycle", "goto"]
    x_m: float | None = Field(default=None, ge=-1e4, le=1e4)  # rack centre, machine frame
    y_m: float | None = Field(default=None, ge=-1e4, le=1e4)
    angle_deg: float = Field(default=0.0, gt=-90, le=90)
    dwell_s: float = Field(default=20.0, ge=1, le=600)


def _session_role(request: Request, session: str | None, needed: str) -> str:
    store = request.app.state.store
    name = store.session_operator(session)
    if name is None:
        raise HTTPException(401, "log in first (POST /api/v1/login)")
    if not role_at_least(store.operator_role(name), needed):
        raise HTTPException(403, f"{name!r} may not do this: it needs the {needed} role")
    return name


def operator(request: Request, session: str | None = Cookie(default=None, alias=SESSION_COOKIE)):
    """The logged-in operator's name (role operator or admin), else 401 / 403."""
    return _session_role(request, session, "operator")


def reader(request: Request, session: str | None = Cookie(default=None, alias=SESSION_COOKIE)):
    """Who may read: anyone with ``--public-read``, else a session of at least viewer."""
    if request.app.state.public_read:
        return None
    return _session_role(request, session, "viewer")


def bearer_vehicle(store, authorization: str | None) -> str:
    """The vehicle of an ``Authorization: Bearer <token>`` header, else 401 (counted)."""
    if not authorization or not authorization.lower().startswith("bearer "):
        store.count_rejection("unauthenticated")
        raise HTTPException(401, "send the vehicle's token as 'Authorization: Bearer <token>'")
    name = store.vehicle_for_token(authorization.split(" ", 1)[1].strip())
    if name is None:
        store.count_rejection("unauthenticated")
        raise HTTPException(401, "unknown or revoked vehicle token")
    return name


def vehicle_named(request: Request, machine: str, authorization: str | None = Header(None)) -> str:
    """The vehicle's own token, for its own machine's commands and camera (else 401 / 403)."""
    name = bearer_vehicle(request.app.state.store, authorization)
    if name != machine:
        raise HTTPException(403, f"token of {name!r} cannot act for {machine!r}")
    return name


@router.post("/api/v1/login")
def login(request: Request, response: Response, body: Login):
    store = request.app.state.store
    wait_s = store.login_locked_s(body.name)
    if wait_s > 0:
        raise HTTPException(
            429,
            f"too many wrong passwords for {body.name!r}: try again in {wait_s:.0f} s",
            headers={"Retry-After": str(int(wait_s) + 1)},
        )
    ok = store.check_operator(body.name, body.password)
    store.record_login(body.name, ok, request.client.host if request.client else "?")
    if not ok:
        raise HTTPException(401, "wrong operator name or password")
    token = store.open_session(body.name)
    response.set_cookie(
        SESSION_COOKIE, token, max_age=int(SESSION_S), httponly=True, samesite="strict", path="/"
    )
    return {"operator": body.name}


@router.post("/api/v1/logout")
def logout(
    request: Request, response: Response, session: str | None = Cookie(None, alias=SESSION_COOKIE)
):
    request.app.state.store.close_session(session)
    response.delete_cookie(SESSION_COOKIE, path="/")
    return {"operator": None}


@router.get("/api/v1/me")
def me(request: Request, session: str | None = Cookie(None, alias=SESSION_COOKIE)):
    """Who is logged in, their role, and whether reading needs a login."""
    store = request.app.state.store
    name = store.session_operator(session)
    role = None if name is None else store.operator_role(name)
    return {"operator": name, "role": role, "public_read": request.app.state.public_read}


@router.get("/api/v1/events", dependencies=[Depends(reader)])
async def events(request: Request, last_event_id: str | None = Header(default=None)):
    """Server-Sent Events: insertion, telemetry, alarm, alarm_ack, command."""
    feed = request.app.state.site.feed
    start = int(last_event_id) if (last_event_id or "").isdigit() else feed.last_id
    return StreamingResponse(
        feed.stream(start, request.is_disconnected),
        media_type="text/event-stream",
        headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"},
    )


@router.get("/api/v1/machines", dependencies=[Depends(reader)])
def machines(request: Request):
    """Each machine's latest telemetry (since this server started), the age of its last
    message and whether it is online (``presence.OFFLINE_AFTER_S``)."""
    now = time.time()
    presence = request.app.state.presence
    out = []
    for name, t in sorted(request.app.state.site.feed.machines.items()):
        out.append(
            {
                **t,
                "age_s": now - t["received_s"],
                "online": presence.online(name, now),
                "offline_after_s": presence.offline_after_s,
                "has_camera": name in request.app.state.camera,
            }
        )
    return out


@router.get("/api/v1/angles", dependencies=[Depends(reader)])
def angles(request: Request, minutes: float = 10.0):
    """{machine: [[t_s, rack_angle_deg], ...]}: the last ``minutes`` of each machine's
    per-second angles (the angle chart's history; live events add to it)."""
    if not 0 < minutes <= 24 * 60:
        raise HTTPException(422, "minutes: give 0 < minutes <= 1440")
    return request.app.state.store.rack_angles(time.time() - 60.0 * minutes)


@router.get("/api/v1/alarms", dependencies=[Depends(reader)])
def alarms(request: Request, block_id: str | None = None):
    return request.app.state.store.alarms(block_id)


@router.post("/api/v1/alarms/{alarm_id}/ack")
def ack_alarm(request: Request, alarm_id: int, who: str = Depends(operator)):
    if not request.app.state.store.ack_alarm(alarm_id, who):
        raise HTTPException(404, f"no unacknowledged alarm {alarm_id}")
    return {"id": alarm_id, "ack_by": who}


@router.post("/api/v1/machines/{machine}/commands")
def post_command(request: Request, machine: str, cmd: Command, who: str = Depends(operator)):
    t = request.app.state.site.feed.machines.get(machine)
    if t is None or not t.get("simulated"):
        raise HTTPException(409, f"{machine!r} is not a simulated machine reporting now")
    presence = request.app.state.presence
    if not presence.online(machine):
        raise HTTPException(
            409,
            f"{machine!r} is offline: no message for {presence.age_s(machine):.0f} s "
            "(a command would wait for a machine that may not be there)",
        )
    if cmd.action == "goto" and (cmd.x_m is None or cmd.y_m is None):
        raise HTTPException(422, "goto needs x_m and y_m (rack centre, machine frame, m)")
    cid = request.app.state.store.add_command(machine, cmd.model_dump(), who)
    return {"id": cid}


@router.get("/api/v1/machines/{machine}/commands")
def get_commands(request: Request, machine: str, after: int = 0, _: str = Depends(vehicle_named)):
    return request.app.state.store.commands(machine, after)


@router.put("/api/v1/machines/{machine}/camera")
async def put_camera(request: Request, machine: str, _: str = Depends(vehicle_named)):
    """The machine's latest camera frame (one JPEG body), shown on the operator panel."""
    jpeg = await request.body()
    if len(jpeg) > MAX_JPEG_BYTES or not jpeg.startswith(b"\xff\xd8"):
        raise HTTPException(422, f"send one JPEG of at most {MAX_JPEG_BYTES} bytes")
    request.app.state.camera[machine] = (jpeg, time.time())
    return {"bytes": len(jpeg)}


@router.get("/api/v1/machines/{machine}/camera.jpg", dependencies=[Depends(reader)])
def get_camera(request: Request, machine: str):
    frame = request.app.state.camera.get(machine)
    if frame is None:
        raise HTTPException(404, f"no camera frame from {machine!r} yet")
    return Response(frame[0], media_type="image/jpeg", headers={"Cache-Control": "no-store"})
