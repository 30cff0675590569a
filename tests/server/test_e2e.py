"""End to end: server (SQLite and PostgreSQL) + the site broker + two simulated terminals working one
block.  The coverage KPIs the server shows match those computed directly from the
simulator's ground truth (exact rods, exact depths) within what the sensor noise explains:
RTK GNSS (1.5 cm) and inclinometers (0.1 deg over ~8 m of arm, ~1.4 cm) move each rod by a
few centimetres, which moves disc edges and changes the covered share by well under one
percentage point; the camera angle comes from exact keypoints here (the detector has its
own benchmark), so the angle adds nothing."""

import time

import numpy as np
import pytest

from tests.server.conftest import broker_up

pytest.importorskip("mujoco")
pytest.importorskip("paho.mqtt")


@pytest.mark.skipif(not broker_up(), reason="no MQTT broker on 127.0.0.1:1883 (Mosquitto)")
def test_two_terminals_one_block_kpis_match_the_ground_truth(tmp_path, store_url):
    from vibrack.pipeline import AnglePipeline, oracle_keypoints
    from vibrack.pipeline.sources import SimulatorSource
    from vibrack.server.block_state import SiteState
    from vibrack.server.coverage import CoverageGrid, Insertion
    from vibrack.server.mqtt_ingest import MqttIngest
    from vibrack.server.store import Store
    from vibrack.sim.scenario import Scenario
    from vibrack.terminal.insertions import InsertionDetector
    from vibrack.terminal.outbox import Outbox
    from vibrack.terminal.rods import MachineGeometry, rod_depth_m
    from vibrack.terminal.run import TerminalConfig, TerminalLoop
    from vibrack.terminal.transport import MqttSender

    outline = [[3.4, -4.2], [9.4, -4.2], [9.4, 4.2], [3.4, 4.2]]
    store = Store(store_url)
    store.add_block("E2E", "e2e block", outline)
    tag = int(time.time() * 1000) % 1000000
    ingest = MqttIngest(store, client_id=f"ingest-e2e-{tag}")
    ingest.start()
    geom = MachineGeometry()
    truth = CoverageGrid(np.array(outline))
    sc = Scenario(
        seed=61,
        fps=2.0,
        frames=100,
        vibration={"dwell_s": (10.0, 10.0)},
        camera={"width": 320, "height": 320},
        distractors={"people": 0, "machines": 0, "buckets": 0},
    )
    req = sc.block.layer_m + 0.05
    senders = []
    try:
        for k in range(2):  # two machines, two episodes of the same block
            machine = f"e2e{tag}-{k}"
            token = store.add_vehicle(machine)
            box = Outbox(tmp_path / f"outbox{k}.db", machine)
            sender = MqttSender(box, token)
            sender.start()
            senders.append(sender)
            loop = TerminalLoop(
                TerminalConfig(machine, "E2E", geom, req),
                AnglePipeline(oracle_keypoints, sequence=machine),
                box,
            )
            gt_det = InsertionDetector(required_depth_m=req)
            for frame in SimulatorSource(sc, episode=k):
                fr = frame.meta["sim"]
                loop.step(frame, fr.sensors)
                exact = min(rod_depth_m(geom, r) for r in fr.sensors_true.laser_m)
                rec = gt_det.update(fr.t_s, exact, fr.rods_world[:, :2])
                if rec is not None:
                    truth.add(
                        Insertion(
                            f"gt{k}-{rec.start_s}",
                            rec.rods_xy_m,
                            rec.dwell_s,
                            [rec.depth_ok] * len(rec.rods_xy_m),
                        )
                    )
                if int(frame.t_s * 2) % 4 == 0:
                    sender.flush()
            end = time.time() + 20
            while box.counts()["pending"] and time.time() < end:
                sender.flush()
                time.sleep(0.2)
            assert box.counts()["pending"] == 0, box.counts()
        served = SiteState(store).grid("E2E").kpis()
        expected = truth.kpis()
        assert served["insertions"] == expected["insertions"] >= 2
        assert served["covered_pct"] == pytest.approx(expected["covered_pct"], abs=1.0)
        assert served["missed_m2"] == pytest.approx(
            expected["missed_m2"], abs=0.01 * expected["area_m2"]
        )
        assert served["deep_enough_pct"] == expected["deep_enough_pct"] == 100.0
    finally:
        for s in senders:
            s.stop()
        ingest.stop()
