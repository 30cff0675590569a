"""From frames to the rack angle: the one function the CLI, the terminal and the
evaluation share (the paper's Figure 2).

frames -> (site-rate sampling) -> detector (track-and-crop, closest rack) -> geometry
(the robust sequence estimator by default, or the paper's recipe) -> per-frame angle with its
quality and reason -> 1-euro filter -> per-second angle (the paper's mean of that
second's frames, axial).  A frame with no rack, or whose geometry fails, is a result
with a reason, not an exception.

``keypoints_from`` lets the caller replace the detector (``oracle`` keypoints from the
simulator's ground truth: the ablation that isolates the geometry).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field

import numpy as np

from vibrack.geometry import AngleEstimator, AngleResult, CameraPlacement
from vibrack.pipeline.looks import (
    MIN_KEYPOINT_CONF,
    KeypointsFn,
    solve_with_second_look,
)
from vibrack.pipeline.prefetch import detected_ahead
from vibrack.pipeline.sampling import at_site_rate
from vibrack.pipeline.sources import Frame
from vibrack.track import FILTERS, per_second_mean


@dataclass
class FrameEstimate:
    """One processed frame: the angle result plus what the detector saw."""

    index: int
    t_s: float
    result: AngleResult
    filtered_deg: float | None
    keypoints: np.ndarray | None = None
    box_xyxy: np.ndarray | None = None
    racks_in_view: int = 0
    detector_mode: str | None = None

    def to_record(self) -> dict:
        rec = {"frame": self.index, "t": round(self.t_s, 6), **self.result.to_record()}
        rec["filtered_deg"] = self.filtered_deg
        rec["racks_in_view"] = self.racks_in_view
        if self.detector_mode:
            rec["detector_mode"] = self.detector_mode
        if self.keypoints is not None:
            rec["keypoints"] = np.round(self.keypoints, 2).tolist()
        if self.box_xyxy is not None:
            rec["box_xyxy"] = np.round(self.box_xyxy, 1).tolist()
        return rec


@dataclass
class SecondEstimate:
    """The angle of one second: the axial mean of its frames and of their filtered values."""

    second: int
    angle_deg: float | None
    filtered_deg: float | None
    frames: int
    resultant: float

    def to_record(self) -> dict:
        return {
            "second": self.second,
            "angle_deg": self.angle_deg,
            "filtered_deg": self.filtered_deg,
            "frames": self.frames,
            "resultant": round(self.resultant, 6),
        }


@dataclass
class PipelineRun:
    frames: list[FrameEstimate] = field(default_factory=list)
    seconds: list[SecondEstimate] = field(default_factory=list)


def oracle_keypoints(frame: Frame):
    """Exact keypoints of a simulated frame (visibility > 0 as confidence 1)."""
    lab = frame.meta["sim"].labels
    kp = lab.keypoints_2d.copy()
    kp[:, 2] = (kp[:, 2] > 0).astype(float)
    return kp, lab.box_xyxy, 1 if lab.box_xyxy is not None else 0, "oracle"


class AnglePipeline:
    """Stateful per-camera pipeline.

    Args:
        keypoints_from: frame -> (keypoints, box, racks_in_view, mode) (see above).
        method: "robust" or "paper".
        sequence: the camera's sequence key (the robust solver fuses over it).
        smoothing: a name in ``vibrack.track.FILTERS``.
        min_keypoint_conf: keypoints below this confidence count as missing.
        placement: the camera's measured offset from the arm plane
            (``vibrack.geometry.CameraPlacement``); None: from the images alone.
        calibration: the camera's lens (``vibrack.calibration.CameraCalibration``; the
            keypoints are undistorted before the geometry); None: a pinhole camera.
        config: the sequence estimator's settings (``SolverConfig``); None: defaults.
    """

    def __init__(
        self,
        keypoints_from: KeypointsFn,
        method: str = "robust",
        sequence: str = "camera",
        smoothing: str = "one_euro",
        min_keypoint_conf: float = MIN_KEYPOINT_CONF,
        placement: CameraPlacement | None = None,
        calibration=None,
        config=None,
    ):
        self.keypoints_from = keypoints_from
        self.estimator = AngleEstimator(
            method, placement=placement, calibration=calibration, config=config
        )
        self.sequence = sequence
        self.filter = FILTERS[smoothing]()
        self.min_conf = min_keypoint_conf

        self.hold = StartUpHold(self.estimator, sequence)

    def process(self, frame: Frame) -> FrameEstimate:
        """The frame's estimate now (live: a camera's first answers are not revised)."""
        est = self._estimate(frame)
        est.filtered_deg = self.filter.update(
            frame.t_s, est.result.angle_deg if est.result.ok else None
        )
        return est

    def feed(self, frame: Frame, detection: tuple | None = None) -> list[FrameEstimate]:
        """The estimates final now, in frame order: during a camera's start-up none,
        then the held frames with their revised answers (``StartUpHold``).

        ``detection``: ``keypoints_from(frame)`` when the caller ran it already (a frame
        ahead, ``run_pipeline``); None: it is run here."""
        est = self._estimate(frame, detection)
        return self._released(self.hold.push(est, est.result, frame.t_s))

    def flush(self) -> list[FrameEstimate]:
        """The frames still held at the end of the stream (their first answers)."""
        return self._released(self.hold.flush())

    def _released(self, pairs) -> list[FrameEstimate]:
        out = []
        for est, result in pairs:
            est.result = result
            est.filtered_deg = self.filter.update(est.t_s, result.angle_deg if result.ok else None)
            out.append(est)
        return out

    def _estimate(self, frame: Frame, detection: tuple | None = None) -> FrameEstimate:
        """Detect (unless ``detection`` is given) and solve one frame (not yet filtered)."""
        kp, box, n, mode = self.keypoints_from(frame) if detection is None else detection
        if kp is None:
            result = AngleResult.failed(
                "no_rack", "no rack detected in this frame", method=self.estimator.method
            )
        else:
            result, looked = solve_with_second_look(
                self.estimator,
                kp,
                frame,
                self.keypoints_from,
                self.sequence,
                self.min_conf,
            )
            if looked is not None:
                kp, box, n, mode = looked
        return FrameEstimate(frame.index, frame.t_s, result, None, kp, box, n, mode)


#: a camera's frames are held at most this long (s, oldest to newest) for their
#: start-up answers to be revised; then their first answers stand
MAX_START_UP_HOLD_S = 8.0


class StartUpHold:
    """Holds a camera's frames while its first answers may still be revised.

    A camera's frames answered before its camera was known are answered again
    once it is (``vibrack.geometry.estimator``: from the window that then holds them),
    and so are those refused only as ``uncertain_angle``.  ``push`` takes each frame's item (anything the
    caller keeps) and its result, in frame order, and returns the (item, result) pairs
    that are final: none while the estimator has start-up frames pending, then every
    held frame with its revised result (``extra["start_up"] = "revised"`` and
    ``"first_answer_deg"``).  Frames without an answer are held too, to keep the order.
    The delay is the camera's start-up: ``SolverConfig.known_after_frames`` fused
    frames; at most ``max_hold_s`` (MAX_START_UP_HOLD_S), after which the first
    answers stand; ``max_hold_s=None``: nothing is held (live answers, a terminal's).
    """

    def __init__(
        self,
        estimator: AngleEstimator,
        sequence: str,
        max_hold_s: float | None = MAX_START_UP_HOLD_S,
    ):
        self.estimator, self.sequence, self.max_hold_s = estimator, sequence, max_hold_s
        self.held: list[list] = []  # [item, result, t_s]
        self.revised = 0  # frames released with revised answers

    def push(self, item, result: AngleResult, t_s: float) -> list[tuple]:
        self.held.append([item, result, t_s])
        new = {(r.id, r.t): r for r in self.estimator.start_up_revisions(self.sequence)}
        for h in self.held:
            old = h[1]
            # an answer, or a refusal only because the camera was not yet known
            revisable = old.ok or old.reason == "uncertain_angle"
            r = new.get((old.id, old.t)) if revisable else None
            if r is not None:
                r.extra = {**old.extra, **r.extra, "first_answer_deg": old.angle_deg}
                if not old.ok:
                    r.extra["first_refused"] = old.reason
                h[1] = r
                self.revised += 1
        if self.estimator.start_up_pending(self.sequence):
            live = self.max_hold_s is None
            if not live and self.held[-1][2] - self.held[0][2] <= self.max_hold_s:
                return []
            self.estimator.drop_start_up(self.sequence)  # live, or waited long enough
        return self.flush()

    def flush(self) -> list[tuple]:
        """Every held (item, result), in order; the hold is then empty."""
        out, self.held = [(item, result) for item, result, _ in self.held], []
        return out


def run_pipeline(
    frames: Iterable[Frame],
    pipeline: AnglePipeline,
    site_fps: float | None = None,
    detect_ahead: bool = True,
) -> Iterator[FrameEstimate]:
    """Process frames (sub-sampled to ``site_fps`` when given), yielding each estimate in
    frame order once final (a camera's start-up frames after a delay, ``StartUpHold``).

    ``detect_ahead``: each frame is detected in a worker thread while the one before it
    is solved (``vibrack.pipeline.prefetch``); with the shipped detector (``DetectorKeypoints``)
    the worker runs the pose model only (``locate``) and this thread refines its
    keypoints (``finish``) and solves, a core each.  The estimates are the same as
    without (tested), the frames per second higher on two cores
    (docs/experiments/run-time-modes.md)."""
    sampled = at_site_rate(frames, site_fps)
    keypoints_from = pipeline.keypoints_from
    split = hasattr(keypoints_from, "locate") and hasattr(keypoints_from, "finish")
    if detect_ahead and split:
        # the pose model a frame ahead; refinement and the solver in this thread
        # (``DetectorKeypoints``, and ``detector_choice.DetectorChoice`` over several)
        for frame, located in detected_ahead(sampled, keypoints_from.locate):
            yield from pipeline.feed(frame, keypoints_from.finish(frame, located))
    elif detect_ahead:
        for frame, detection in detected_ahead(sampled, keypoints_from):
            yield from pipeline.feed(frame, detection)
    else:
        for frame in sampled:
            yield from pipeline.feed(frame)
    yield from pipeline.flush()


def run_pipeline_frames(
    frames: Iterable[Frame], pipeline: AnglePipeline, site_fps: float | None = None
) -> Iterator[tuple[FrameEstimate, Frame]]:
    """``run_pipeline``'s estimates each with the frame it was made from (to draw on or
    label); frames are kept only until their estimate is final."""
    kept: dict[int, object] = {}  # frames fed and not yet final (a camera's start-up)

    def frames_kept():
        for f in frames:
            kept[f.index] = f
            yield f

    for est in run_pipeline(frames_kept(), pipeline, site_fps=site_fps):
        frame = kept[est.index]
        for index in [i for i in kept if i <= est.index]:  # skipped by the site rate too
            del kept[index]
        yield est, frame


def per_second(estimates: list[FrameEstimate]) -> list[SecondEstimate]:
    """Per-second means of the raw and filtered angles (failed frames left out)."""
    t = [e.t_s for e in estimates]
    raw = per_second_mean(t, [e.result.angle_deg if e.result.ok else None for e in estimates])
    filt = {s.second: s for s in per_second_mean(t, [e.filtered_deg for e in estimates])}
    return [
        SecondEstimate(
            s.second,
            s.angle_deg if s.frames else None,
            filt[s.second].angle_deg if filt[s.second].frames else None,
            s.frames,
            s.resultant,
        )
        for s in raw
    ]
