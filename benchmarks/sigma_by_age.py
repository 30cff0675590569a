"""How honest the estimator's ``angle_std_deg`` is by a frame's age in its camera's
sequence, on generated cab-camera sequences (``vibrack.geometry.sequences``).

    python benchmarks/sigma_by_age.py [--noise 3] [--seed 72000] [--sequences 24]
        [--frames 120] [--set mount_rate_m_s=0.4 ...] [--outliers 0.02]

A well-calibrated 1-sigma leaves 31.7 % of answers beyond 1 sigma, 4.6 % beyond 2 and
0.27 % beyond 3. Rows: a camera's start-up frames (the first
``SolverConfig.known_after_frames``) as first answered, the same frames answered again
once the camera is known (``AngleEstimator.start_up_revisions``), frames 8-29 (the
first vibration cycle's hold) and frames 30 on.  ``--set`` overrides
``SolverConfig`` fields (the study's alternatives); the default seeds are the
estimator's tuning seeds.
"""

from __future__ import annotations

import argparse

import numpy as np

from vibrack.angles import rack_angle_error_deg
from vibrack.geometry import AngleEstimator
from vibrack.geometry.sequences import SequenceSpec, generic_sequence
from vibrack.geometry.solver_config import SolverConfig, config_from_assignments


def answers(spec: SequenceSpec, config: SolverConfig, seeds: range, frames: int) -> list:
    """[(revised?, frame index, error deg, sigma deg)] of every answered frame (a
    refused frame is not listed: frames x seeds less the first answers is refusals)."""
    rows = []
    for seed in seeds:
        _, seq = generic_sequence(np.random.default_rng(seed), frames, spec, sequence="c")
        est = AngleEstimator("robust", config=config)
        index_of = {}
        for i, fr in enumerate(seq):
            r = est.solve(fr.obs)
            index_of[fr.obs.t] = (i, fr.angle_deg)
            if r.ok:
                rows.append(
                    (False, i, rack_angle_error_deg(r.angle_deg, fr.angle_deg), r.angle_std_deg)
                )
            for rv in est.start_up_revisions(fr.obs.sequence):
                j, truth = index_of[rv.t]
                if rv.ok:
                    rows.append(
                        (True, j, rack_angle_error_deg(rv.angle_deg, truth), rv.angle_std_deg)
                    )
    return rows


def by_age(rows: list, known_after: int) -> list[dict]:
    """One dict per age bucket: n, shares beyond 1/2/3 sigma (%), confident far answers."""
    A = np.array(rows, float).reshape(-1, 4)
    revised, i, e, s = A[:, 0] > 0, A[:, 1], np.abs(A[:, 2]), A[:, 3]
    buckets = [
        (f"start-up (frames 0-{known_after - 1}), first answer", ~revised & (i < known_after)),
        ("start-up, answered again", revised),
        (f"frames {known_after}-29", ~revised & (i >= known_after) & (i < 30)),
        ("frames 30 on", ~revised & (i >= 30)),
    ]
    out = []
    for name, sel in buckets:
        z = e[sel] / s[sel]
        out.append({
            "frames": name, "n": int(sel.sum()),
            **{f"beyond_{k}sigma_pct": 100.0 * float(np.mean(z > k)) if sel.any() else float("nan") for k in (1, 2, 3)},
            "far_confident": int(np.sum((e[sel] > 10) & (s[sel] < 5))),
            "sigma_median_deg": float(np.median(s[sel])) if sel.any() else float("nan"),
        })  # fmt: skip
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--noise", type=float, default=3.0, help="keypoint noise, px")
    ap.add_argument("--outliers", type=float, default=0.02, help="share of gross outliers")
    ap.add_argument("--seed", type=int, default=72_000)
    ap.add_argument("--sequences", type=int, default=24)
    ap.add_argument("--frames", type=int, default=120)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    a = ap.parse_args()
    try:
        config = config_from_assignments(a.set)
    except ValueError as err:
        ap.error(str(err))
    spec = SequenceSpec(noise_px=a.noise, outlier_rate=a.outliers)
    rows = answers(spec, config, range(a.seed, a.seed + a.sequences), a.frames)
    overrides = ", ".join(a.set) or "defaults"
    print(f"{a.noise:g} px, {100 * a.outliers:g} % outliers, seeds {a.seed}+ x {a.sequences}, "
          f"{a.frames} frames; solver config: {overrides}\n")  # fmt: skip
    live = np.array([(e, s) for revised, _, e, s in rows if not revised]).reshape(-1, 2)
    e, s = np.abs(live[:, 0]), live[:, 1]
    n_frames = a.sequences * a.frames
    print(f"first answers: mean {e.mean():.2f}°, max {e.max():.2f}°, refused "
          f"{100 * (1 - len(live) / n_frames):.2f} %, beyond 3σ {100 * np.mean(e > 3 * s):.2f} %, "
          f"> 10° with σ < 5°: {int(np.sum((e > 10) & (s < 5)))}\n")  # fmt: skip
    print(
        "| frames | n | beyond 1σ % (31.7) | beyond 2σ % (4.6) | beyond 3σ % (0.27) | > 10° with σ < 5° | median σ ° |"
    )
    print("|---|---|---|---|---|---|---|")
    for r in by_age(rows, config.known_after_frames):
        print(f"| {r['frames']} | {r['n']} | {r['beyond_1sigma_pct']:.1f} | {r['beyond_2sigma_pct']:.1f} "
              f"| {r['beyond_3sigma_pct']:.2f} | {r['far_confident']} | {r['sigma_median_deg']:.2f} |")  # fmt: skip


if __name__ == "__main__":
    from results import recorded

    with recorded("sigma_by_age"):
        main()
