"""Keypoint refinement: a second stage that moves each keypoint onto its junction.

The pose model places the 10 keypoints from a 320-px view of the whole rack, and its
regression is coarse (a median of ~6.5 px on 640-px frames after our CPU training
budget).  The refiner looks again, at full resolution, at a small square patch around
each predicted point and regresses where in the patch the junction is:

    patch side S = PATCH_FRACTION x the rack box's larger side (image pixels),
    centred on the current estimate, resampled to PATCH_PX x PATCH_PX;
    output (10, 2) offsets in half-patch units (one per keypoint type; the row of the
    patch's own keypoint is used), so the new point = centre + offset x S / 2.

It runs ``iterations`` times (each pass re-centres the patch), batched over the 10
points, in ONNX Runtime (no torch at run time).  Training: ``vibrack.detect.refine_train``.

Mirror averaging (on by default): each patch is also refined mirrored left-right, as
the keypoint its mirror image shows (``rack.FLIP_IDX``, the pairing the training's
flips use), and the two offsets are averaged, the mirrored one with its x negated.
The part of the network's error that is not mirror symmetric cancels; a pose held
still had the same junction ~1 px off in every frame, which no temporal filter removes
(its gain and cost: docs/experiments/keypoint-refiner.md).

Stages (``RefinerCascade``): the shipped refiner is two networks of the same shape run
one after the other.  The coarse stage sees a patch of 0.32 x the box side and was
trained on errors like the pose model's (5 % of the box side); it leaves the visible
junctions ~0.85 px off (median) with a bias that is the same in every frame of a held
pose.  The fine stage sees half that patch (0.16: twice the resolution) and was trained
on errors like the coarse stage's (1 % Gaussian, 4 % disc).  Each file carries its
patch fraction in its ONNX metadata (``patch_fraction``; a file without it is a coarse
stage, 0.32), so a stage always gets the patches it was trained on.

Conventions: pixel coordinates as in RACK_GEOMETRY.md (origin at the centre of the
top-left pixel); keypoints (10, 3) x, y, confidence; the confidence is kept as the pose
model gave it (the refiner moves points, it does not vouch for them).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vibrack.detect.onnx_detector import DetectorError, RackDetection
from vibrack.detect.patches import (  # noqa: F401  (the refiner's names for them)
    MIN_CONFIDENCE,
    PATCH_FRACTION,
    PATCH_FRACTION_KEY,
    PATCH_PX,
    REFINER_THREADS,
    cut_patches,
    open_refiner_session,
    patch_side_px,
    to_blob,
)
from vibrack.detect.visibility import VisibilityStage, is_visibility_stage
from vibrack.rack import FLIP_IDX, NUM_KEYPOINTS

#: passes at run time (each re-centres the patches on the last estimate)
ITERATIONS = 1


class KeypointRefiner:
    """The refiner at run time (ONNX Runtime).

    Args:
        path: ``rack_refine.onnx`` (``vibrack train-refiner`` writes one).
        session: that file's session when the caller has opened it already.
        iterations: passes per frame.
        mirror: also refine each patch mirrored and average (see the module text).
        threads: ONNX Runtime intra-op threads, not spin-waiting (REFINER_THREADS).
    """

    def __init__(
        self,
        path: str | Path,
        iterations: int = ITERATIONS,
        threads: int = REFINER_THREADS,
        mirror: bool = True,
        session=None,
    ):
        path = Path(path)
        self.session = session or open_refiner_session(path, threads)
        inp, out = self.session.get_inputs()[0], self.session.get_outputs()[0]
        if inp.shape[1:] != [3, PATCH_PX, PATCH_PX] or out.shape[-1] != 2 * NUM_KEYPOINTS:
            raise DetectorError(
                "invalid_input",
                f"{path}: input {inp.shape} / output {out.shape} is not a keypoint refiner's "
                f"(n, 3, {PATCH_PX}, {PATCH_PX}) -> (n, {2 * NUM_KEYPOINTS})",
            )
        self.input_name = inp.name
        self.iterations = iterations
        self.mirror = mirror
        meta = self.session.get_modelmeta().custom_metadata_map
        self.patch_fraction = float(meta.get(PATCH_FRACTION_KEY, PATCH_FRACTION))
        if not 0.0 < self.patch_fraction <= 1.0:
            raise DetectorError(
                "invalid_input",
                f"{path}: patch_fraction {self.patch_fraction} in its metadata is not in (0, 1]",
            )
        self.name = path.name

    def offsets(self, patches_bgr: np.ndarray, kp_index: np.ndarray) -> np.ndarray:
        """(n, 2) offsets in half-patch units for patches of keypoints ``kp_index`` (n,)."""
        n = len(patches_bgr)
        kp_index = np.asarray(kp_index)
        if self.mirror:
            # one run over the patches and their mirror images (2n rows)
            patches_bgr = np.concatenate([patches_bgr, patches_bgr[:, :, ::-1]])
            kp_index = np.concatenate([kp_index, np.asarray(FLIP_IDX)[kp_index]])
        (pred,) = self.session.run(None, {self.input_name: to_blob(patches_bgr)})
        pred = pred.reshape(len(patches_bgr), NUM_KEYPOINTS, 2)[np.arange(len(kp_index)), kp_index]
        if not self.mirror:
            return pred
        mirrored = pred[n:] * np.array([-1.0, 1.0])  # back into the unmirrored patch
        return (pred[:n] + mirrored) / 2

    def refine(
        self, image_bgr: np.ndarray, keypoints: np.ndarray, box_xyxy: np.ndarray
    ) -> np.ndarray:
        """Refined keypoints (10, 3) (a copy; confidences unchanged) of one rack."""
        kp = keypoints.copy()
        idx = np.flatnonzero(kp[:, 2] >= MIN_CONFIDENCE)
        if len(idx) == 0:
            return kp
        side = patch_side_px(box_xyxy, self.patch_fraction)
        for _ in range(self.iterations):
            patches = cut_patches(image_bgr, kp[idx, :2], side)
            kp[idx, :2] += self.offsets(patches, idx) * side / 2
        return kp


class RefinerCascade:
    """Refiner stages run in order (coarse, then fine, then optionally the visibility
    stage), each on the last one's points; the same ``refine`` as one
    :class:`KeypointRefiner`.

    Args:
        paths: the stages' ONNX files, in order (at least one).
        mirror: mirror averaging in every stage.
        threads: each stage's ONNX Runtime intra-op threads (REFINER_THREADS).
    """

    def __init__(
        self,
        paths,
        mirror: bool = True,
        iterations: int = ITERATIONS,
        threads: int = REFINER_THREADS,
    ):
        paths = [Path(p) for p in paths]
        if not paths:
            raise DetectorError("invalid_input", "a refiner needs at least one stage file")
        # a visibility stage (detect/visibility.py) is known by its file's metadata
        self.stages = []
        for p in paths:
            session = open_refiner_session(p, threads)
            if is_visibility_stage(session):
                self.stages.append(VisibilityStage(p, session=session))
            else:
                self.stages.append(KeypointRefiner(p, iterations, mirror=mirror, session=session))

    @property
    def name(self) -> str:
        return " + ".join(stage.name for stage in self.stages)

    def refine(
        self,
        image_bgr: np.ndarray,
        keypoints: np.ndarray,
        box_xyxy: np.ndarray,
        stages: slice = slice(None),
    ) -> np.ndarray:
        """Refined keypoints (10, 3), every stage in turn (confidences unchanged);
        ``stages``: only those (a slice of the stages, in order)."""
        for stage in self.stages[stages]:
            keypoints = stage.refine(image_bgr, keypoints, box_xyxy)
        return keypoints


class RefinedRackDetector:
    """A detector (plain or tracked) followed by the refiner; same ``detect`` interface.

    ``stages_in_locate``: how many of the refiner's first stages run in :meth:`locate`
    (the stage the pipeline runs a frame ahead, ``vibrack.pipeline.prefetch``) rather than in
    :meth:`refine_located`; ``detect`` runs them all either way, in the same order, so
    the keypoints are the same.  Which split keeps both cores busy depends on the pose
    model's cost (``runtime.REFINER_STAGES_IN_LOCATE``).
    """

    def __init__(self, detector, refiner: RefinerCascade, stages_in_locate: int = 0):
        self.detector, self.refiner = detector, refiner
        self.stages_in_locate = stages_in_locate

    @property
    def size(self) -> int:
        """The pose model's input side (pixels)."""
        return self.detector.size

    @property
    def last_mode(self) -> str:
        return getattr(self.detector, "last_mode", "full") + "+refine"

    def reset(self) -> None:
        if hasattr(self.detector, "reset"):
            self.detector.reset()

    def detect(self, image_bgr: np.ndarray) -> RackDetection | None:
        return self.refine_located(image_bgr, self.locate(image_bgr))

    def locate(self, image_bgr: np.ndarray) -> RackDetection | None:
        """The inner detector's rack (the pose model's keypoints, refined by the first
        ``stages_in_locate`` refiner stages only): the first of ``detect``'s two stages,
        the one the track depends on (its boxes)."""
        det = self.detector.detect(image_bgr)
        if det is not None and self.stages_in_locate:
            ahead = slice(0, self.stages_in_locate)
            det.keypoints = self.refiner.refine(image_bgr, det.keypoints, det.box_xyxy, ahead)
        return det

    def refine_located(
        self, image_bgr: np.ndarray, det: RackDetection | None
    ) -> RackDetection | None:
        """``locate``'s rack with its keypoints refined by the remaining stages (in
        place), or None: the second stage, which needs nothing of the frames before (so
        it can run on one frame while the next is located: ``vibrack.pipeline.prefetch``)."""
        if det is not None:
            rest = slice(self.stages_in_locate, None)
            det.keypoints = self.refiner.refine(image_bgr, det.keypoints, det.box_xyxy, rest)
        return det

    def track_state(self):
        """The inner detector's ``TrackedRackDetector.track_state``, None without a track."""
        state = getattr(self.detector, "track_state", None)
        return None if state is None else state()

    def detect_mirrored(self, image_bgr: np.ndarray, state=None) -> RackDetection | None:
        """The inner detector's mirrored second look, refined (see
        :meth:`OnnxRackDetector.detect_mirrored`; ``state``: the frame's
        ``TrackState``, for a tracked detector)."""
        inner = self.detector.detect_mirrored
        det = inner(image_bgr) if state is None else inner(image_bgr, state=state)
        if det is not None:
            det.keypoints = self.refiner.refine(image_bgr, det.keypoints, det.box_xyxy)
        return det

    def detect_recropped(
        self, image_bgr: np.ndarray, crop_scale: float, mirrored: bool = False, state=None
    ) -> RackDetection | None:
        """The tracked detector's look through another crop (``TrackedRackDetector.
        detect_recropped``), refined; None when the inner detector has no track."""
        look = getattr(self.detector, "detect_recropped", None)
        det = None if look is None else look(image_bgr, crop_scale, mirrored, state)
        if det is not None:
            det.keypoints = self.refiner.refine(image_bgr, det.keypoints, det.box_xyxy)
        return det
