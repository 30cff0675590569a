"""The sequence estimator on generated cab-camera sequences (``vibrack.geometry.sequences``,
independent of the simulator), measured on seeds no choice was made on (the defaults of
``SolverConfig`` were chosen on seeds 72 000+; ``--seed`` runs others).

    python benchmarks/bench_sequences.py [--sequences 12] [--frames 120] [--seed S]
        [--rows all|plain|lens|arm] [--set FIELD=VALUE ...]

``--set`` overrides a ``SolverConfig`` field (a number) for every row, ``--rows`` runs a
group of rows only: how a default was chosen on the tuning seeds (``--seed 72000``).

Rows: 1 / 2 / 3 px keypoint noise with 2 % gross outliers and 10 % of frames missing a
point or two, camera left or right of the arm, 40-95 deg field of view, no placement
given; then a wide lens (k1 = -0.25, 40-70 deg, so the lens does not fold) at 2 px, its
calibration not given and given; then the arm's inclinometers given with each frame
(``RackObservation.arm_m``, 1 cm error) at 1 / 2 / 3 px, and at 2 px with readings 5 %
short (a machine geometry fitted wrong) and taken 0.1 s before their frames. "beyond 3 sigma": answers off by more than three times
their stated ``angle_std_deg``; "> 10 deg, sigma < 5": confident answers far off, and
in brackets how many a calibrated Gaussian sigma would give by chance (the sum over
those answers of P(|z| > 10 / sigma): at 3 px a few hundred answers have sigma between
3.3 and 5 deg, so a few are 10 deg off with no fault of sigma);
"ms": the solver's median CPU milliseconds per frame once the camera is known, and over
a camera's start-up frames (``SolverConfig.known_after_frames``), apart.  Two tables:
each frame's first answer (live, as a terminal answers), and with a camera's start-up
frames answered again once it is known (``AngleEstimator.start_up_revisions``, as
``vibrack estimate`` and ``evaluate`` answer them).
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np
from scipy.stats import norm

from vibrack.angles import rack_angle_error_deg
from vibrack.calibration import CameraCalibration, Lens
from vibrack.geometry import AngleEstimator
from vibrack.geometry.sequences import SequenceSpec, generic_sequence
from vibrack.geometry.solver_config import (
    DEFAULT_SOLVER_CONFIG,
    SolverConfig,
    config_from_assignments,
)

SEED = 71_000  # fresh: no solver choice was made on these


def run_level(
    spec: SequenceSpec,
    sequences: int,
    frames: int,
    calibrated: bool = False,
    seed: int = SEED,
    config: SolverConfig = DEFAULT_SOLVER_CONFIG,
) -> tuple[dict, dict]:
    """(live, revised) figures of one row: each frame's first answer, as a terminal
    gives it, and with a camera's start-up frames answered again once it is known
    (``AngleEstimator.start_up_revisions``), as ``vibrack estimate`` gives them."""
    live, revised, truths = [], [], []
    settled_ms, start_ms = [], []
    for k in range(sequences):
        rig, seq = generic_sequence(np.random.default_rng(seed + k), frames, spec, sequence=f"c{k}")
        cal = CameraCalibration(rig.W, rig.H, rig.camera.K, spec.lens) if calibrated else None
        est = AngleEstimator("robust", calibration=cal, config=config)
        first = len(live)
        index_of = {fr.obs.t: first + i for i, fr in enumerate(seq)}
        for i, fr in enumerate(seq):
            t0 = time.process_time()
            r = est.solve(fr.obs)
            again = est.start_up_revisions(fr.obs.sequence)
            ms = 1000.0 * (time.process_time() - t0)
            (start_ms if i < DEFAULT_SOLVER_CONFIG.known_after_frames else settled_ms).append(ms)
            live.append(r)
            revised.append(r)
            truths.append(fr.angle_deg)
            for rv in again:
                revised[index_of[rv.t]] = rv
    timing = {"ms_median": float(np.median(settled_ms)),
              "ms_start_up_median": float(np.median(start_ms))}  # fmt: skip
    return _figures(live, truths) | timing, _figures(revised, truths) | timing


def _figures(results: list, truths: list) -> dict:
    """mean, max, refusals, answers beyond 3 sigma and confident far answers."""
    ok = [(r, t) for r, t in zip(results, truths, strict=True) if r.ok]
    e = np.array([abs(rack_angle_error_deg(r.angle_deg, t)) for r, t in ok])
    s = np.array([r.angle_std_deg if r.angle_std_deg is not None else np.nan for r, _ in ok])
    return {
        "mean": float(e.mean()) if len(e) else float("nan"),
        "max": float(e.max()) if len(e) else float("nan"),
        "refused_pct": 100.0 * (len(results) - len(ok)) / max(len(results), 1),
        "beyond_3sigma_pct": 100.0 * float(np.mean(e > 3 * s)) if len(e) else float("nan"),
        "far_confident": int(np.sum((e > 10) & (s < 5))),
        # what a calibrated Gaussian sigma gives by chance: sum of P(|z| > 10 / sigma)
        "far_confident_expected": float(np.sum(2 * norm.sf(10 / s[s < 5]))) if len(s) else 0.0,
        "frames": len(results),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sequences", type=int, default=12)
    ap.add_argument("--frames", type=int, default=120)
    ap.add_argument("--seed", type=int, default=SEED, help="first seed (72000: the tuning set)")
    ap.add_argument("--rows", choices=("all", "plain", "lens", "arm"), default="all")
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                    help="override a SolverConfig field for every row")  # fmt: skip
    a = ap.parse_args()
    try:
        config = config_from_assignments(a.set)
    except ValueError as err:
        ap.error(str(err))
    groups = []
    for noise in (1.0, 2.0, 3.0):
        spec = SequenceSpec(noise_px=noise, outlier_rate=0.02)
        groups.append(("plain", f"{noise:.0f} px, 2 % outliers", spec, False))
    lens = SequenceSpec(noise_px=2.0, outlier_rate=0.02, lens=Lens(k1=-0.25), fovy_deg=(40.0, 70.0))
    plain = SequenceSpec(noise_px=2.0, outlier_rate=0.02, fovy_deg=(40.0, 70.0))
    groups.append(("lens", "2 px, 40-70 deg, no lens", plain, False))
    groups.append(("lens", "2 px, 40-70 deg, lens k1 = -0.25, calibration not given", lens, False))
    groups.append(("lens", "2 px, 40-70 deg, lens k1 = -0.25, calibration given", lens, True))
    for noise in (1.0, 2.0, 3.0):
        spec = SequenceSpec(noise_px=noise, outlier_rate=0.02, arm_sigma_m=0.01)
        groups.append(
            ("arm", f"{noise:.0f} px, 2 % outliers, the arm's inclinometers", spec, False)
        )
    short = SequenceSpec(noise_px=2.0, outlier_rate=0.02, arm_sigma_m=0.01, arm_gain=0.95)
    groups.append(("arm", "2 px, 2 % outliers, the arm's readings 5 % short", short, False))
    late = SequenceSpec(noise_px=2.0, outlier_rate=0.02, arm_sigma_m=0.01, arm_lag_s=0.1)
    groups.append(("arm", "2 px, 2 % outliers, the arm's readings 0.1 s late", late, False))
    rows = [row[1:] for row in groups if a.rows in ("all", row[0])]
    measured = [
        (name, *run_level(spec, a.sequences, a.frames, cal, a.seed, config))
        for name, spec, cal in rows
    ]
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores; {a.sequences} sequences x {a.frames} frames a row, seeds {a.seed}+"
    )
    print(f"solver config overrides: {', '.join(a.set) or 'none'}\n")
    for title, k in (("live: each frame's first answer (a terminal)", 1),
                     ("start-up frames answered again once the camera is known (vibrack estimate)", 2)):  # fmt: skip
        print(f"{title}\n")
        print(
            "| keypoints | frames | mean ° | max ° | refused % | beyond 3σ % | > 10° with σ < 5° (a calibrated σ's chance) | ms (start-up) |"
        )
        print("|---|---|---|---|---|---|---|---|")
        for row in measured:
            name, r = row[0], row[k]
            print(f"| {name} | {r['frames']} | {r['mean']:.2f} | {r['max']:.2f} | {r['refused_pct']:.1f} "
                  f"| {r['beyond_3sigma_pct']:.1f} | {r['far_confident']} ({r['far_confident_expected']:.1f}) "
                  f"| {r['ms_median']:.1f} ({r['ms_start_up_median']:.1f}) |")  # fmt: skip
        print()


if __name__ == "__main__":
    from results import recorded

    with recorded("bench_sequences"):
        main()
