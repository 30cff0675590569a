"""A sequence estimator fed a generated sequence: the state the unit tests inspect."""

import contextlib

import numpy as np

from vibrack.errors import GeometryDegenerate
from vibrack.geometry.estimator import SequenceEstimator
from vibrack.geometry.sequences import SequenceSpec, generic_sequence


def fed_estimator(seed: int, frames: int, spec: SequenceSpec) -> SequenceEstimator:
    """The estimator after every frame of seed's sequence (refused frames skipped, as
    the estimator leaves its state)."""
    _, seq = generic_sequence(np.random.default_rng(seed), frames, spec, sequence="c")
    est = SequenceEstimator()
    for fr in seq:
        with contextlib.suppress(GeometryDegenerate):
            est.step(fr.obs)
    return est
