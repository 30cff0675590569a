"""``vibrack demo``: the main job on embedded defaults, no server, no network, no GPU.

Simulates a short vibration sequence of the paper's set-up (MuJoCo, the cab camera at
2 fps), runs the full pipeline on the rendered frames with the shipped detector
(``weights/rack_pose_int8.onnx``, the pose model in 8 bits, through ONNX Runtime,
track-and-crop, then the keypoint refiner's two stages ``weights/rack_refine.onnx`` and
``rack_refine_fine.onnx``, then the visibility stage ``rack_visibility.onnx``) and both
geometry methods, prints the error table beside the paper's figures, and writes into ``OUT``:
``report.md``, ``errors.png``, ``fps.png``, ``summary.json`` (as ``vibrack evaluate``) and
``demo.mp4``, the annotated clip (keypoints, estimated and true angle).
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np
from rich.console import Console
from rich.progress import Progress
from rich.table import Table

from vibrack.detect.runtime import DEFAULT_REFINER, DEFAULT_WEIGHTS, LOOKS_DIR, refiner_name
from vibrack.errors import VibrackError

PAPER_MEAN_ERROR_DEG = 6.97  # Ren et al. 2024, Table 1 (sum of three validation runs)
PAPER_MAX_ERROR_DEG = 17.0
PAPER_FAILURE_RATE = 0.003
PAPER_HOLD_DEG = 2.51  # Table 2
MANUAL_MEAN_ERROR_DEG = 8.32  # people guessing from the cab camera, Table 4


def _clip_writer(path: Path, fps: float):
    from vibrack.viz.draw import RackAnnotator

    state = {"writer": None}
    annotator = RackAnnotator()

    def on_frame(frame, kp, box, score) -> None:
        img = frame.image.copy()
        vis = (
            np.zeros((10, 3))
            if kp is None
            else np.column_stack([kp[:, :2], np.where(kp[:, 2] >= 0.3, 2, 0)])
        )
        est = "no angle" if score.robust_deg is None else f"est {score.robust_deg:+.1f}"
        text = f"t={frame.t_s:.1f}s {score.phase}  theta {est} / true {score.truth_deg:+.1f} deg"
        img = annotator.annotate(img, vis, box, text)
        if state["writer"] is None:
            h, w = img.shape[:2]
            state["writer"] = cv2.VideoWriter(
                str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h)
            )
        state["writer"].write(img)

    def close() -> None:
        if state["writer"] is not None:
            state["writer"].release()

    return on_frame, close


def run_demo(
    out: Path,
    seed: int = 7,
    seconds: float = 60.0,
    weights: Path | None = None,
    refiner=DEFAULT_REFINER,
    look: str = "plain",
    looks: Path | None = LOOKS_DIR,
) -> dict:
    """Run the demo, write its files into ``out`` and return the summary; ``look``: the
    scenario's look preset (``plain``, the look the shipped models were trained on, or
    ``randomised``); ``looks``: the all-looks detector's folder chosen beside the pose
    model per camera (``pipeline.detector_choice``), None for the one detector."""
    os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering, before mujoco loads
    from vibrack.evaluate.report import write_report
    from vibrack.evaluate.run import evaluate_runs
    from vibrack.pipeline.detector_choice import site_keypoints
    from vibrack.sim.model import installed_camera_placement
    from vibrack.sim.scenario import Scenario

    weights = Path(weights or DEFAULT_WEIGHTS)
    if not weights.is_file():
        raise VibrackError(
            "missing_weights", f"{weights}: no detector model; run from a clone of the repository"
        )
    console = Console()
    out.mkdir(parents=True, exist_ok=True)
    sc = Scenario.model_validate({"seed": seed, "look": {"preset": look}})
    sc = sc.model_copy(update={"frames": int(seconds * sc.fps)})
    placement = installed_camera_placement(sc)  # as measured when the camera was fitted
    kp = site_keypoints(weights, refiner, looks)
    on_frame, close = _clip_writer(out / "demo.mp4", sc.fps)
    try:
        with Progress(console=console) as progress:
            task = progress.add_task("simulate -> detect -> solve", total=sc.frames)
            result = evaluate_runs(
                sc,
                1,
                kp,
                progress=lambda: progress.advance(task),
                on_frame=on_frame,
                placement=placement,
            )
    finally:
        close()
    summary = write_report(
        result,
        1,
        out,
        f"vibrack demo: detector {weights.name}, refiner {refiner_name(refiner)}, "
        f"all-looks detector {looks or 'none'}, seed {seed}",
        placement,
    )
    paper = summary["paper_recipe"]
    table = Table(title=f"Rack angle error, {summary['frames']} simulated frames at {sc.fps:g} fps")
    for col in ("", "mean °", "max °", "min °", "failures", "hold ±°"):
        table.add_column(col, justify="right")

    def f(v, spec="{:.2f}"):
        return "–" if v is None else spec.format(v)

    table.add_row(
        "robust (ours)",
        f(summary["angle_mean_abs_err_deg"]),
        f(summary["angle_max_abs_err_deg"]),
        f(summary["angle_min_abs_err_deg"]),
        f(summary["failure_rate"], "{:.1%}"),
        f(summary["hold_precision_deg"]),
    )
    table.add_row(
        "paper recipe, same frames",
        f(paper["mean"]),
        f(paper["max"]),
        f(paper["min"]),
        f(paper["failure_rate"], "{:.1%}"),
        "",
    )
    table.add_row(
        "paper (published)",
        f(PAPER_MEAN_ERROR_DEG),
        f(PAPER_MAX_ERROR_DEG),
        "",
        f(PAPER_FAILURE_RATE, "{:.1%}"),
        f(PAPER_HOLD_DEG),
    )
    table.add_row("people from the cab (Table 4)", f(MANUAL_MEAN_ERROR_DEG), "23.50", "", "", "")
    console.print(table)
    console.print(
        f"end to end {summary['fps_end_to_end']:.1f} frames/s including the simulator's "
        f"rendering; wrote {out}/report.md, errors.png, fps.png, summary.json, demo.mp4"
    )
    return summary
