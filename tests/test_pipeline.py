"""The estimation pipeline: oracle keypoints on the simulator, a video file through the
ONNX detector, frames without a rack, per-second means across the wrap."""

import numpy as np
import pytest

from vibrack.geometry.angles import rack_angle_error_deg
from vibrack.geometry.result import AngleResult
from vibrack.pipeline import (
    AnglePipeline,
    FrameEstimate,
    oracle_keypoints,
    per_second,
    run_pipeline,
)
from vibrack.sources import Frame


def test_oracle_keypoints_on_the_simulator_give_the_angle():
    pytest.importorskip("mujoco")
    from vibrack.sim.scenario import Scenario
    from vibrack.sources import SimulatorSource

    sc = Scenario(seed=31, frames=30, distractors={"people": 0, "machines": 0, "buckets": 0})
    src = SimulatorSource(sc)
    pipe = AnglePipeline(oracle_keypoints, sequence="sim")
    est, truth = [], []
    frames = list(src)
    for e in run_pipeline(frames, pipe):
        est.append(e)
    truth = [f.meta["sim"].angle_deg for f in frames]
    ok = [
        abs(rack_angle_error_deg(e.result.angle_deg, t))
        for e, t in zip(est, truth, strict=True)
        if e.result.ok
    ]
    assert len(ok) >= 25 and np.mean(ok) < 0.2


def test_frames_without_a_rack_are_results_with_a_reason():
    pipe = AnglePipeline(lambda f: (None, None, 0, "full"))
    e = pipe.process(Frame(0, 0.0, np.zeros((64, 64, 3), np.uint8)))
    assert not e.result.ok and e.result.reason == "no_rack" and e.filtered_deg is None


def test_site_rate_sampling_keeps_one_frame_per_tick():
    frames = [Frame(i, i / 30.0, np.zeros((8, 8, 3), np.uint8)) for i in range(90)]
    pipe = AnglePipeline(lambda f: (None, None, 0, None))
    kept = list(run_pipeline(frames, pipe, site_fps=4.0))
    assert len(kept) == 12
    np.testing.assert_allclose(np.diff([k.t_s for k in kept]), 0.25, atol=1 / 30)


def test_per_second_mean_across_the_wrap():
    def est(t, a):
        return FrameEstimate(0, t, AngleResult(status="ok", angle_deg=a), a)

    out = per_second(
        [est(0.0, 89.0), est(0.25, -89.0), est(0.5, 88.5), est(0.75, -88.5), est(1.0, 10.0)]
    )
    assert abs(out[0].angle_deg) == pytest.approx(90.0, abs=0.1)
    assert out[1].angle_deg == pytest.approx(10.0) and out[0].frames == 4
