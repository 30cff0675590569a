"""The choice between two detectors per camera (``pipeline.detector_choice``): made by
how well each one's keypoints fit one rigid rack, on the frames both run on, with the
other frames run by the chosen one alone; and the shipped pair on rendered frames."""

from __future__ import annotations

import numpy as np
import pytest

from vibrack.detect.onnx_detector import DetectorError
from vibrack.geometry.synthetic import random_view
from vibrack.pipeline.detector_choice import (
    ANSWERED_BY_KEY,
    UNFITTED_PX,
    ChoiceConfig,
    DetectorChoice,
    looks_detector_files,
    rigid_fit_px,
)
from vibrack.pipeline.looks import MODE_KEY, TRACK_STATE_KEY
from vibrack.pipeline.sources import Frame


class FakeDetector:
    """A detector whose keypoints are a frame's exact ones plus Gaussian noise of
    ``noise_px`` (None: it finds no rack); counts the frames it is run on."""

    def __init__(self, noise_px: float | None, seed: int, blind_from: int | None = None):
        self.noise_px, self.rng = noise_px, np.random.default_rng(seed)
        self.blind_from = blind_from  # the frame from which it finds no rack
        self.located: list[int] = []
        self.resets = 0

    def reset(self):
        self.resets += 1

    def locate(self, frame: Frame):
        self.located.append(frame.index)
        frame.meta[TRACK_STATE_KEY], frame.meta[MODE_KEY] = ("state", id(self)), "crop"
        return frame.index

    def finish(self, frame: Frame, located):
        assert frame.meta[TRACK_STATE_KEY] == ("state", id(self))  # its own track's
        if self.noise_px is None or (
            self.blind_from is not None and frame.index >= self.blind_from
        ):
            return None, None, 0, "full"
        exact = frame.meta["exact"]
        kp = np.column_stack([exact + self.rng.normal(0, self.noise_px, exact.shape), np.ones(10)])
        return kp, np.array([0.0, 0.0, 1.0, 1.0]), 1, "crop"

    def looks_again(self, frame: Frame):
        assert frame.meta[TRACK_STATE_KEY] == ("state", id(self))
        yield None


