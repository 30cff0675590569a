"""The operator panel end to end: an operator's goto + cycle commands reach the
simulated machine through the server, it carries them out, and the insertion, its
telemetry and a camera frame come back."""

import os

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("fastapi")
os.environ.setdefault("MUJOCO_GL", "egl")


def test_commands_drive_the_simulated_machine_to_an_insertion(tmp_path):
    from fastapi.testclient import TestClient

    from vibrack.pipeline import AnglePipeline, oracle_keypoints
    from vibrack.server.app import create_app
    from vibrack.server.store import Store
    from vibrack.sim.episode import Episode
    from vibrack.sim.scenario import Scenario
    from vibrack.terminal.operated import OperatedTerminal
    from vibrack.terminal.outbox import Outbox
    from vibrack.terminal.rods import MachineGeometry
    from vibrack.terminal.run import TerminalConfig, TerminalLoop
    from vibrack.terminal.transport import HttpSender

    store = Store(f"sqlite:///{tmp_path / 'site.db'}")
    store.add_block("B1", "block 1", [[-5, -15], [20, -15], [20, 15], [-5, 15]], cell_m=0.1)
    token = store.add_vehicle("sim-1")
    store.add_operator("ana", "correct horse")
    app = create_app(store)
    terminal_http = TestClient(app, headers={"Authorization": f"Bearer {token}"})
    operator_http = TestClient(app)
    assert (
        operator_http.post(
            "/api/v1/login", json={"name": "ana", "password": "correct horse"}
        ).status_code
        == 200
    )

    sc = Scenario(seed=11)
    box = Outbox(tmp_path / "outbox.db", "sim-1")
    loop = TerminalLoop(
        TerminalConfig("sim-1", "B1", MachineGeometry(), sc.block.layer_m + 0.05, simulated=True),
        AnglePipeline(oracle_keypoints, sequence="sim-1"),
        box,
    )
    sender = HttpSender(box, token, "http://testserver", client=terminal_http)
    term = OperatedTerminal(Episode(sc, 0), loop, sender, terminal_http, "sim-1")
    term.run(4.0, realtime=False)  # telemetry says: a simulated machine
    assert operator_http.get("/api/v1/machines").json()[0]["simulated"] is True
    target = (9.0, -1.5, 30.0)
    for cmd in (
        {"action": "goto", "x_m": target[0], "y_m": target[1], "angle_deg": target[2]},
        {"action": "cycle", "dwell_s": 16.0},
        {"action": "goto", "x_m": 60.0, "y_m": 0.0, "angle_deg": 0.0},  # out of reach
    ):
        assert operator_http.post("/api/v1/machines/sim-1/commands", json=cmd).status_code == 200
    term.run(45.0, realtime=False)
    sender.flush()
    assert any("refused" in line and "reach" in line for line in term.log), term.log
    rows = store.insertions("B1")
    assert len(rows) == 1, rows
    ins = rows[0]
    assert ins["dwell_s"] == pytest.approx(16.0, abs=1.5)
    assert ins["rack_angle_deg"] == pytest.approx(target[2], abs=1.0)
    centre = np.mean(ins["rods_xy_m"], axis=0)
    assert np.linalg.norm(centre - target[:2]) < 0.3, centre  # world frame = machine frame here
    cam = operator_http.get("/api/v1/machines/sim-1/camera.jpg")
    assert cam.status_code == 200 and cam.content[:2] == b"\xff\xd8"
    phases = {t["body"]["phase"] for t in store.telemetry("sim-1")}
    assert {"move", "insert", "vibrate", "pull_out", "idle"} <= phases
    store.close()
