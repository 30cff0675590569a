"""Does a change to the sequence estimator keep its answers?  Save every live answer
(θ and σ, or the refusal) on generated sequences with one version, compare with
another:

    PYTHONPATH=OLD/src python benchmarks/compare_answers.py save answers.npz
    python benchmarks/compare_answers.py compare answers.npz

Sequences: seeds 71 000+ (``vibrack.geometry.sequences``), 1 and 3 px keypoint noise,
2 % outliers, ``--sequences`` of ``--frames`` each, no placement.  ``compare`` prints
the largest differences of θ and σ (deg) and the frames refused by one version only.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from vibrack.geometry import AngleEstimator
from vibrack.geometry.sequences import SequenceSpec, generic_sequence

SEED = 71_000


def answers(sequences: int, frames: int) -> np.ndarray:
    """(n, 2) θ and σ (deg) of every live answer, NaN for a refused frame."""
    out = []
    for noise in (1.0, 3.0):
        spec = SequenceSpec(noise_px=noise, outlier_rate=0.02)
        for k in range(sequences):
            _, seq = generic_sequence(np.random.default_rng(SEED + k), frames, spec, sequence="c")
            est = AngleEstimator("robust")
            for fr in seq:
                r = est.solve(fr.obs)
                est.start_up_revisions(fr.obs.sequence)
                out.append([r.angle_deg, r.angle_std_deg] if r.ok else [np.nan, np.nan])
    return np.array(out, float)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mode", choices=("save", "compare"))
    ap.add_argument("file", type=Path)
    ap.add_argument("--sequences", type=int, default=3)
    ap.add_argument("--frames", type=int, default=60)
    a = ap.parse_args()
    now = answers(a.sequences, a.frames)
    if a.mode == "save":
        np.savez(a.file, answers=now)
        print(f"saved {len(now)} answers ({int(np.isnan(now[:, 0]).sum())} refused) to {a.file}")
        return
    then = np.load(a.file)["answers"]
    if then.shape != now.shape:
        raise SystemExit(f"error: {a.file} holds {len(then)} frames, this run {len(now)}")
    both = ~np.isnan(now[:, 0]) & ~np.isnan(then[:, 0])
    one_only = int(np.sum(np.isnan(now[:, 0]) != np.isnan(then[:, 0])))
    d = np.abs(now[both] - then[both])
    print("| frames | answered by both | refused by one only | max Δθ ° | max Δσ ° |")
    print("|---|---|---|---|---|")
    print(
        f"| {len(now)} | {int(both.sum())} | {one_only} | {d[:, 0].max():.1e} | {d[:, 1].max():.1e} |"
    )


if __name__ == "__main__":
    from results import recorded

    with recorded("compare_answers"):
        main()
