"""The estimation pipeline: oracle keypoints on the simulator, a video file through the
ONNX detector, frames without a rack, per-second means across the wrap."""

import numpy as np
import pytest

from vibrack.angles import rack_angle_error_deg
from vibrack.geometry.result import AngleResult
from vibrack.pipeline import (
    AnglePipeline,
    FrameEstimate,
    oracle_keypoints,
    per_second,
    run_pipeline,
    solve_with_second_look,
)
from vibrack.pipeline.sources import Frame


def test_oracle_keypoints_on_the_simulator_give_the_angle():
    pytest.importorskip("mujoco")
    from vibrack.pipeline.sources import SimulatorSource
    from vibrack.sim.scenario import Scenario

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


class _Looks:
    """Oracle keypoints whose first look can be spoilt the way the pose model spoils an
    end-on rack (cuboid points pulled together), with a second look that counts calls."""

    def __init__(self, spoil_first: bool = False, spoil_second: bool = False, rack=True):
        self.spoil_first, self.spoil_second, self.rack = spoil_first, spoil_second, rack
        self.second_looks = 0

    @staticmethod
    def _collapse(kp):
        kp = kp.copy()
        c = kp[2:10, :2].mean(axis=0)
        kp[2:10, :2] = c + 0.4 * (kp[2:10, :2] - c)
        return kp

    def __call__(self, frame):
        if not self.rack:
            return None, None, 0, "full"
        kp, box, n, _ = oracle_keypoints(frame)
        return (self._collapse(kp) if self.spoil_first else kp), box, n, "crop"

    def second_look(self, frame):
        self.second_looks += 1
        kp, box, n, _ = oracle_keypoints(frame)
        return (self._collapse(kp) if self.spoil_second else kp), box, n, "crop+mirrored"


@pytest.fixture(scope="module")
def sim_sequence():
    pytest.importorskip("mujoco")
    from vibrack.pipeline.sources import SimulatorSource
    from vibrack.sim.scenario import Scenario

    sc = Scenario(seed=31, frames=14, distractors={"people": 0, "machines": 0, "buckets": 0})
    return list(SimulatorSource(sc))


def _pipeline_with_known_camera(frames):
    pipe = AnglePipeline(_Looks(), sequence="sim")
    for f in frames[:12]:  # the camera is known after 8 frames; the first may be unsure
        r = pipe.process(f).result
        assert r.ok or (f.index < 2 and r.reason == "uncertain_angle"), r.message
    assert pipe.estimator.camera_known("sim")
    return pipe


def test_a_refused_frame_is_answered_from_the_second_look(sim_sequence):
    pipe = _pipeline_with_known_camera(sim_sequence)
    f = sim_sequence[12]
    pipe.keypoints_from = looks = _Looks(spoil_first=True)
    e = pipe.process(f)
    assert looks.second_looks == 1
    assert e.result.ok, e.result.message
    assert abs(rack_angle_error_deg(e.result.angle_deg, f.meta["sim"].angle_deg)) < 0.5
    rec = e.to_record()
    assert rec["second_look"] == "answered" and rec["detector_mode"] == "crop+mirrored"
    # the keypoints reported are the ones answered from (the second look's)
    np.testing.assert_allclose(e.keypoints, oracle_keypoints(f)[0])


def test_a_second_look_refused_too_keeps_the_first_refusal(sim_sequence):
    pipe = _pipeline_with_known_camera(sim_sequence)
    pipe.keypoints_from = looks = _Looks(spoil_first=True, spoil_second=True)
    e = pipe.process(sim_sequence[12])
    assert looks.second_looks == 1
    assert not e.result.ok and e.result.reason == "inconsistent_keypoints"
    assert e.to_record()["second_look"] == "refused" and e.detector_mode == "crop"
    # the refusals left the camera as it was: the next good frame is answered
    pipe.keypoints_from = _Looks()
    f = sim_sequence[13]
    e = pipe.process(f)
    assert (
        e.result.ok and abs(rack_angle_error_deg(e.result.angle_deg, f.meta["sim"].angle_deg)) < 0.5
    )


def test_no_second_look_for_a_good_frame_or_a_missing_rack(sim_sequence):
    pipe = _pipeline_with_known_camera(sim_sequence)
    pipe.keypoints_from = looks = _Looks()
    assert pipe.process(sim_sequence[12]).result.ok
    pipe.keypoints_from = looks_none = _Looks(rack=False)
    assert pipe.process(sim_sequence[13]).result.reason == "no_rack"
    assert looks.second_looks == 0 and looks_none.second_looks == 0


