"""The kinematic chain from sensors reproduces the simulator's rods."""

import numpy as np
import pytest

pytest.importorskip("mujoco")

from vibrack.sim.episode import Episode  # noqa: E402
from vibrack.sim.scenario import Scenario  # noqa: E402
from vibrack.terminal.rods import MachineGeometry, place_rods, rod_depth_m  # noqa: E402


def test_exact_sensors_place_the_rods_where_the_simulator_has_them():
    sc = Scenario(seed=41, distractors={"people": 0, "machines": 0, "buckets": 0})
    geom = MachineGeometry()
    for fr in Episode(sc, render=False).frames(40):
        s = fr.sensors_true
        rp = place_rods(
            geom,
            s.gnss_m,
            s.heading_deg,
            s.inclinometer_boom_deg,
            s.inclinometer_stick_deg,
            fr.angle_deg,
        )
        # the mount is held level by a PID: allow its millimetre tracking error
        np.testing.assert_allclose(rp.rod_tips_m, fr.rods_world, atol=0.01)
        if fr.phase == "vibrate":
            depth = rod_depth_m(geom, s.laser_m[0])
            assert depth == pytest.approx(
                sc.block.layer_m + sc.vibration.depth_into_previous_m, abs=0.01
            )


def test_noisy_sensors_stay_within_what_their_noise_explains():
    sc = Scenario(seed=42, distractors={"people": 0, "machines": 0, "buckets": 0})
    geom = MachineGeometry()
    errs = []
    for fr in Episode(sc, render=False).frames(40):
        s = fr.sensors
        if s.gnss_fix != 4:
            continue  # float fixes are flagged, not used
        rp = place_rods(
            geom,
            s.gnss_m,
            s.heading_deg,
            s.inclinometer_boom_deg,
            s.inclinometer_stick_deg,
            s.rack_angle_deg,
        )
        errs.append(np.linalg.norm(rp.rod_tips_m[:, :2] - fr.rods_world[:, :2], axis=1).max())
    assert np.median(errs) < 0.1  # 1.5 cm GNSS, 0.1 deg over ~8 m of arm, Eq. 3 angle noise
