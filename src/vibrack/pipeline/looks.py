"""Looking at a frame again: the detector's keypoints for the pipeline, and the further
looks at a frame the geometry refused (mirrored, then other crops;
docs/experiments/solver-rules.md, Further looks).

``DetectorKeypoints`` turns a (tracked, refined) detector into the pipeline's keypoint
function ``frame -> (keypoints (10, 3) image px, box xyxy, racks in view, mode)`` with
``looks_again(frame)``; ``solve_with_second_look`` solves a frame's keypoints and, when
the geometry refuses them for a reason in SECOND_LOOK_REASONS, its further looks in turn.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from itertools import islice

import numpy as np

from vibrack.datasets.crops import CROP_SCALE
from vibrack.geometry import AngleEstimator, AngleResult
from vibrack.keypoints import RackObservation
from vibrack.pipeline.sources import Frame

#: crop scales of the further looks at a refused frame (``DetectorKeypoints.looks_again``):
#: the training crops' extremes.  Seen end-on (|theta| > 80 deg) the pose model's points
#: at the tracker's middle crop (1.4) are sometimes pulled onto the wrong rods where a
#: tighter or looser crop of the same frame places them (docs/experiments/solver-rules.md).
RECROP_SCALES = CROP_SCALE

#: where ``DetectorKeypoints.locate`` keeps a frame's track state in ``Frame.meta``
TRACK_STATE_KEY = "track_state"
#: where ``DetectorKeypoints.locate`` keeps the detector's mode (full / crop) of a frame
MODE_KEY = "detector_mode"

KeypointsFn = Callable[[Frame], tuple[np.ndarray | None, np.ndarray | None, int, str | None]]


class DetectorKeypoints:
    """Keypoints from a (tracked) ONNX detector: ``fn(frame)`` -> (kp (10, 3), box, racks
    in view, mode), and :meth:`second_look` for a frame the geometry refused."""

    def __init__(self, detector):
        self.detector = detector

    def reset(self) -> None:
        """Forget the track: the next frame is another camera's (a new run or source)."""
        reset = getattr(self.detector, "reset", None)
        if reset is not None:
            reset()

    def __call__(self, frame: Frame):
        return self.finish(frame, self.locate(frame))

    def locate(self, frame: Frame):
        """The first stage of ``__call__``: the detector's rack before refinement (a
        detector without a refiner: its rack); ``finish`` does the rest.  The two stages
        may run in different threads, ``locate`` on the frames in order (the track
        follows them), ``finish`` on any of them after its ``locate``."""
        locate = getattr(self.detector, "locate", self.detector.detect)
        det = locate(frame.image)
        mode = getattr(self.detector, "last_mode", "full")
        track_state = getattr(self.detector, "track_state", None)
        if track_state is not None:
            # the track as this frame left it, for its further looks: the next frames
            # may be detected before this one is solved (pipeline.run_pipeline)
            frame.meta[TRACK_STATE_KEY] = track_state()
        frame.meta[MODE_KEY] = mode
        return det

    def finish(self, frame: Frame, located):
        """(kp (10, 3), box, racks in view, mode) of the frame ``locate`` gave
        ``located``: its keypoints refined (a detector with a refiner)."""
        refine = getattr(self.detector, "refine_located", None)
        det = located if refine is None else refine(frame.image, located)
        mode = frame.meta[MODE_KEY]
        if det is None:
            return None, None, 0, mode
        return det.keypoints, det.box_xyxy, det.racks_in_view, mode

    def second_look(self, frame: Frame):
        """The frame looked at again mirrored (``detect_mirrored``: the crop it was seen
        through, the track left as it is); None when the detector has no second look or
        finds no rack in the mirror image."""
        look = getattr(self.detector, "detect_mirrored", None)
        if look is None:
            return None
        state = frame.meta.get(TRACK_STATE_KEY)
        det = look(frame.image) if state is None else look(frame.image, state=state)
        return self._look(frame, det, "+mirrored")

    def looks_again(self, frame: Frame) -> Iterator[tuple]:
        """The looks at a refused frame, in the order they are tried: :meth:`second_look`,
        then the crops of RECROP_SCALES (``detect_recropped``: the crop's side that many
        times the rack's box, as the training crops' extremes), each plain then mirrored.
        Each is (kp, box, racks in view, mode) or None (no rack, or no such look).  The
        crops are the frame's own (its track state, kept by ``locate``), whichever
        frames were located since."""
        yield self.second_look(frame)
        recrop = getattr(self.detector, "detect_recropped", None)
        if recrop is None:
            return
        state = frame.meta.get(TRACK_STATE_KEY)
        for scale in RECROP_SCALES:
            for mirrored in (False, True):
                det = recrop(frame.image, scale, mirrored, state=state)
                how = f"+recrop{scale:g}" + ("+mirrored" if mirrored else "")
                yield self._look(frame, det, how)

    def _look(self, frame: Frame, det, how: str):
        if det is None:
            return None
        mode = frame.meta.get(MODE_KEY) or getattr(self.detector, "last_mode", "full")
        return det.keypoints, det.box_xyxy, det.racks_in_view, mode + how


