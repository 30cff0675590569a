"""The sequence estimator against the information in its data: each generated frame's
live error beside the causal Cramér–Rao bound on its angle
(``vibrack.evaluate.information_bound``), on the rows of ``bench_sequences.py``
(1 / 2 / 3 px keypoint noise, 2 % outliers, no placement given, seeds 71 000+).

    python benchmarks/bench_information_bound.py [--sequences 12] [--frames 120] [--seed S]
        [--set FIELD=VALUE ...] [--trace SEED --noise PX]

Columns: the estimator's live mean error and that of an estimator achieving the bound
(sqrt(2/pi) times its 1-sigma) knowing the holds (``"holds"``: which frames share the
angle and the mount, not the turns' sizes), over all frames and over those after a
camera's start-up (``SolverConfig.known_after_frames``); their ratio; and the share of
answers whose stated sigma is below the bound of an estimator that knows every step
(``"motion"``: over-confident by construction).  A mean target below the bound column
cannot be met by any estimator on these frames.  Below the table, each row's three
sequences furthest above their bound (live mean against the bound's, in degrees).
``--set`` overrides a ``SolverConfig`` field of the estimator (the bound keeps the
default priors); ``--trace`` prints one sequence frame by frame instead.
"""

from __future__ import annotations

import argparse
import os
import platform

import numpy as np

from vibrack.angles import rack_angle_error_deg
from vibrack.evaluate.information_bound import MEAN_ABS_PER_SIGMA, causal_theta_bound_deg
from vibrack.geometry import AngleEstimator
from vibrack.geometry.sequences import SequenceSpec, generic_sequence
from vibrack.geometry.solver_config import (
    DEFAULT_SOLVER_CONFIG,
    SolverConfig,
    config_from_assignments,
)

SEED = 71_000  # as bench_sequences.py: no solver choice was made on these


def run_row(
    spec: SequenceSpec, sequences: int, frames: int, seed: int, config: SolverConfig
) -> dict:
    """One noise level: per frame the live error, stated sigma and both bounds."""
    err, sigma, holds, motion, age, ratios = [], [], [], [], [], []
    for k in range(sequences):
        rig, seq = generic_sequence(np.random.default_rng(seed + k), frames, spec, sequence=f"c{k}")
        est = AngleEstimator("robust", config=config)
        for i, fr in enumerate(seq):
            r = est.solve(fr.obs)
            err.append(abs(rack_angle_error_deg(r.angle_deg, fr.angle_deg)) if r.ok else np.nan)
            sigma.append(r.angle_std_deg if r.ok and r.angle_std_deg is not None else np.nan)
            age.append(i)
        h = causal_theta_bound_deg(rig, seq, spec.noise_px, "holds")
        holds += list(h)
        motion += list(causal_theta_bound_deg(rig, seq, spec.noise_px, "motion"))
        e = np.asarray(err[-len(seq) :])
        mine, its = float(np.nanmean(e)), float(MEAN_ABS_PER_SIGMA * np.mean(h[~np.isnan(e)]))
        ratios.append((mine / its, seed + k, mine, its))
    err, sigma, holds, motion, age = map(np.asarray, (err, sigma, holds, motion, age))
    answered = ~np.isnan(err)
    settled = age >= DEFAULT_SOLVER_CONFIG.known_after_frames
    bound_mean = MEAN_ABS_PER_SIGMA * holds[answered]
    return {
        "frames": len(err),
        "mean": float(np.mean(err[answered])),
        "bound_mean": float(np.mean(bound_mean)),
        "settled_mean": float(np.mean(err[answered & settled])),
        "settled_bound_mean": float(MEAN_ABS_PER_SIGMA * np.mean(holds[answered & settled])),
        "all_frames_bound_mean": float(MEAN_ABS_PER_SIGMA * np.mean(holds)),
        "below_motion_bound_pct": 100.0 * float(np.mean(sigma[answered] < motion[answered])),
        "worst": sorted(ratios, reverse=True)[:3],
    }


def trace(seed: int, noise_px: float, frames: int, config: SolverConfig) -> None:
    """One generated sequence frame by frame: truth, live error and sigma, both bounds."""
    spec = SequenceSpec(noise_px=noise_px, outlier_rate=0.02)
    rig, seq = generic_sequence(np.random.default_rng(seed), frames, spec, sequence="c")
    holds = causal_theta_bound_deg(rig, seq, noise_px, "holds")
    motion = causal_theta_bound_deg(rig, seq, noise_px, "motion")
    est = AngleEstimator("robust", config=config)
    print(f"seed {seed}, {noise_px:g} px: {rig.W} x {rig.H}, f {rig.camera.focal_px:.0f} px\n")
    print("| frame | t s | truth ° | error ° | σ ° | bound, holds ° | bound, all motion ° |")
    print("|---|---|---|---|---|---|---|")
    for i, fr in enumerate(seq):
        r = est.solve(fr.obs)
        e = f"{rack_angle_error_deg(r.angle_deg, fr.angle_deg):+.2f}" if r.ok else r.reason
        s = f"{r.angle_std_deg:.2f}" if r.ok and r.angle_std_deg is not None else "-"
        print(
            f"| {i} | {fr.obs.t:.1f} | {fr.angle_deg:.1f} | {e} | {s} | {holds[i]:.2f} | {motion[i]:.2f} |"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sequences", type=int, default=12)
    ap.add_argument("--frames", type=int, default=120)
    ap.add_argument("--seed", type=int, default=SEED, help="first seed (72000: the tuning set)")
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                    help="override a SolverConfig field of the estimator")  # fmt: skip
    ap.add_argument("--trace", type=int, metavar="SEED", help="one sequence, frame by frame")
    ap.add_argument("--noise", type=float, default=3.0, help="the trace's keypoint noise (px)")
    a = ap.parse_args()
    try:
        config = config_from_assignments(a.set)
    except ValueError as err:
        ap.error(str(err))
    if a.trace is not None:
        trace(a.trace, a.noise, a.frames, config)
        return
    print(f"solver config overrides: {', '.join(a.set) or 'none'}")
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores; {a.sequences} sequences x "
          f"{a.frames} frames a row, seeds {a.seed}+\n")  # fmt: skip
    print("| keypoints | frames | live mean ° | bound ° | ratio | after start-up ° | its bound ° "
          "| bound, every frame ° | σ below the all-motion bound % |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|")
    worst = []
    for noise in (1.0, 2.0, 3.0):
        spec = SequenceSpec(noise_px=noise, outlier_rate=0.02)
        r = run_row(spec, a.sequences, a.frames, a.seed, config)
        worst.append((noise, r["worst"]))
        print(f"| {noise:.0f} px, 2 % outliers | {r['frames']} | {r['mean']:.2f} | {r['bound_mean']:.2f} "
              f"| {r['mean'] / r['bound_mean']:.2f} | {r['settled_mean']:.2f} | {r['settled_bound_mean']:.2f} "
              f"| {r['all_frames_bound_mean']:.2f} | {r['below_motion_bound_pct']:.1f} |")  # fmt: skip
    print("\nfurthest above the bound (seed: live mean / bound mean, deg)")
    for noise, rows in worst:
        items = ", ".join(f"{seed}: {mine:.2f} / {its:.2f}" for _, seed, mine, its in rows)
        print(f"  {noise:.0f} px: {items}")


if __name__ == "__main__":
    from results import recorded

    with recorded("bench_information_bound"):
        main()
