"""Writing the evaluation: report.md side by side with the paper, PNG plots, summary.json,
and frames.csv (every frame: run, time, phase, true and estimated angles, error, reason)."""

from __future__ import annotations

import csv
import json
from dataclasses import asdict
from pathlib import Path

import numpy as np

from vibrack.camera import CameraPlacement
from vibrack.evaluate.run import (
    MANUAL_MEAN_DEG,
    PAPER_HOLD_PRECISION_DEG,
    PAPER_TABLE1,
    RACK_HIDDEN_AT,
    FrameScore,
    RunResult,
    abs_err_deg,
    fps_study,
    refusals_by_sight,
    table1,
    table2,
)


def _f(v, fmt="{:.2f}"):
    return "–" if v is None else fmt.format(v)


def write_report(
    result: RunResult, runs: int, out: Path, title: str, placement: CameraPlacement | None = None
) -> dict:
    """Write report.md, errors.png, fps.png, summary.json and frames.csv into ``out``;
    ``placement`` is what the robust solver was given (stated in the report)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t1, t2, fps = table1(result, runs), table2(result), fps_study(result)
    # refused frames looked at again mirrored: answered from it / refused again
    looks = {k: sum(f.second_look == k for f in result.frames) for k in ("answered", "refused")}
    start_up = start_up_summary(result.frames)
    by_sight = refusals_by_sight(result)
    total = t1[-1]
    lines = [
        f"# {title}",
        "",
        "Camera placement given to the robust solver: "
        + (
            f"{placement.left_of_arm_m:+.2f} m left of the arm plane (1-sigma {placement.tolerance_m:.2f} m)."
            if placement
            else "none (the arm-plane offset from the images alone)."
        ),
        "",
        "## Table 1: rotation-angle error per validation run (degrees)",
        "",
        "| run | frames | robust mean | robust max | robust min | robust failures | paper-recipe mean | paper-recipe max | paper-recipe failures | ∠AOB error mean (the camera estimated) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in t1:
        r, p = row["robust"], row["paper"]
        lines.append(
            f"| {row['run']} | {row['frames']} | {_f(r['mean'])} | {_f(r['max'])} | {_f(r['min'])} | "
            f"{100 * r['failure_rate']:.1f} % | {_f(p['mean'])} | {_f(p['max'])} | {100 * p['failure_rate']:.1f} % | "
            f"{_f(row['aob_err']['mean'])} |"
        )
    lines += [
        "",
        f"Paper (its Table 1, sum of three runs): mean {PAPER_TABLE1['mean']}°, max {PAPER_TABLE1['max']}°, "
        f"{100 * PAPER_TABLE1['failure_rate']:.1f} % failures. People estimating from the cab camera (its Table 4): "
        f"{MANUAL_MEAN_DEG}° mean.",
        "",
        f"Robust failures with the rack in sight (frames with {RACK_HIDDEN_AT} or more of its 10 "
        f"keypoints hidden left out): {100 * total['robust']['failure_rate_in_sight']:.1f} %. "
        "Refused frames looked at again mirrored (the detector's second look): "
        f"{looks['answered']} answered, {looks['refused']} refused again.",
        "",
        "Robust refusals by how much of the rack was in sight (the simulator's count of its "
        "10 keypoints hidden or outside the image):",
        "",
        "| keypoints out of sight | frames | refused | why |",
        "|---|---|---|---|",
        *(
            f"| {b['hidden']} | {b['frames']} | {b['refused']} | "
            + (", ".join(f"{k} {v}" for k, v in b["reasons"].items()) or "–")
            + " |"
            for b in by_sight
        ),
        "",
        "Camera start-ups (a camera's first frames, answered again once its camera was known: "
        f"`AngleEstimator.start_up_revisions`): {start_up['frames']} frames, max error "
        f"{_f(start_up['max_abs_err_deg'])}° (their first answers, as a live terminal gives them: "
        f"{_f(start_up['first_max_abs_err_deg'])}°).",
        "",
        f"## Table 2: one vibration cycle (insertion {t2['insertion']}, run 1)",
        "",
        "| phase | seconds | true θ ° | estimated θ ° |",
        "|---|---|---|---|",
    ]
    for i, row in enumerate(t2["phases"]):
        lines.append(
            f"| {chr(ord('a') + i)}. {row['phase']} | {row['seconds']} | {row['true_deg']:.2f} | {_f(row['estimated_deg'])} |"
        )
    lines += [
        "",
        f"Hold precision (max per-second deviation while vibrating): {_f(t2['hold_precision_deg'])}° "
        f"from the per-second mean of the frames as in the paper, "
        f"{_f(t2['hold_precision_filtered_deg'])}° after our 1-euro filter "
        f"(paper: ±{PAPER_HOLD_PRECISION_DEG}°).",
        "",
        "![error distributions](errors.png)",
        "",
        "![per-second angle at several camera rates](fps.png)",
        "",
    ]
    (out / "report.md").write_text("\n".join(lines), encoding="utf-8")

    fs = result.frames
    rob = np.array(
        [
            abs(((f.robust_deg - f.truth_deg + 90) % 180) - 90)
            for f in fs
            if f.robust_deg is not None
        ]
    )
    pap = np.array(
        [abs(((f.paper_deg - f.truth_deg + 90) % 180) - 90) for f in fs if f.paper_deg is not None]
    )
    fig, ax = plt.subplots(figsize=(7, 4))
    bins = np.linspace(0, 30, 61)
    ax.hist(
        np.clip(rob, 0, 30),
        bins,
        alpha=0.7,
        label=f"robust (mean {rob.mean():.2f}°)" if len(rob) else "robust",
    )
    if len(pap):
        ax.hist(
            np.clip(pap, 0, 30), bins, alpha=0.5, label=f"paper recipe (mean {pap.mean():.2f}°)"
        )
    ax.axvline(
        MANUAL_MEAN_DEG, color="k", ls="--", label=f"people from the cab, {MANUAL_MEAN_DEG}°"
    )
    ax.set_xlabel("|θ error| per frame, degrees (clipped at 30)")
    ax.set_ylabel("frames")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "errors.png", dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(8, 4))
    first = True
    for rate, rows in fps.items():
        if not rows:
            continue
        s, tr, es = zip(*rows, strict=True)
        if first:
            ax.plot(s, tr, "k-", lw=2, label="true")
            first = False
        ax.plot(s, es, ".-", label=f"estimated, {rate:g} fps")
    ax.set_xlabel("second")
    ax.set_ylabel("θ, degrees (per-second mean)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "fps.png", dpi=110)
    plt.close(fig)
    r = total["robust"]
    summary = {
        "angle_mean_abs_err_deg": r["mean"],
        "angle_max_abs_err_deg": r["max"],
        "angle_min_abs_err_deg": r["min"],
        "failure_rate": r["failure_rate"],
        "failure_rate_in_sight": r["failure_rate_in_sight"],
        "refusals_by_sight": by_sight,
        "frames": total["frames"],
        "second_looks": looks,
        "start_up": start_up,
        "fps_end_to_end": len(fs) / result.seconds if result.seconds > 0 else None,
        "paper_recipe": total["paper"],
        "aob_err_mean_deg": total["aob_err"]["mean"],
        "hold_precision_deg": t2["hold_precision_deg"],
        "hold_precision_filtered_deg": t2["hold_precision_filtered_deg"],
        "camera_placement": None if placement is None else asdict(placement),
        "table1": t1,
        "table2": t2,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    write_frames_csv(result.frames, out / "frames.csv")
    return summary


def start_up_summary(frames: list[FrameScore]) -> dict:
    """Frames answered again once their camera was known (``start_up_first_deg`` set):
    how many, and the max |error| (deg) of their final and of their first answers
    (None when there are none)."""
    revised = [f for f in frames if f.start_up_first_deg is not None]
    final = [abs_err_deg(f.robust_deg, f.truth_deg) for f in revised if f.robust_deg is not None]
    first = [abs_err_deg(f.start_up_first_deg, f.truth_deg) for f in revised]
    return {
        "frames": len(revised),
        "max_abs_err_deg": max(final) if final else None,
        "first_max_abs_err_deg": max(first) if first else None,
    }


def write_frames_csv(frames: list[FrameScore], path: Path) -> None:
    """One row per frame: FrameScore's fields (angles in degrees, empty where there is
    none) and ``robust_err_deg``, the wrapped |error| of the robust angle."""
    names = [*FrameScore.__dataclass_fields__, "robust_err_deg"]
    with Path(path).open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=names)
        writer.writeheader()
        for f in frames:
            row = asdict(f)
            err = None if f.robust_deg is None else abs_err_deg(f.robust_deg, f.truth_deg)
            row["robust_err_deg"] = err
            writer.writerow({k: "" if v is None else v for k, v in row.items()})
