"""Insertion detection on simulated sensors: one record per cycle, the plan's dwell."""

import numpy as np
import pytest

from vibrack.terminal.insertions import InsertionDetector


def test_hysteresis_keeps_one_insertion_through_noise():
    det = InsertionDetector(required_depth_m=0.5)
    rng = np.random.default_rng(0)
    out = []
    t = np.arange(0, 40, 0.25)
    depth = np.where((t > 5) & (t < 30), 0.6, -0.3) + rng.normal(0, 0.01, len(t))
    for tk, dk in zip(t, depth, strict=True):
        r = det.update(tk, dk, np.zeros((6, 2)), 12.0, 0.5)
        if r:
            out.append(r)
    assert len(out) == 1
    assert out[0].dwell_s == pytest.approx(25.0, abs=0.5) and out[0].depth_ok
    assert out[0].rack_angle_deg == pytest.approx(12.0)


def test_a_shallow_insertion_is_reported_not_deep_enough():
    det = InsertionDetector(required_depth_m=0.55)
    recs = [
        det.update(t, d, np.zeros((6, 2))) for t, d in [(0, -0.2), (1, 0.3), (2, 0.3), (3, -0.2)]
    ]
    (r,) = [x for x in recs if x]
    assert not r.depth_ok and r.dwell_s == 0.0 and r.max_depth_m == pytest.approx(0.3)


def test_on_the_simulator():
    pytest.importorskip("mujoco")
    from vibrack.sim.episode import Episode
    from vibrack.sim.scenario import Scenario
    from vibrack.terminal.rods import MachineGeometry, place_rods, rod_depth_m

    sc = Scenario(
        seed=43,
        fps=4.0,
        vibration={"dwell_s": (6.0, 6.0)},
        distractors={"people": 0, "machines": 0, "buckets": 0},
    )
    geom = MachineGeometry()
    det = InsertionDetector(required_depth_m=sc.block.layer_m + 0.05)
    records, phases = [], []
    for fr in Episode(sc, render=False).frames(4 * 60):
        s = fr.sensors_true
        rods = place_rods(
            geom,
            s.gnss_m,
            s.heading_deg,
            s.inclinometer_boom_deg,
            s.inclinometer_stick_deg,
            fr.angle_deg,
        )
        depth = min(rod_depth_m(geom, r) for r in s.laser_m)
        rec = det.update(fr.t_s, depth, rods.rod_tips_m[:, :2], fr.angle_deg, 1.0)
        phases.append(fr.phase)
        if rec:
            records.append((rec, fr))
    cycles = sum(
        1 for a, b in zip(phases, phases[1:], strict=False) if a == "vibrate" and b == "pull_out"
    )
    assert len(records) == cycles >= 2
    for rec, _ in records:
        assert rec.depth_ok and rec.dwell_s == pytest.approx(
            6.0, abs=1.5
        )  # hold + the deep ends of insert / pull-out
