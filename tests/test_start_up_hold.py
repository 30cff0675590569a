"""The pipeline holding a camera's first frames until their answers are revised
(``vibrack.pipeline.StartUpHold``): one final estimate per frame, in order, the revised
answers in place, the frames without a rack kept in their place, a short stream
flushed with its first answers, and the live path unchanged."""

import numpy as np

from vibrack.geometry.solver_config import DEFAULT_SOLVER_CONFIG
from vibrack.geometry.synthetic import cab_sequence
from vibrack.pipeline import AnglePipeline, run_pipeline
from vibrack.pipeline.sources import Frame

KNOWN_AFTER = DEFAULT_SOLVER_CONFIG.known_after_frames


class Synthetic:
    """keypoints_from over a synthetic cab sequence (frame index -> its keypoints);
    the frames in ``no_rack`` have none."""

    def __init__(self, n: int, no_rack=(), seed: int = 71):
        self.frames = cab_sequence(np.random.default_rng(seed), n, 1.0, sequence="cam")
        self.no_rack = set(no_rack)

    def __call__(self, frame: Frame):
        if frame.index in self.no_rack:
            return None, None, 0, "full"
        obs = self.frames[frame.index].obs
        kp = np.column_stack([obs.xy, np.ones(10)])
        return kp, None, 1, "full"

    def images(self):
        W, H = self.frames[0].obs.image_size
        for i, fr in enumerate(self.frames):
            yield Frame(i, float(fr.obs.t), np.zeros((H, W, 1), np.uint8))


def test_start_up_frames_come_out_once_revised_in_order_with_the_gaps_kept():
    src = Synthetic(KNOWN_AFTER + 6, no_rack={2})
    pipe = AnglePipeline(src, sequence="cam")
    released = []
    for k, frame in enumerate(src.images()):
        out = pipe.feed(frame)
        # frame 2 has no rack, so the camera is known at the 9th frame (index 8)
        if k < KNOWN_AFTER:
            assert out == []
        released += out
    released += pipe.flush()
    assert [e.index for e in released] == list(range(len(src.frames)))
    assert released[2].result.reason == "no_rack"
    revised = [e for e in released if e.result.extra.get("start_up") == "revised"]
    assert [e.index for e in revised] == [0, 1, *range(3, KNOWN_AFTER + 1)]
    assert all("first_answer_deg" in e.result.extra for e in revised)
    assert all(e.filtered_deg is not None for e in released if e.result.ok)
    assert pipe.hold.revised == len(revised)


def test_a_stream_that_ends_during_the_start_up_keeps_its_first_answers():
    src = Synthetic(4)
    pipe = AnglePipeline(src, sequence="cam")
    out = list(run_pipeline(src.images(), pipe))
    assert [e.index for e in out] == [0, 1, 2, 3]
    # answered, or refused as too uncertain while the camera starts: none revised
    assert all(e.result.ok or e.result.reason == "uncertain_angle" for e in out)
    assert all("start_up" not in e.result.extra for e in out)


def test_a_hold_longer_than_its_limit_lets_the_first_answers_stand():
    """Held frames spanning more than max_hold_s come out with their first answers; the
    frames after them are held again until the camera is known (latency stays bounded)."""
    src = Synthetic(KNOWN_AFTER + 2)
    pipe = AnglePipeline(src, sequence="cam")
    pipe.hold.max_hold_s = 1.0  # 2 fps: the fourth frame is 1.5 s after the first
    out = [pipe.feed(f) for f in src.images()]
    assert [len(o) for o in out[:4]] == [0, 0, 0, 4]
    assert all("start_up" not in e.result.extra for e in out[3])
    later = [e for o in out[4:] for e in o]
    assert [e.index for e in later] == list(range(4, len(src.frames)))
    assert [e.index for e in later if "start_up" in e.result.extra] == [4, 5, 6, 7]
    assert not pipe.estimator.start_up_pending("cam")


def test_the_live_path_answers_each_frame_at_once_as_before():
    src = Synthetic(KNOWN_AFTER + 2)
    live = AnglePipeline(src, sequence="cam")
    held = AnglePipeline(src, sequence="cam")
    final = [e for f in src.images() for e in held.feed(f)]
    for f, e_final in zip(src.images(), final, strict=True):
        e = live.process(f)
        assert e.index == f.index and "start_up" not in e.result.extra
        assert e.result.ok or (f.index < 3 and e.result.reason == "uncertain_angle")
        if e_final.result.extra.get("start_up"):
            assert e_final.result.extra["first_answer_deg"] == e.result.angle_deg
