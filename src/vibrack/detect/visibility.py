"""Keypoint visibility: a last detector stage that says which junctions are seen.

The pose model's keypoint confidence does not tell a hidden junction from a visible
one (it was trained to say "labelled", and occluded points are labelled), so a rack
mostly hidden behind the machine or a passer-by came out with every point sure and the
solver answered the guesses.  This stage cuts a patch around each refined point, as the
fine refiner stage does (``PATCH_FRACTION`` x the rack box's larger side, resampled to
64 x 64), and a network of the refiner's shape gives one logit per keypoint type (the
row of the patch's own keypoint is used): p = sigmoid(logit) that the junction is seen.

It runs as the refiner cascade's last stage (``RefinerCascade``: a stage file whose
ONNX metadata says ``stage: visibility``), with the refiner's interface: the keypoints
come back where they were, each confidence multiplied by p (at least
``MIN_VISIBLE_PROB``), so the solver weighs a point by how sure the detector is that it
is there and seen, and leaves out a point called hidden (below the pipeline's threshold,
``looks.MIN_KEYPOINT_CONF``) except where guesses are taken (``looks.
guessed_point_weights``: a camera's start-up, the paper's recipe).  Training:
``vibrack.detect.visibility_train``; measured in docs/experiments/keypoint-refiner.md.

Conventions: keypoints (10, 3) x, y, confidence, pixel coordinates as in
RACK_GEOMETRY.md; a point already below the refiner's ``MIN_CONFIDENCE`` is left as it is.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vibrack.detect.onnx_detector import DetectorError, open_session
from vibrack.detect.patches import (
    MIN_CONFIDENCE,
    PATCH_FRACTION_KEY,
    REFINER_THREADS,
    cut_patches,
    patch_side_px,
    to_blob,
)
from vibrack.rack import NUM_KEYPOINTS

#: the metadata key and value that mark a visibility stage's ONNX file
STAGE_KEY, VISIBILITY_STAGE = "stage", "visibility"
#: the least p a point's confidence is multiplied by: a point called hidden keeps 1 % of
#: its confidence, below the pipeline's threshold (left out of the fit) but above
#: ``looks.MIN_PLACED_CONF``, so it is still known as placed where guesses are taken
MIN_VISIBLE_PROB = 0.01


def is_visibility_stage(session) -> bool:
    """True when an ONNX Runtime session's model says it is a visibility stage."""
    meta = session.get_modelmeta().custom_metadata_map
    return meta.get(STAGE_KEY) == VISIBILITY_STAGE


class VisibilityStage:
    """The visibility stage at run time (ONNX Runtime, threads that sleep between runs,
    as the refiner's).

    Args:
        path: an ONNX file written by ``train_visibility``.
        threads: ONNX Runtime intra-op threads (``refine.REFINER_THREADS``).
        session: that file's session when the caller has opened it already.
    """

    def __init__(self, path: str | Path, threads: int = REFINER_THREADS, session=None):
        path = Path(path)
        if session is None:
            if not path.is_file():
                raise DetectorError(
                    "invalid_input",
                    f"{path}: no such visibility stage "
                    "(train one with vibrack train-refiner --stage visibility)",
                )
            session = open_session(path, threads, spinning=False)
        inp, out = session.get_inputs()[0], session.get_outputs()[0]
        if not is_visibility_stage(session) or out.shape[-1] != NUM_KEYPOINTS:
            raise DetectorError(
                "invalid_input",
                f"{path}: output {out.shape} is not a visibility stage's (n, {NUM_KEYPOINTS})",
            )
        self.session, self.input_name, self.name = session, inp.name, path.name
        meta = session.get_modelmeta().custom_metadata_map
        self.patch_fraction = float(meta.get(PATCH_FRACTION_KEY, 0.16))

    def visible_prob(
        self, image_bgr: np.ndarray, keypoints: np.ndarray, box_xyxy: np.ndarray
    ) -> np.ndarray:
        """(10,) p that each keypoint's junction is seen (NaN for a point left alone)."""
        p = np.full(NUM_KEYPOINTS, np.nan)
        idx = np.flatnonzero(keypoints[:, 2] >= MIN_CONFIDENCE)
        if len(idx) == 0:
            return p
        side = patch_side_px(box_xyxy, self.patch_fraction)
        patches = cut_patches(image_bgr, keypoints[idx, :2], side)
        (logit,) = self.session.run(None, {self.input_name: to_blob(patches)})
        logit = np.asarray(logit).reshape(len(idx), NUM_KEYPOINTS)[np.arange(len(idx)), idx]
        p[idx] = 1.0 / (1.0 + np.exp(-logit))
        return p

    def refine(
        self, image_bgr: np.ndarray, keypoints: np.ndarray, box_xyxy: np.ndarray
    ) -> np.ndarray:
        """The keypoints (10, 3) (a copy), each confidence times max(p, MIN_VISIBLE_PROB)."""
        kp = keypoints.copy()
        p = self.visible_prob(image_bgr, kp, box_xyxy)
        judged = np.isfinite(p)
        kp[judged, 2] *= np.maximum(p[judged], MIN_VISIBLE_PROB)
        return kp