def frames(n: int, seed: int = 0) -> list[Frame]:
    """n synthetic views of the whole rack, their exact keypoints in ``meta['exact']``."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        view = random_view(rng, 0.0)
        W, H = view.obs.image_size
        out.append(Frame(i, 0.25 * i, np.zeros((H, W, 3), np.uint8), {"exact": view.obs.xy}))
    return out


def cfg(start: int, every: int, memory: int, ratio: float, longest: int | None = None):
    """A choice config; the probe interval fixed unless ``longest`` is given."""
    return ChoiceConfig(start_frames=start, probe_every_frames=every, memory_frames=memory,
                        switch_ratio=ratio, max_probe_every_frames=longest or every)  # fmt: skip


def run(choice: DetectorChoice, n: int) -> list[tuple]:
    return [choice(f) for f in frames(n)]


def test_the_rigid_fit_score_follows_the_keypoint_noise():
    """The score is the median residual of the single-frame rigid fit: about the noise's
    scale (sigma sqrt(2 ln 2) less the fitted parameters' share), inf with no rack."""
    rng = np.random.default_rng(3)
    medians = {}
    for noise in (0.5, 2.0):
        scores = []
        for f in frames(12, seed=5):
            exact = f.meta["exact"]
            kp = np.column_stack([exact + rng.normal(0, noise, exact.shape), np.ones(10)])
            scores.append(rigid_fit_px(kp, f.image.shape[1::-1]))
        medians[noise] = float(np.median(scores))
    assert 0.5 * 0.5 < medians[0.5] < 0.5 * 1.6
    assert 2.0 * 0.5 < medians[2.0] < 2.0 * 1.6
    assert rigid_fit_px(None, (640, 480)) == np.inf
    # a rack found with too few sure points to fit: worse than any fit, better than none
    exact = frames(1)[0].meta["exact"]
    few = np.column_stack([exact, np.r_[np.ones(4), np.zeros(6)]])
    assert rigid_fit_px(few, (640, 480)) == UNFITTED_PX


def test_a_camera_whose_chosen_detector_loses_the_rack_looks_with_both_at_once():
    """Night falls between two probes: each frame located after a miss is known (two
    frames on: what a frame ahead may know) is run by both, and once the misses are the
    most of the kept frames (the median) the camera switches."""
    main, looks = FakeDetector(0.3, 1, blind_from=12), FakeDetector(1.0, 2)
    choice = DetectorChoice({"main": main, "looks": looks}, cfg(4, 10, 9, 1.25))
    outs = run(choice, 24)
    assert looks.located[:10] == [0, 1, 2, 3, 4, 14, 15, 16, 17, 18]
    assert choice.chosen == "looks" and choice.switches == 1
    # 5 frames both ran on at day, then the night's: the 5th of those decides (frame 18)
    assert [o[0] is None for o in outs[12:19]] == [True] * 6 + [False]
    assert all(o[0] is not None for o in outs[18:])


def test_the_probe_interval_doubles_while_the_choice_holds():
    main, looks = FakeDetector(0.3, 1), FakeDetector(2.0, 2)
    choice = DetectorChoice({"main": main, "looks": looks}, cfg(2, 5, 9, 2.0, longest=20))
    run(choice, 80)
    assert looks.located == [0, 1, 2, 12, 32, 52, 72]


def test_a_camera_keeps_the_first_detector_where_its_keypoints_fit_best():
    main, looks = FakeDetector(0.3, 1), FakeDetector(2.0, 2)
    choice = DetectorChoice({"main": main, "looks": looks}, cfg(4, 5, 9, 1.25))
    outs = run(choice, 30)
    assert choice.chosen == "main" and choice.switches == 0
    assert len(main.located) == 30
    # both ran on the first 4 frames, then on one in 5: frames 4, 9, ..., 29
    assert looks.located == [0, 1, 2, 3, 4, 9, 14, 19, 24, 29]
    assert all(mode == "crop" for *_, mode in outs)


def test_a_camera_whose_first_detector_is_worse_switches_and_says_so():
    main, looks = FakeDetector(3.0, 1), FakeDetector(0.3, 2)
    choice = DetectorChoice({"main": main, "looks": looks}, cfg(4, 5, 9, 1.25))
    fs = frames(20)
    outs = [choice(f) for f in fs]
    assert choice.chosen == "looks" and choice.switches == 1
    # after the switch the looks detector runs every frame and the main one only on probes
    assert looks.located == list(range(20))
    assert main.located == [0, 1, 2, 3, 4, 9, 14, 19]
    assert outs[-1][3] == "crop@looks"
    assert fs[-1].meta[ANSWERED_BY_KEY] == "looks"
    # a further look at a frame is taken by the detector that answered it
    assert list(choice.looks_again(fs[-1])) == [None]


def test_a_detector_that_finds_no_rack_loses_on_the_first_frame():
    main, looks = FakeDetector(None, 1), FakeDetector(1.0, 2)
    choice = DetectorChoice({"main": main, "looks": looks})
    kp, *_ = choice(frames(1)[0])
    assert kp is not None and choice.chosen == "looks"


def test_noise_within_the_switch_margin_does_not_switch():
    """Two detectors alike within the margin: the camera stays with the first one."""
    main, looks = FakeDetector(1.0, 1), FakeDetector(0.9, 2)
    choice = DetectorChoice({"main": main, "looks": looks}, cfg(8, 2, 9, 1.5))
    run(choice, 30)
    assert choice.chosen == "main"


def test_a_camera_returns_to_the_first_detector_as_the_evidence_grows():
    """The first frame alone sent the camera to the other detector (the first one's
    keypoints could not be fitted there); the frames after it show the first one the
    more precise, and the camera goes back to it."""

    class FirstFrameUnfitted(FakeDetector):
        def finish(self, frame, located):
            kp, box, n, mode = super().finish(frame, located)
            if frame.index == 0:
                kp = kp.copy()
                kp[2:, 2] = 0.0  # no sure cuboid point: no fit
            return kp, box, n, mode

    main, looks = FirstFrameUnfitted(0.3, 1), FakeDetector(1.0, 2)
    choice = DetectorChoice({"main": main, "looks": looks}, cfg(8, 10, 9, 2.0))
    outs = run(choice, 12)
    assert outs[0][3] == "crop@looks"
    assert choice.chosen == "main" and choice.switches == 2
    assert outs[-1][3] == "crop"


def test_reset_starts_the_next_camera_with_the_first_detector():
    main, looks = FakeDetector(3.0, 1), FakeDetector(0.3, 2)
    choice = DetectorChoice({"main": main, "looks": looks})
    run(choice, 10)
    assert choice.chosen == "looks"
    choice.reset()
    assert choice.chosen == "main" and choice.median_scores() == {"main": np.inf, "looks": np.inf}
    assert main.resets == looks.resets == 2  # once when made, once now


@pytest.mark.parametrize(
    "field, value",
    [
        ("start_frames", 0),
        ("probe_every_frames", 0),
        ("memory_frames", 0),
        ("switch_ratio", 0.9),
        ("max_probe_every_frames", 5),
    ],
)
def test_config_is_checked(field, value):
    with pytest.raises(ValueError, match=f"ChoiceConfig.{field}"):
        ChoiceConfig(**{field: value})


def test_one_detector_is_no_choice():
    with pytest.raises(ValueError, match="at least two"):
        DetectorChoice({"main": FakeDetector(1.0, 0)})


def test_a_looks_folder_without_its_files_is_a_one_line_error(tmp_path):
    (tmp_path / "rack_pose_int8.onnx").write_bytes(b"")
    with pytest.raises(DetectorError, match="rack_refine.onnx: no such file") as err:
        looks_detector_files(tmp_path)
    assert "\n" not in str(err.value)


def test_the_choice_is_the_same_a_frame_ahead_as_frame_by_frame():
    """With detection a frame ahead (``pipeline.prefetch``) a frame is located while the
    one before may or may not be finished; the choice reads only frames two back, so
    which detector runs and answers each frame is the same either way (a detector that
    is slow to finish makes the worker run ahead)."""
    import time

    from vibrack.pipeline import AnglePipeline, run_pipeline

    class SlowToFinish(FakeDetector):
        def finish(self, frame, located):
            time.sleep(0.002)
            return super().finish(frame, located)

    def answers(ahead: bool):
        main, looks = SlowToFinish(3.0, 1, blind_from=20), FakeDetector(0.3, 2)
        choice = DetectorChoice({"main": main, "looks": looks}, cfg(3, 4, 9, 2.0, longest=16))
        pipe = AnglePipeline(choice, sequence="cab")
        ests = list(run_pipeline(frames(40), pipe, detect_ahead=ahead))
        return [e.detector_mode for e in ests], looks.located, main.located

    assert answers(True) == answers(False)
