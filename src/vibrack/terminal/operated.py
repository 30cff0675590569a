"""The vehicle terminal of a simulated machine under the dashboard's operator panel.

Runs the simulator in real time (one camera frame per 1/fps wall seconds), feeds the
same :class:`~vibrack.terminal.run.TerminalLoop` as every terminal (pipeline, rods,
insertions, outbox), and once a second, over the server's HTTP API with the vehicle's
token: fetches the operators' new commands (``goto`` a point and angle, ``cycle``) and
hands them to the simulated machine, and uploads its latest camera frame (JPEG) for
the panel.  A command the machine cannot do (out of reach) is logged and
skipped; commands given while it is busy queue; a link that fails is retried on the next second (messages wait in the outbox).
"""

from __future__ import annotations

import logging
import time

import cv2

from vibrack.pipeline.sources import Frame
from vibrack.sim.operated import CommandRejected, operate

log = logging.getLogger(__name__)
CAMERA_SIDE_PX = 480


class OperatedTerminal:
    """Args: episode (rendering), loop (TerminalLoop), sender (flush()), client
    (httpx.Client with the vehicle's token, on the server), machine name."""

    def __init__(self, episode, loop, sender, client, machine: str):
        self.episode = episode
        self.loop = loop
        self.sender = sender
        self.client = client
        self.machine = machine
        self.trajectory = operate(episode, 0.0)
        self.last_command = 0
        self.log: list[str] = []
        self.t_next_s = 0.0  # simulated time of the next frame (runs continue)
        self.frame_index = 0

    def poll_commands(self, t_s: float) -> None:
        import httpx

        try:
            r = self.client.get(
                f"/api/v1/machines/{self.machine}/commands", params={"after": self.last_command}
            )
            r.raise_for_status()
        except httpx.HTTPError as err:
            log.warning("commands not fetched (%s); retrying", err)
            return
        for cmd in r.json():
            self.last_command = max(self.last_command, int(cmd["id"]))
            body = cmd["body"]
            try:
                if body["action"] == "goto":
                    done = self.trajectory.goto(t_s, body["x_m"], body["y_m"], body["angle_deg"])
                else:
                    done = self.trajectory.cycle(t_s, body["dwell_s"])
                self.log.append(f"command {cmd['id']} {body['action']}: done at t = {done:.1f} s")
            except CommandRejected as err:
                self.log.append(f"command {cmd['id']} {body['action']} refused: {err}")
            log.info(self.log[-1])

    def upload_camera(self, image_bgr) -> None:
        import httpx

        small = cv2.resize(
            image_bgr, (CAMERA_SIDE_PX, CAMERA_SIDE_PX), interpolation=cv2.INTER_AREA
        )
        ok, jpeg = cv2.imencode(".jpg", small, [cv2.IMWRITE_JPEG_QUALITY, 80])
        if not ok:
            return
        try:
            self.client.put(f"/api/v1/machines/{self.machine}/camera", content=jpeg.tobytes())
        except httpx.HTTPError as err:
            log.warning("camera frame not sent (%s)", err)

    def run(self, seconds: float, realtime: bool = True) -> None:
        """Run ``seconds`` of simulated time (in wall time when ``realtime``)."""
        fps = self.episode.scenario.fps
        n = int(round(seconds * fps))
        wall0, sim0 = time.time(), self.t_next_s
        next_poll = sim0
        for fr in self.episode.frames(n, start_s=sim0):
            image = cv2.cvtColor(fr.image, cv2.COLOR_RGB2BGR)
            # simulated time; the loop stamps messages from its wall-clock origin
            frame = Frame(self.frame_index, fr.t_s, image, {"sim": fr})
            self.loop.step(frame, fr.sensors, fr.phase)
            self.frame_index += 1
            self.t_next_s = fr.t_s + 1.0 / fps
            if fr.t_s >= next_poll:
                next_poll = fr.t_s + 1.0
                self.upload_camera(image)
                self.sender.flush()
                self.poll_commands(self.t_next_s)
            if realtime:
                time.sleep(max(0.0, wall0 + (self.t_next_s - sim0) - time.time()))