def detector_keypoints(detector) -> DetectorKeypoints:
    """Keypoints from a (tracked) ONNX detector (see :class:`DetectorKeypoints`)."""
    return DetectorKeypoints(detector)


#: keypoints the detector is less sure of than this count as missing
MIN_KEYPOINT_CONF = 0.3


def keypoint_weights(kp: np.ndarray, min_conf: float = MIN_KEYPOINT_CONF) -> np.ndarray:
    """(10,) solver weights of detected keypoints (10, 3): the confidence, clipped to
    [0, 1], and 0 below ``min_conf`` (the point is left out)."""
    return np.where(kp[:, 2] >= min_conf, np.clip(kp[:, 2], 0, 1), 0.0)


#: the weight of a point the detector placed but is not sure it sees (the visibility
#: stage called it hidden: a guess), where guesses are taken (``guessed_point_weights``):
#: as the pose model's own confidence in it would have it (0.91-1.0 on the fixed frames
#: of tests/detect/test_visibility.py; 0.35 instead refused more end-on frames)
GUESSED_POINT_WEIGHT = 1.0
#: a point below this confidence was not placed at all (the visibility stage leaves a
#: point it calls hidden at least refine.MIN_CONFIDENCE x visibility.MIN_VISIBLE_PROB)
MIN_PLACED_CONF = 5e-4


def called_hidden(kp: np.ndarray, min_conf: float = MIN_KEYPOINT_CONF) -> int:
    """How many of a rack's keypoints (10, 3) were placed but are below ``min_conf``
    (with the visibility stage: called hidden)."""
    return int(((kp[:, 2] < min_conf) & (kp[:, 2] >= MIN_PLACED_CONF)).sum())


def guessed_point_weights(kp: np.ndarray, min_conf: float = MIN_KEYPOINT_CONF) -> np.ndarray:
    """(10,) weights that take every placed point, a guess at GUESSED_POINT_WEIGHT: the
    paper's recipe (its detector gave all ten points, seen or not), a camera's start-up
    and a last resort (``solve_with_second_look``) use them."""
    w = keypoint_weights(kp, min_conf)
    guess = (w == 0) & (kp[:, 2] >= MIN_PLACED_CONF)
    return np.where(guess, GUESSED_POINT_WEIGHT, w)


#: refusals a further look at the frame may undo: keypoints no rigid rack explains (the
#: pose model pulled cuboid points onto the wrong rods), or too few sure points of a
#: rack that was found (a look through a crop closer to it may be surer: a camera's
#: first frame is looked at whole); not a missing rack, nor an angle the camera cannot
#: yet tell.  Measured in docs/experiments/solver-rules.md (Further looks).  These
#: are also the refusals that leave the camera's state as it was
#: (``SequenceEstimator.step``); a frame refused otherwise was fused.
SECOND_LOOK_REASONS = frozenset({"inconsistent_keypoints", "missing_keypoints"})
#: a frame still refused as ``inconsistent_keypoints`` with at most this many points
#: called hidden is solved once more from every point, its hidden ones as guesses
MAX_GUESSED_LAST_RESORT = 4


