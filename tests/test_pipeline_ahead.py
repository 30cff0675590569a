"""Detection a frame ahead of the solver (``vibrack.pipeline.prefetch``): the site-rate sampling,
the order and the errors of ``detected_ahead``, and the pipeline's estimates the same
with it as frame by frame, further looks at refused frames included."""

import threading

import numpy as np
import pytest

from vibrack.pipeline.prefetch import detected_ahead
from vibrack.pipeline.sampling import at_site_rate
from vibrack.pipeline.sources import Frame
from vibrack.track import subsample_to_fps


def frames_at(times_s):
    return [Frame(i, t, np.zeros((2, 2, 3), np.uint8)) for i, t in enumerate(times_s)]


@pytest.mark.parametrize("fps", [4.0, 2.0, 0.7])
def test_site_rate_keeps_the_frames_subsample_to_fps_keeps(fps):
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.02, 0.3, 200)) + 0.37
    kept = [f.index for f in at_site_rate(frames_at(t), fps)]
    assert kept == subsample_to_fps(t, fps).tolist()
    assert len(kept) < len(t)
    assert [f.index for f in at_site_rate(frames_at(t), None)] == list(range(len(t)))


def test_detections_come_in_order_from_a_worker_thread():
    threads, order = set(), []

    def detect(frame):
        threads.add(threading.current_thread().name)
        order.append(frame.index)
        return frame.index * 10

    pairs = list(detected_ahead(frames_at(np.arange(7) * 0.25), detect))
    assert [(f.index, d) for f, d in pairs] == [(i, 10 * i) for i in range(7)]
    assert order == list(range(7))
    assert threads and threading.current_thread().name not in threads


def test_a_failing_source_hands_over_the_frames_read_before_it_fails():
    def source():
        yield from frames_at([0.0, 0.25, 0.5])
        raise OSError("camera unplugged")

    got = []
    with pytest.raises(OSError, match="unplugged"):
        for frame, detection in detected_ahead(source(), lambda f: f.index):
            got.append((frame.index, detection))
    assert got == [(0, 0), (1, 1), (2, 2)]


def test_a_failing_detection_is_raised_at_its_frame():
    def detect(frame):
        if frame.index == 3:
            raise RuntimeError("model file unreadable")
        return frame.index

    got = []
    with pytest.raises(RuntimeError, match="unreadable"):
        for frame, _ in detected_ahead(frames_at(np.arange(6) * 0.5), detect):
            got.append(frame.index)
    assert got == [0, 1, 2]


def test_stopping_early_leaves_no_worker_thread():
    before = {t.name for t in threading.enumerate()}
    gen = detected_ahead(frames_at(np.arange(50) * 0.25), lambda f: f.index)
    next(gen), next(gen)
    gen.close()
    assert {t.name for t in threading.enumerate()} <= before


# ------------------------------------------------ the pipeline through the detector
class EveryFifthScrambled:
    """The shipped detector's keypoints, with every fifth frame's cut to three (the rest
    at confidence 0) so the geometry refuses the first look as missing keypoints and
    tries the detector's further looks (which need the track as that frame left it, not
    as the frame after it did).  Shuffled points are no sure refusal: the outlier kernel
    may answer from the points left, and whether it does moves with the CPU's int8
    kernels (on an AMD EPYC it always did, and no look was ever tried)."""

    def __init__(self, inner):
        self.inner = inner
        self.looks_again = inner.looks_again

    def __call__(self, frame):
        return scrambled(frame, self.inner(frame))


def scrambled(frame, detection):
    kp, box, n, mode = detection
    if kp is not None and frame.index % 5 == 2:
        kp = kp.copy()
        kp[3:, 2] = 0.0
    return kp, box, n, mode


def scrambled_keypoints(detector, stages: bool):
    """The scrambled keypoints as one function (run whole a frame ahead) or as the
    detector's two stages (its pose model a frame ahead, its refiner in the caller)."""
    from vibrack.pipeline.looks import DetectorKeypoints

    class Stages(DetectorKeypoints):
        def finish(self, frame, located):
            return scrambled(frame, super().finish(frame, located))

    return Stages(detector) if stages else EveryFifthScrambled(DetectorKeypoints(detector))


@pytest.mark.parametrize("stages", [True, False], ids=["pose-ahead", "whole-ahead"])
def test_estimates_the_same_detected_ahead_as_frame_by_frame(stages):
    pytest.importorskip("mujoco")
    pytest.importorskip("onnxruntime")
    from vibrack.detect.runtime import rack_detector
    from vibrack.pipeline import AnglePipeline, run_pipeline
    from vibrack.pipeline.sources import SimulatorSource
    from vibrack.sim.scenario import Scenario

    sc = Scenario(seed=77, frames=30, distractors={"people": 0, "machines": 0, "buckets": 0})
    rendered = list(SimulatorSource(sc))
    runs = {}
    for ahead in (False, True):
        keypoints = scrambled_keypoints(rack_detector(), stages)
        pipe = AnglePipeline(keypoints, sequence="sim")
        # fresh Frame objects: the track state a detection keeps is the frame's own
        frames = [Frame(f.index, f.t_s, f.image) for f in rendered]
        runs[ahead] = [e.to_record() for e in run_pipeline(frames, pipe, detect_ahead=ahead)]
    assert len(runs[True]) == len(rendered)
    assert runs[True] == runs[False]
    looked = [r for r in runs[True] if r.get("second_look") == "answered"]
    assert looked, "no frame was answered from a further look: the test shows nothing"
