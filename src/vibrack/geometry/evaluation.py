"""Scoring angle solvers against ground truth (shared by the benchmark, demo, tests).

Convention: errors are |wrap(estimate - truth)| in degrees; a failed frame counts
in the failure rate and not in the error statistics (as in the paper's Table 1).
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from vibrack.angles import rack_angle_error_deg
from vibrack.geometry.camera import CameraPlacement
from vibrack.geometry.result import AngleResult
from vibrack.geometry.solvers import AngleEstimator
from vibrack.geometry.synthetic import SyntheticFrame


@dataclass
class MethodScore:
    """Per-frame errors of one method on a set of frames."""

    errors_deg: np.ndarray
    failures: Counter = field(default_factory=Counter)
    seconds: float = 0.0
    results: list[AngleResult] = field(default_factory=list)

    @property
    def frames(self) -> int:
        return len(self.errors_deg) + sum(self.failures.values())

    @property
    def failure_rate(self) -> float:
        return sum(self.failures.values()) / max(self.frames, 1)

    def summary(self) -> dict[str, float]:
        e = self.errors_deg
        stat = (lambda fn: float(fn(e))) if len(e) else (lambda fn: float("nan"))
        return {
            "frames": self.frames,
            "mean_deg": stat(np.mean),
            "median_deg": stat(np.median),
            "p95_deg": stat(lambda x: np.percentile(x, 95)),
            "max_deg": stat(np.max),
            "failure_rate": self.failure_rate,
            "ms_per_frame": 1e3 * self.seconds / max(self.frames, 1),
        }


def score_method(
    sequences: Sequence[Sequence[SyntheticFrame]],
    method: str,
    keep_results: bool = False,
    placements: Sequence[CameraPlacement | None] | None = None,
) -> MethodScore:
    """Run ``method`` over each sequence with a fresh estimator and score every frame.

    Frames keep their ``sequence`` key (a cab sequence is fused; an isolated frame,
    key None, is solved alone).  ``placements``: one measured camera placement per
    sequence (or None), given to the robust solver.
    """
    errors: list[float] = []
    failures: Counter = Counter()
    results: list[AngleResult] = []
    elapsed = 0.0
    for i, frames in enumerate(sequences):
        est = AngleEstimator(method, placement=placements[i] if placements else None)
        for fr in frames:
            t0 = time.perf_counter()
            res = est.solve(fr.obs)
            elapsed += time.perf_counter() - t0
            if res.ok:
                errors.append(abs(float(rack_angle_error_deg(res.angle_deg, fr.angle_deg))))
            else:
                failures[res.reason] += 1
            if keep_results:
                results.append(res)
    return MethodScore(np.array(errors), failures, elapsed, results)