def solve_with_second_look(
    estimator: AngleEstimator,
    kp: np.ndarray,
    frame: Frame,
    keypoints_from: KeypointsFn | None = None,
    sequence: str = "camera",
    min_conf: float = MIN_KEYPOINT_CONF,
) -> tuple[AngleResult, tuple | None]:
    """Solve a frame's keypoints (10, 3); if the geometry refuses them for a reason in
    SECOND_LOOK_REASONS, solve ``keypoints_from``'s further looks at the frame in turn
    (``looks_again``, e.g. ``DetectorKeypoints``': mirrored, then other crops; or its one
    ``second_look``) and answer from the first the geometry accepts; only the first
    further look while the camera is not yet known (``AngleEstimator.camera_known``);
    none for the paper's recipe.

    A frame refused for its keypoints leaves the estimator's state as it was, so each
    look is solved at the same camera; a look refused as uncertain was fused, so it
    ends the looks (each frame is fused once) and is returned with its keypoints.
    Returns (result, the answering look's (kp, box, n, mode), else None); when every
    look is refused for its keypoints too (or there is none) the first refusal is
    returned, with ``second_look: "refused"`` in its record where a look was tried.

    Points below ``min_conf`` (with the visibility stage: called hidden) are left out,
    and taken back as guesses (``guessed_point_weights``) for the paper's recipe, for a
    camera's first frames refused as ``missing_keypoints``, and as a last resort for a
    frame still refused as ``inconsistent_keypoints`` with at most MAX_GUESSED_LAST_RESORT of them
    (its record then says ``guessed_points``).
    """
    H, W = frame.image.shape[:2]

    def solve(points: np.ndarray, guesses: bool = False) -> AngleResult:
        sure = keypoint_weights(points, min_conf)
        weights = guessed_point_weights(points, min_conf) if guesses else sure
        obs = RackObservation(
            points[:, :2],
            weights,
            (W, H),
            id=frame.index,
            sequence=sequence,
            t=frame.t_s,
            guessed=(weights > 0) & (sure == 0) if guesses else None,
            arm_m=frame.meta.get("arm_m"),
        )
        return estimator.solve(obs)

    result = solve(kp, guesses=estimator.method != "robust")
    if result.reason == "missing_keypoints" and not estimator.camera_known(sequence):
        # a camera's first frames need the mount points and two vanishing-point groups;
        # with the points called hidden left out a rack half hidden at its home pose has
        # too few, so until the camera is known they are taken as guesses (the answers
        # are revised once it is known: AngleEstimator.start_up_revisions)
        result = solve(kp, guesses=True)
    # the paper's recipe answers or fails on its first look, as the paper has it
    if result.ok or estimator.method != "robust" or result.reason not in SECOND_LOOK_REASONS:
        return result, None
    looked_at = False
    # Only the first further look (the mirrored one) is tried before the camera is known
    # (then a bad look cannot be told from a poor camera)
    tries = None if estimator.camera_known(sequence) else 1
    for looked in islice(_looks_again(keypoints_from, frame), tries):
        if looked is None or looked[0] is None:
            continue
        looked_at = True
        second = solve(looked[0])
        if second.ok:  # the first look the camera explains is the answer
            second.extra["second_look"] = "answered"
            return second, looked
        if second.reason not in SECOND_LOOK_REASONS:
            # refused as uncertain, the look was fused: the frame is in the camera's
            # state now, and a further look would fuse the same instant again, tied to
            # this one by a motion prior over no time (so stated as sure as it is)
            second.extra["second_look"] = "refused"
            return second, looked
    if looked_at:
        result.extra["second_look"] = "refused"
    guesses = called_hidden(kp, min_conf)
    if result.reason == "inconsistent_keypoints" and 0 < guesses <= MAX_GUESSED_LAST_RESORT:
        # The last resort: the seen points alone are refused, and few enough were called
        # hidden for the outlier kernel to weigh them all down again, so the frame is
        # solved from every point.  Seen end-on the visibility stage calls the far
        # face's junctions hidden behind the near rods, and the seen rest cannot show
        # which of them the pose model pulled onto the wrong rod; with more called hidden
        # the guesses answered racks mostly hidden many degrees off
        # (docs/experiments/solver-rules.md: hidden junctions)
        guessed = solve(kp, guesses=True)
        if guessed.ok:
            guessed.extra["guessed_points"] = guesses
            if "second_look" in result.extra:
                guessed.extra["second_look"] = result.extra["second_look"]
            return guessed, None
    return result, None


def _looks_again(keypoints_from, frame: Frame) -> Iterator:
    """``keypoints_from``'s further looks at a frame: ``looks_again`` (in order), or its
    one ``second_look``, or none."""
    more = getattr(keypoints_from, "looks_again", None)
    if more is not None:
        yield from more(frame)
        return
    look = getattr(keypoints_from, "second_look", None)
    if look is not None:
        yield look(frame)
