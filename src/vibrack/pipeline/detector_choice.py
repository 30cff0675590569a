"""Two detectors, one chosen per camera by how well its keypoints fit one rigid rack.

The shipped detector was trained on the plain look: its keypoints are the most precise
on frames like it, and it finds nothing on an IR camera's greyscale frames or on a rack
of another paint.  The all-looks detector (``weights/looks/``, trained with the look
augmentation on the randomised data) finds the rack on those, its keypoints about half
as precise on plain frames (docs/experiments/detector-choice.md).  Neither is a default
that holds everywhere; which one a camera needs is a property of the camera (its
sensor, the paint of its machine's rack, the light), so it is chosen per camera, from
the camera's own frames.

**The evidence.** A frame's keypoints from a detector are scored by the median residual
(px) of the single-frame rigid rack fit to them (``geometry.robust_method.solve_single_frame``:
rack pose, focal length and theta; no camera state, so neither detector's score depends
on the other's past): keypoints pulled onto the wrong rods, or scattered, fit no rigid
rack, and precise ones fit it to their noise.  A rack found whose points cannot be
fitted (too few sure points) scores ``UNFITTED_PX``, a frame with no rack found
infinity, so a detector that finds the rack beats one that does not.  A frame on which
every detector scores the same (neither finds the rack) is not counted.  Over the last
``memory_frames`` frames both were run on, each detector's score is the median.

**The choice.** A camera starts with the first detector (the shipped one).  Both run on
its first ``start_frames`` frames, then on one frame in ``probe_every_frames``, the
interval doubling (up to ``max_probe_every_frames``) each time such a frame leaves the
choice as it was and back to the first when it changes it, and on every frame while
the chosen detector's last known frame (two back, see Threads) had no rack (the others
run the chosen one alone, so a camera costs little more than one detector); after each
frame both ran on, the camera is answered by the other detector while its median is
below the first one's divided by ``switch_ratio``, else by the first.  The
first is preferred, not merely kept: on plain frames the all-looks detector's
keypoints are about twice as far from the truth as the shipped ones' while its
rigid-fit residual is only 1.3-1.7 times larger (part of each error is absorbed by the
fit), so a residual ratio near 1 still means the first detector is the more precise,
and a camera that left it on a few frames' thin evidence returns to it as the evidence
grows.  The answer of a frame both ran on is the chosen detector's after that frame's
update.  A further look at a refused frame (``looks.DetectorKeypoints.looks_again``) is
taken by the detector that answered it.

**Threads.** ``locate`` runs a frame ahead in the pipeline's worker thread
(``pipeline.prefetch``) and ``finish`` in the caller's, so when frame k is located,
frame k - 1 may or may not be finished.  What ``locate`` decides (which detectors run)
therefore depends on the frames finished up to k - 2 only, always finished by then;
so the answers are the same frame by frame and a frame ahead.  Each frame keeps in its
``meta`` which detectors located it and their track states, for ``finish`` and the
further looks.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vibrack.detect.runtime import DEFAULT_REFINER, INT8_WEIGHTS
from vibrack.errors import GeometryDegenerate
from vibrack.keypoints import RackObservation
from vibrack.pipeline.looks import MODE_KEY, TRACK_STATE_KEY, DetectorKeypoints, keypoint_weights
from vibrack.pipeline.sources import Frame

#: the all-looks detector's files in its folder, named as the shipped ones: the 8-bit pose
#: model, then its refiner stages
LOOKS_FILES = (INT8_WEIGHTS.name, *(p.name for p in DEFAULT_REFINER))
#: the name of the all-looks detector in a ``DetectorChoice`` (and in a frame's mode)
LOOKS_NAME = "looks"

#: the score (px) of a rack found whose keypoints cannot be fitted: worse than any fit,
#: better than no rack
UNFITTED_PX = 1e3

#: where ``DetectorChoice.locate`` keeps each detector's track state and mode of a frame
EXPERTS_KEY = "detectors"
#: where ``DetectorChoice.locate`` keeps a frame's index in the camera's frames
INDEX_KEY = "choice_index"
#: where ``DetectorChoice.finish`` keeps the name of the detector that answered a frame
ANSWERED_BY_KEY = "answered_by"


@dataclass(frozen=True)
class ChoiceConfig:
    """When both detectors run, how much evidence is kept, and how much better the other
    detector must fit to be chosen (docs/experiments/detector-choice.md).

    start_frames: a camera's first frames that both detectors run on.
    probe_every_frames: afterwards both run on one frame in this many at first, the
        interval doubling after each such frame that leaves the choice as it was.
    max_probe_every_frames: the longest interval.
    memory_frames: the frames both ran on whose scores are kept, the latest.
    switch_ratio: another detector answers while its median rigid-fit residual is below
        the first one's divided by this (>= 1: the first is preferred; module docstring).
    """

    start_frames: int = 8
    probe_every_frames: int = 10
    max_probe_every_frames: int = 80
    memory_frames: int = 9
    switch_ratio: float = 2.0

    def __post_init__(self):
        for name in ("start_frames", "probe_every_frames", "memory_frames"):
            if getattr(self, name) < 1:
                raise ValueError(
                    f"ChoiceConfig.{name} must be at least 1, got {getattr(self, name)}"
                )
        if self.max_probe_every_frames < self.probe_every_frames:
            raise ValueError(
                f"ChoiceConfig.max_probe_every_frames ({self.max_probe_every_frames}) must be at "
                f"least probe_every_frames ({self.probe_every_frames})"
            )
        if not self.switch_ratio >= 1.0:
            raise ValueError(
                f"ChoiceConfig.switch_ratio must be at least 1, got {self.switch_ratio}"
            )


def rigid_fit_px(kp: np.ndarray | None, image_size: tuple[int, int]) -> float:
    """The median over the fitted points of the 2-D residual (px) of the single-frame
    rigid rack fit to keypoints (10, 3) (x, y, confidence) of a W x H image;
    ``UNFITTED_PX`` for a rack that cannot be fitted (too few sure points), inf with no
    rack.  The median, not the RMS: one point off by a
    few pixels, which the sequence estimator's outlier model weighs down, would
    otherwise outweigh nine precise ones."""
    from vibrack.geometry.robust_method import solve_single_frame

    if kp is None:
        return np.inf
    obs = RackObservation(kp[:, :2], keypoint_weights(kp), image_size)
    try:
        fit, _ = solve_single_frame(obs)
    except GeometryDegenerate:
        return UNFITTED_PX
    r = np.linalg.norm(np.asarray(fit.lsq.residuals, float).reshape(-1, 2), axis=1)
    med = float(np.median(r)) if len(r) else UNFITTED_PX
    return min(med, UNFITTED_PX) if np.isfinite(med) else UNFITTED_PX


class DetectorChoice:
    """The pipeline's keypoint function (``looks.KeypointsFn``, with ``locate``/``finish``
    and ``looks_again``) over several detectors, the one a camera answers from chosen by
    its rigid-fit evidence (module docstring).

    Args:
        experts: name -> ``DetectorKeypoints``, the default first.
        config: the choice's settings.
    """

    def __init__(
        self, experts: dict[str, DetectorKeypoints], config: ChoiceConfig = ChoiceConfig()
    ):
        if len(experts) < 2:
            raise ValueError("a detector choice needs at least two detectors")
        self.experts, self.config = dict(experts), config
        self.names = list(self.experts)
        self.reset()

    @property
    def first(self) -> DetectorKeypoints:
        """The first detector (the default one)."""
        return self.experts[self.names[0]]

    def reset(self) -> None:
        """Forget the camera: the next frame is another camera's (a new run or source)."""
        for e in self.experts.values():
            e.reset()
        self.chosen = self.names[0]
        self.frames_located = 0
        self.switches = 0
        self._scores = {n: deque(maxlen=self.config.memory_frames) for n in self.names}
        # finish's outcome of each frame by its locate index, read by locate two frames on
        self._outcomes: dict[int, tuple[str, bool, bool, bool]] = {}
        # the locate side's own state, from the outcomes it has read
        self._located_with = self.names[0]
        self._missed = False
        self._interval = self.config.probe_every_frames
        self._last_probe = self.config.start_frames - self._interval

    def _read_outcome(self, k: int) -> None:
        """The outcome of frame k (chosen after it, probed, changed, missed), once."""
        out = self._outcomes.pop(k, None)
        if out is None:
            return
        self._located_with, probed, changed, self._missed = out
        c = self.config
        if changed:
            self._interval = c.probe_every_frames
        elif probed and k >= c.start_frames:
            self._interval = min(2 * self._interval, c.max_probe_every_frames)

    def _probing(self, k: int) -> bool:
        if k < self.config.start_frames or self._missed:
            return True
        if k >= self._last_probe + self._interval:
            self._last_probe = k
            return True
        return False

    def __call__(self, frame: Frame):
        return self.finish(frame, self.locate(frame))

    def locate(self, frame: Frame) -> dict:
        """Each detector's rack of the frame before refinement: all of them on a frame
        both run on, else the chosen one's (in frame order, as ``DetectorKeypoints``)."""
        k = self.frames_located
        self.frames_located += 1
        self._read_outcome(k - 2)
        names = self.names if self._probing(k) else [self._located_with]
        located, kept = {}, {}
        for n in names:
            located[n] = self.experts[n].locate(frame)
            kept[n] = (frame.meta.get(TRACK_STATE_KEY), frame.meta.get(MODE_KEY))
        frame.meta[EXPERTS_KEY] = kept
        frame.meta[INDEX_KEY] = k
        return located

    def _as_seen_by(self, frame: Frame, name: str) -> None:
        """Put the named detector's track state and mode of the frame in its meta."""
        state, mode = frame.meta[EXPERTS_KEY][name]
        frame.meta[TRACK_STATE_KEY], frame.meta[MODE_KEY] = state, mode

    def finish(self, frame: Frame, located: dict):
        """(kp (10, 3), box, racks in view, mode) of the detector that answers the frame;
        on a frame several detectors ran on, their scores are kept and the choice
        updated first."""
        outs, before = {}, self.chosen
        for n, det in located.items():
            self._as_seen_by(frame, n)
            outs[n] = self.experts[n].finish(frame, det)
        if len(outs) > 1:
            H, W = frame.image.shape[:2]
            scores = {n: rigid_fit_px(o[0], (W, H)) for n, o in outs.items()}
            if len(set(scores.values())) > 1:
                for n, v in scores.items():
                    self._scores[n].append(v)
                self._update_choice()
        name = self.chosen if self.chosen in outs else next(iter(outs))
        self._as_seen_by(frame, name)
        frame.meta[ANSWERED_BY_KEY] = name
        kp, box, n_racks, mode = outs[name]
        k = frame.meta.get(INDEX_KEY)
        if k is not None:
            self._outcomes[k] = (self.chosen, len(outs) > 1, self.chosen != before, kp is None)
        return kp, box, n_racks, mode if name == self.names[0] else f"{mode}@{name}"

    def median_scores(self) -> dict[str, float]:
        """Each detector's median rigid-fit residual (px) over the kept frames (inf: none)."""
        return {n: float(np.median(s)) if s else np.inf for n, s in self._scores.items()}

    def _update_choice(self) -> None:
        med = self.median_scores()
        first = self.names[0]
        best = min(self.names, key=lambda n: med[n])
        chosen = best if med[best] * self.config.switch_ratio < med[first] else first
        if chosen != self.chosen:
            self.chosen = chosen
            self.switches += 1

    def looks_again(self, frame: Frame):
        """The further looks at a refused frame, by the detector that answered it."""
        name = frame.meta.get(ANSWERED_BY_KEY, self.chosen)
        self._as_seen_by(frame, name)
        for look in self.experts[name].looks_again(frame):
            if look is not None and name != self.names[0]:
                look = (*look[:3], f"{look[3]}@{name}")
            yield look

    def second_look(self, frame: Frame):
        return next(iter(self.looks_again(frame)), None)


