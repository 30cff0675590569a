"""The terminal loop on a simulated machine: insertions and telemetry reach the outbox,
with the rods where the simulator put them (camera angle from oracle keypoints)."""

import numpy as np
import pytest

pytest.importorskip("mujoco")


def test_terminal_loop_on_the_simulator(tmp_path):
    from vibrack.pipeline import AnglePipeline, oracle_keypoints
    from vibrack.pipeline.sources import SimulatorSource
    from vibrack.sim.scenario import Scenario
    from vibrack.terminal.outbox import Outbox
    from vibrack.terminal.rods import MachineGeometry
    from vibrack.terminal.run import TerminalConfig, TerminalLoop

    sc = Scenario(
        seed=51,
        fps=2.0,
        frames=80,
        vibration={"dwell_s": (8.0, 8.0)},
        camera={"width": 320, "height": 320},
        distractors={"people": 0, "machines": 0, "buckets": 0},
    )
    src = SimulatorSource(sc)
    box = Outbox(tmp_path / "o.db", "vib-1")
    loop = TerminalLoop(
        TerminalConfig("vib-1", "B1", MachineGeometry(), required_depth_m=sc.block.layer_m + 0.05),
        AnglePipeline(oracle_keypoints, sequence="vib-1"),
        box,
    )
    truth = []
    for frame in src:
        fr = frame.meta["sim"]
        loop.step(frame, fr.sensors)
        if fr.phase == "vibrate":
            truth.append(fr.rods_world[:, :2])
    msgs = box.pending(1000)
    kinds = [m.kind for m in msgs]
    assert kinds.count("telemetry") == pytest.approx(40, abs=2)
    ins = [m.body for m in msgs if m.kind == "insertion"]
    assert (
        len(ins) >= 1
        and ins[0]["dwell_s"] == pytest.approx(8.0, abs=1.5)
        and all(ins[0]["depth_ok"])
    )
    err = np.linalg.norm(np.array(ins[0]["rods_xy_m"]) - truth[0], axis=1).max()
    assert err < 0.15  # RTK noise, inclinometers, Eq.-free camera angle from the pipeline


def test_the_terminal_gives_the_angle_solver_the_arms_reading(tmp_path):
    """Each frame the terminal solves carries the mount pin's reach and height from the
    boom and stick inclinometers read with it (``RackObservation.arm_m``), so the
    sequence estimator takes the mount's steps as measured; a missing reading is NaN."""
    from vibrack.geometry.sequences import SequenceSpec, generic_sequence
    from vibrack.pipeline import AnglePipeline
    from vibrack.pipeline.sources import Frame
    from vibrack.sim.sensors import SensorReading
    from vibrack.terminal.outbox import Outbox
    from vibrack.terminal.rods import MachineGeometry, mount_pin_in_arm_plane
    from vibrack.terminal.run import TerminalConfig, TerminalLoop

    rig, seq = generic_sequence(np.random.default_rng(7), 12, SequenceSpec(occlusion_rate=0.0), "c")

    def keypoints(frame):  # the generated frame's keypoints, as a detector hands them over
        obs = seq[frame.index].obs
        return np.column_stack([obs.xy, obs.confidence]), None, 1, "generated"

    geom = MachineGeometry()
    pipe = AnglePipeline(keypoints, sequence="vib-1")
    loop = TerminalLoop(
        TerminalConfig("vib-1", "B1", geom), pipe, Outbox(tmp_path / "o.db", "vib-1")
    )
    boom = [30.0 + i for i in range(len(seq))]
    boom[-1] = float("nan")  # the last reading is missing
    for i, b in enumerate(boom):
        sensors = SensorReading(b, -40.0, 0.0, [0.0, 0.0, 0.0], 4, 0.0, [[0.0, 0.0, 0.0]], [])
        loop.step(Frame(i, 0.5 * i, np.zeros((rig.H, rig.W, 3), np.uint8)), sensors)
    (est,) = pipe.estimator._sequences.values()
    frames = est.state.frames
    assert len(frames) >= 6
    assert frames[-2].obs.arm_m == pytest.approx(mount_pin_in_arm_plane(geom, boom[-2], -40.0))
    assert np.all(np.isnan(frames[-1].obs.arm_m))
