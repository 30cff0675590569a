"""Geometry benchmark: paper recipe vs robust method, per noise level; filters; speed.

Generates its own seeded synthetic rack observations (vibrack.geometry.synthetic):
random cameras and viewpoints for single frames, and cab-camera sequences with the
mount moving in the arm plane.  Prints markdown tables (the README carries the latest).

    python benchmarks/bench_geometry.py            # full run (~10 min on 2 cores)
    python benchmarks/bench_geometry.py --quick    # a smaller run (~1 min)
"""

from __future__ import annotations

import argparse
import contextlib
import os
import platform
import time

import numpy as np

from vibrack.angles import rack_angle_error_deg
from vibrack.camera import PLACEMENT_TOLERANCE_M, CameraPlacement
from vibrack.errors import GeometryDegenerate
from vibrack.geometry.estimator import SequenceEstimator
from vibrack.geometry.evaluation import score_method
from vibrack.geometry.robust_method import solve_single_frame
from vibrack.geometry.synthetic import CabRig, cab_sequence, random_view
from vibrack.track import FILTERS, per_second_mean

NOISE_LEVELS_PX = (0.0, 0.5, 1.0, 2.0, 3.0)


def accuracy_table(n_views: int, n_seq: int, seq_len: int, seed: int) -> str:
    rows = [
        "| regime | noise px | method | mean ° | median ° | p95 ° | max ° | failures |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for noise in NOISE_LEVELS_PX:
        rng = np.random.default_rng([seed, int(noise * 10), 1])
        views = [[random_view(rng, noise)] for _ in range(n_views)]
        rng = np.random.default_rng([seed, int(noise * 10), 2])
        rigs = []
        seqs = []
        for i in range(n_seq):
            rigs.append(CabRig.random(rng))  # the same draws cab_sequence would make
            seqs.append(cab_sequence(rng, seq_len, noise, rig=rigs[-1], sequence=f"cab{i}"))
        # the camera's offset from the arm as taped at installation: true + 5 cm 1-sigma
        tape = np.random.default_rng([seed, int(noise * 10), 3])
        placed = [
            CameraPlacement(float(r.position[1] + tape.normal(0.0, PLACEMENT_TOLERANCE_M)))
            for r in rigs
        ]
        runs = [("single frame", views, m, None) for m in ("paper", "robust")]
        runs += [("cab sequence", seqs, m, None) for m in ("paper", "robust")]
        runs.append(("cab sequence", seqs, "robust + placement", placed))
        for regime, data, method, placements in runs:
            s = score_method(data, method.split()[0], placements=placements).summary()
            stats = " | ".join(
                f"{s[k]:.2f}" for k in ("mean_deg", "median_deg", "p95_deg", "max_deg")
            )
            rows.append(
                f"| {regime} | {noise:g} | {method} | {stats} | {100 * s['failure_rate']:.1f} % |"
            )
    return "\n".join(rows)


def filter_table(n_seq: int, seq_len: int, seed: int, noise: float = 2.0) -> str:
    """Robust per-frame answers of cab sequences at 4 fps (the site rate), raw and
    smoothed by each filter: error per frame, and error of the per-second mean (the
    paper's rule) of those frames against the true per-second mean; all seconds and
    the seconds during which the rack held still.  The first 30 s (camera warm-up)
    are left out."""
    rng = np.random.default_rng([seed, 99])
    variants = ["raw", *FILTERS]
    frame_err = {k: [] for k in variants}
    sec_err = {k: [] for k in variants}
    hold_err = {k: [] for k in variants}
    for i in range(n_seq):
        frames = cab_sequence(rng, seq_len, noise, fps=4.0, sequence=f"f{i}")
        solver = SequenceEstimator()
        t = np.array([fr.obs.t for fr in frames])
        truth = np.array([fr.angle_deg for fr in frames])
        est: list[float | None] = []
        for fr in frames:
            try:
                est.append(solver.step(fr.obs).rack_angle_deg)
            except GeometryDegenerate:  # a refused frame is a gap in the series
                est.append(None)
        sec_true = {s.second: s for s in per_second_mean(t, truth)}
        for kind in variants:
            f = FILTERS[kind]() if kind != "raw" else None
            out = [f.update(tk, ek) if f else ek for tk, ek in zip(t, est, strict=True)]
            keep = t >= 30.0
            frame_err[kind] += [
                abs(float(rack_angle_error_deg(o, tr)))
                for o, tr, k in zip(out, truth, keep, strict=True)
                if k and o is not None
            ]
            for s in per_second_mean(t, out):
                if s.second < 30 or not s.frames:
                    continue
                e = abs(float(rack_angle_error_deg(s.angle_deg, sec_true[s.second].angle_deg)))
                sec_err[kind].append(e)
                if sec_true[s.second].resultant > 0.9999:  # the rack held still
                    hold_err[kind].append(e)
    rows = [
        "| frames | mean ° per frame | per-second mean: mean ° | holds: mean ° | holds: max ° |",
        "|---|---|---|---|---|",
    ]
    for kind in variants:
        fe, se, he = (np.array(x[kind]) for x in (frame_err, sec_err, hold_err))
        rows.append(
            f"| {kind} | {fe.mean():.2f} | {se.mean():.2f} | {he.mean():.2f} | {he.max():.2f} |"
        )
    return "\n".join(rows)


def _row(label: str, ms: np.ndarray) -> str:
    return f"| {label} | {ms.mean():.2f} | {np.median(ms):.2f} | {np.percentile(ms, 99):.2f} |"


def speed_table(seed: int, n: int) -> str:
    """Per-frame solve cost on one core: single frames, and sequence frames during a
    camera's start-up (frames 1-128: its first, restarted from each frame's own fit,
    and the window filling) and after."""
    rng = np.random.default_rng([seed, 7])
    single = []
    for fr in [random_view(rng, 2.0) for _ in range(n)]:
        t0 = time.perf_counter()
        solve_single_frame(fr.obs)
        single.append(time.perf_counter() - t0)
    solver = SequenceEstimator()
    seq = []
    for fr in cab_sequence(rng, 128 + n, 2.0, sequence="speed"):
        t0 = time.perf_counter()
        with contextlib.suppress(GeometryDegenerate):  # a refusal costs its time too
            solver.step(fr.obs)
        seq.append(time.perf_counter() - t0)
    single_ms, seq_ms = 1e3 * np.array(single), 1e3 * np.array(seq)
    return "\n".join(
        [
            "| solve | mean ms | median ms | p99 ms |",
            "|---|---|---|---|",
            _row("robust, single frame", single_ms),
            _row("robust, cab sequence, frames 1-128 (warm-up)", seq_ms[:128]),
            _row("robust, cab sequence, frames 129+ (settled)", seq_ms[128:]),
        ]
    )


def machine() -> str:
    cpu = platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            names = [ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name")]
        cpu = names[0] if names else cpu
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores; CPython {platform.python_version()}, numpy {np.__version__}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller run")
    ap.add_argument("--seed", type=int, default=2024)
    args = ap.parse_args()
    n_views, n_seq, seq_len = (150, 3, 240) if args.quick else (1000, 12, 600)
    print(f"machine: {machine()}; seed {args.seed}")
    print(
        f"\n### Accuracy ({n_views} single frames, {n_seq} cab sequences x {seq_len} frames "
        "at 2 fps, per noise level)\n"
    )
    print(accuracy_table(n_views, n_seq, seq_len, args.seed))
    print(f"\n### Temporal smoothing (robust method, 2 px, {n_seq} sequences at 4 fps)\n")
    print(filter_table(n_seq, seq_len, args.seed))
    print("\n### Speed (one core)\n")
    print(speed_table(args.seed, 200 if args.quick else 1000))


if __name__ == "__main__":
    from results import recorded

    with recorded("bench_geometry"):
        main()