def looks_detector_files(folder: str | Path) -> tuple[Path, tuple[Path, ...]]:
    """(pose model, refiner stages) of an all-looks detector's folder (LOOKS_FILES).

    Raises:
        DetectorError: a file missing (one line saying which)."""
    from vibrack.detect.onnx_detector import DetectorError

    paths = [Path(folder) / name for name in LOOKS_FILES]
    for p in paths:
        if not p.is_file():
            raise DetectorError(
                "invalid_input",
                f"{p}: no such file; an all-looks detector's folder holds {', '.join(LOOKS_FILES)}"
                " (weights/looks/README.md), or give none to run one detector",
            )
    return paths[0], tuple(paths[1:])


def site_keypoints(weights, refiner, looks: str | Path | None = None, **detector_kwargs):
    """The pipeline's keypoint function: the detector of ``weights`` and ``refiner``
    (``detect.runtime.rack_detector``, with ``detector_kwargs``), and with ``looks`` (an
    all-looks detector's folder) the two chosen per camera (``DetectorChoice``); None:
    the one detector alone.

    Raises:
        DetectorError: a model file missing or unusable."""
    from vibrack.detect.runtime import rack_detector
    from vibrack.pipeline.looks import detector_keypoints

    main = detector_keypoints(rack_detector(weights, refiner, **detector_kwargs))
    if looks is None:
        return main
    looks_weights, looks_refiner = looks_detector_files(looks)
    other = detector_keypoints(rack_detector(looks_weights, looks_refiner, **detector_kwargs))
    return DetectorChoice({"main": main, LOOKS_NAME: other})
