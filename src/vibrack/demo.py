"""``vibrack demo``: the main job on embedded defaults.

Today (geometry stage) it simulates a cab camera watching vibration cycles with
exact keypoints plus pixel noise, estimates the rack angle of every frame with the
paper's recipe and with the robust fused solver, averages per second as the paper
does, and prints the error table.  Outputs in ``OUT``: ``keypoints.jsonl`` (the
input, in the keypoints-file format), ``angles_{paper,robust}.jsonl`` and
``summary.json``.  Later stages replace the synthetic keypoints with the MuJoCo
simulator and the trained detector.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from vibrack.geometry.angles import rack_angle_error_deg
from vibrack.geometry.evaluation import score_method
from vibrack.geometry.synthetic import cab_sequence
from vibrack.keypoints import observation_to_record
from vibrack.track import per_second_mean

PAPER_MEAN_ERROR_DEG = 6.97  # Ren et al. 2024, Table 1 (sum of three validation runs)
MANUAL_MEAN_ERROR_DEG = 8.32  # people guessing from the cab camera, Table 4


def run_demo(out: Path, seed: int = 7, n_frames: int = 240, noise_px: float = 2.0) -> dict:
    """Run the demo, write its files into ``out`` and return the summary."""
    console = Console()
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    frames = cab_sequence(rng, n_frames, noise_px, sequence="demo-cab")
    with (out / "keypoints.jsonl").open("w") as fh:
        for i, fr in enumerate(frames):
            fr.obs.id = f"frame-{i:05d}"
            fh.write(json.dumps(observation_to_record(fr.obs)) + "\n")

    table = Table(
        title=f"Rack angle error, {n_frames} frames at 2 fps, {noise_px:g} px keypoint noise"
    )
    for col in ("method", "mean °", "median °", "p95 °", "max °", "failures", "per-second mean °"):
        table.add_column(col, justify="right")
    summary: dict = {"seed": seed, "frames": n_frames, "noise_px": noise_px, "methods": {}}
    truth = np.array([fr.angle_deg for fr in frames])
    times = np.array([fr.obs.t for fr in frames])
    for method in ("paper", "robust"):
        score = score_method([frames], method, keep_results=True)
        with (out / f"angles_{method}.jsonl").open("w") as fh:
            for res in score.results:
                fh.write(json.dumps(res.to_record()) + "\n")
        est = [r.angle_deg if r.ok else None for r in score.results]
        sec_est = per_second_mean(times, est)
        sec_true = {s.second: s.angle_deg for s in per_second_mean(times, truth)}
        sec_err = [
            abs(rack_angle_error_deg(s.angle_deg, sec_true[s.second])) for s in sec_est if s.frames
        ]
        s = score.summary()
        s["per_second_mean_deg"] = float(np.mean(sec_err)) if sec_err else float("nan")
        s["failures"] = dict(score.failures)
        summary["methods"][method] = s
        table.add_row(
            method,
            f"{s['mean_deg']:.2f}",
            f"{s['median_deg']:.2f}",
            f"{s['p95_deg']:.2f}",
            f"{s['max_deg']:.2f}",
            f"{100 * s['failure_rate']:.1f} %",
            f"{s['per_second_mean_deg']:.2f}",
        )
    table.caption = f"paper's reported mean {PAPER_MEAN_ERROR_DEG}°, people from the cab {MANUAL_MEAN_ERROR_DEG}°"
    console.print(table)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    console.print(
        f"wrote {out}/keypoints.jsonl, angles_paper.jsonl, angles_robust.jsonl, summary.json"
    )
    return summary