class _ManyLooks(_Looks):
    """A spoilt first look whose further looks (``looks_again``) are, in order: the
    spoilt mirror, no rack, then the good keypoints; counts the looks taken."""

    def __init__(self):
        super().__init__(spoil_first=True)
        self.taken: list[str] = []

    def looks_again(self, frame):
        kp, box, n, _ = oracle_keypoints(frame)
        for mode, keypoints in (
            ("crop+mirrored", self._collapse(kp)),
            ("crop+recrop1.2", None),
            ("crop+recrop1.2+mirrored", kp),
            ("crop+recrop1.6", kp),
        ):
            self.taken.append(mode)
            yield None if keypoints is None else (keypoints, box, n, mode)


def test_further_looks_are_tried_in_order_until_one_is_answered(sim_sequence):
    pipe = _pipeline_with_known_camera(sim_sequence)
    f = sim_sequence[12]
    pipe.keypoints_from = looks = _ManyLooks()
    e = pipe.process(f)
    assert e.result.ok, e.result.message
    assert abs(rack_angle_error_deg(e.result.angle_deg, f.meta["sim"].angle_deg)) < 0.5
    # the refused mirror and the empty look were passed over; none looked at after the answer
    assert looks.taken == ["crop+mirrored", "crop+recrop1.2", "crop+recrop1.2+mirrored"]
    assert e.detector_mode == "crop+recrop1.2+mirrored"
    assert e.to_record()["second_look"] == "answered"
    assert looks.second_looks == 0  # looks_again, when there, replaces second_look


def test_before_the_camera_is_known_only_the_mirrored_look_is_tried(sim_sequence):
    """A camera's first frames: a bad look cannot yet be told from a poor camera (a
    crop's look at a mostly hidden rack was answered 17.7 deg off so), so a refused
    first look gets the mirrored look alone."""
    looks = _ManyLooks()
    kp = oracle_keypoints(sim_sequence[0])[0]
    est = _Refusing("inconsistent_keypoints", known=False)
    r, looked = solve_with_second_look(est, kp, sim_sequence[0], looks, "sim")
    assert looks.taken == ["crop+mirrored"] and looked is None
    assert not r.ok and r.extra["second_look"] == "refused"


class _Refusing:
    """An estimator that refuses every look with ``reason`` (its camera known or not)."""

    method = "robust"

    def __init__(self, reason: str, known: bool = True):
        self.reason, self.known = reason, known

    def camera_known(self, _sequence) -> bool:
        return self.known

    def solve(self, obs):
        return AngleResult.failed(self.reason, "refused for the test", method="robust")


@pytest.mark.parametrize(
    ("reason", "looks_taken"),
    [("inconsistent_keypoints", 4), ("missing_keypoints", 4), ("uncertain_angle", 0)],
)
def test_a_refusal_gets_further_looks_only_where_a_look_can_undo_it(
    sim_sequence, reason, looks_taken
):
    """Keypoints no rigid rack explains, or too few of them, get every further look; an
    angle the camera cannot yet tell (``uncertain_angle``) gets none: another look at
    the same frame does not make the camera surer."""
    looks = _ManyLooks()
    kp = oracle_keypoints(sim_sequence[0])[0]
    r, looked = solve_with_second_look(_Refusing(reason), kp, sim_sequence[0], looks, "sim")
    assert not r.ok and r.reason == reason and looked is None
    assert len(looks.taken) == looks_taken
    assert ("second_look" in r.extra) == (looks_taken > 0)


def test_the_paper_recipe_answers_or_fails_on_its_first_look(sim_sequence):
    """Further looks are the robust pipeline's: a frame the paper's recipe refuses (here
    too few points, the reference points dropped) is not looked at again."""
    looks = _ManyLooks()
    kp = oracle_keypoints(sim_sequence[0])[0].copy()
    kp[:2, 2] = 0.0  # confidence under the threshold: missing
    est = AnglePipeline(looks, method="paper").estimator
    r, looked = solve_with_second_look(est, kp, sim_sequence[0], looks, "sim")
    assert not r.ok and r.reason == "missing_keypoints" and looked is None
    assert looks.taken == [] and "second_look" not in r.extra
