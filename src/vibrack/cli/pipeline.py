"""Commands of the pipeline: estimate, evaluate, bench, demo."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from vibrack.camera import PLACEMENT_TOLERANCE_M
from vibrack.cli.core import (
    CAMERA_HELP,
    DEFAULT_LOOKS,
    DEFAULT_POSE,
    DEFAULT_REFINER,
    LOOKS_HELP,
    REFINER_HELP,
    SOLVER_HELP,
    app,
    camera_option,
    fail,
    looks_path,
    placement_option,
    refiner_path,
    shipped,
    solver_option,
    user_errors,
)


@app.command()
def estimate(
    source: Annotated[
        str, typer.Argument(help="video file, image folder, rtsp:// / http:// URL or camera index")
    ],
    weights: Annotated[Path, typer.Option(help="ONNX pose model")] = Path(DEFAULT_POSE),
    fps: Annotated[
        float | None, typer.Option(help="site rate: process this many frames per second")
    ] = None,
    method: Annotated[str, typer.Option(help="robust (default) or paper")] = "robust",
    out: Annotated[
        Path | None, typer.Option(help="write JSON lines here (default: stdout)")
    ] = None,
    annotate: Annotated[
        Path | None, typer.Option(help="write an annotated video (.mp4) here")
    ] = None,
    no_track: Annotated[
        bool, typer.Option("--no-track", help="run the model on whole frames only")
    ] = False,
    refiner: Annotated[str, typer.Option(help=REFINER_HELP)] = DEFAULT_REFINER,
    looks_detector: Annotated[str, typer.Option(help=LOOKS_HELP)] = DEFAULT_LOOKS,
    camera_left_of_arm_m: Annotated[
        float | None,
        typer.Option(
            help="the camera's measured distance left of the boom/stick plane, metres "
            "(negative: right); fixes the first frames' angle"
        ),
    ] = None,
    placement_tolerance_m: Annotated[
        float, typer.Option(help="1-sigma of that measurement, metres")
    ] = PLACEMENT_TOLERANCE_M,
    calibration: Annotated[Path | None, typer.Option(help=CAMERA_HELP)] = None,
    solver_config: Annotated[Path | None, typer.Option(help=SOLVER_HELP)] = None,
) -> None:
    """Video / images / stream -> per-frame and per-second rack angles (JSON lines)."""
    if method not in ("robust", "paper"):
        fail(f"unknown method {method!r}: choose robust or paper")
    placement = placement_option(camera_left_of_arm_m, placement_tolerance_m)
    lens = camera_option(calibration)
    config = solver_option(solver_config)
    weights = shipped(weights)
    if not weights.is_file():
        fail(f"{weights}: no such model (export one with vibrack export-model, or give --weights)")
    with user_errors("the detector needs its extra: pip install -e '.[detect]'"):
        from vibrack.apps.estimate import estimate_source

        summary = estimate_source(
            source,
            weights,
            fps,
            method,
            out,
            annotate,
            not no_track,
            refiner_path(refiner),
            placement,
            lens,
            config,
            looks_path(looks_detector),
        )
    typer.echo(
        f"{summary['frames']} frames ({summary['ok']} with an angle, {summary['corrupt']} corrupt skipped, "
        f"{summary['reopened']} reopenings, {summary['start_up_revised']} start-up frames answered "
        f"again), {summary['seconds']} seconds, {summary['fps']:.1f} frames/s",
        err=True,
    )


@app.command()
def evaluate(
    out: Annotated[
        Path, typer.Option(help="output folder: report.md, PNG plots, summary.json, frames.csv")
    ],
    scenario: Annotated[
        Path | None, typer.Option(help="scenario YAML (default: the paper's set-up)")
    ] = None,
    seed: Annotated[int, typer.Option(help="seed of the validation runs")] = 2024,
    runs: Annotated[int, typer.Option(help="validation runs (the paper has three)")] = 3,
    seconds: Annotated[float, typer.Option(help="simulated seconds per run")] = 60.0,
    weights: Annotated[
        Path | None, typer.Option(help=f"ONNX pose model (default {DEFAULT_POSE})")
    ] = None,
    oracle_keypoints: Annotated[
        bool, typer.Option("--oracle-keypoints", help="the ablation: exact keypoints, no detector")
    ] = False,
    refiner: Annotated[str, typer.Option(help=REFINER_HELP)] = DEFAULT_REFINER,
    looks_detector: Annotated[str, typer.Option(help=LOOKS_HELP)] = DEFAULT_LOOKS,
    no_placement: Annotated[
        bool,
        typer.Option(
            "--no-placement",
            help="the ablation: do not give the solver the camera's installed offset from the arm",
        ),
    ] = False,
    live_start_up: Annotated[
        bool,
        typer.Option(
            "--live-start-up",
            help="score a camera's first answers as given live, not answered again once "
            "its camera is known (a terminal's answers)",
        ),
    ] = False,
) -> None:
    """The paper's Tables 1-2 and Figures 12, 17 on simulated runs, through the full pipeline."""
    weights = shipped(weights or Path(DEFAULT_POSE))
    if not oracle_keypoints and not weights.is_file():
        fail(
            f"{weights}: no such model (give --weights, or --oracle-keypoints for the geometry alone)"
        )
    with user_errors("evaluation needs the sim and detect extras: pip install -e '.[sim,detect]'"):
        from rich.progress import Progress

        from vibrack.evaluate.report import write_report
        from vibrack.evaluate.run import evaluate_runs
        from vibrack.sim.model import installed_camera_placement
        from vibrack.sim.scenario import load_scenario

        sc = load_scenario(scenario, seed=seed)
        sc = sc.model_copy(update={"frames": int(seconds * sc.fps)})
        placement = None if no_placement else installed_camera_placement(sc)
        kp = None
        if not oracle_keypoints:
            from vibrack.pipeline.detector_choice import site_keypoints

            kp = site_keypoints(weights, refiner_path(refiner), looks_path(looks_detector))
        with Progress() as progress:
            task = progress.add_task("evaluating", total=runs * sc.frames)
            result = evaluate_runs(
                sc,
                runs,
                kp,
                progress=lambda: progress.advance(task),
                placement=placement,
                revise_start_up=not live_start_up,
            )
        title = "vibrack evaluation: " + (
            "exact keypoints (ablation)"
            if oracle_keypoints
            else f"detector {weights}, refiner {refiner}"
        )
        summary = write_report(result, runs, out, title, placement)
    typer.echo(
        json.dumps(
            {
                k: summary[k]
                for k in (
                    "angle_mean_abs_err_deg",
                    "angle_max_abs_err_deg",
                    "failure_rate",
                    "frames",
                    "fps_end_to_end",
                    "hold_precision_deg",
                    "start_up",
                )
            }
        )
    )
    typer.echo(f"wrote {out}/report.md, errors.png, fps.png, summary.json, frames.csv")


@app.command("bench")
def bench_cmd(
    images: Annotated[
        Path | None,
        typer.Option(help="folder of frames (default: simulate one camera's frames, seeded, once)"),
    ] = None,
    weights: Annotated[Path, typer.Option(help="ONNX pose model")] = Path(DEFAULT_POSE),
    pt: Annotated[
        Path | None,
        typer.Option(
            help="the same model's .pt, to time Ultralytics' predict beside ours "
            "(default: the shipped weights/rack_pose.pt; 'none' times ours alone)"
        ),
    ] = None,
    seed: Annotated[int, typer.Option(help="seed of the simulated frames (no --images)")] = 5100,
    frames: Annotated[int, typer.Option(help="frames to time")] = 200,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
    refiner: Annotated[str, typer.Option(help=REFINER_HELP)] = DEFAULT_REFINER,
    looks_detector: Annotated[str, typer.Option(help=LOOKS_HELP)] = DEFAULT_LOOKS,
    passes: Annotated[
        int,
        typer.Option(help="passes over the frames, ours and Ultralytics' in turn (medians)"),
    ] = 1,
    detect_ahead: Annotated[
        bool,
        typer.Option(help="detect each frame while solving the one before (off: frame by frame)"),
    ] = True,
) -> None:
    """End-to-end frames/s (decode -> detect -> solve) vs Ultralytics' predict; solver cost."""
    weights = shipped(weights)
    if pt is None:
        pt = shipped(Path(SHIPPED_PT))
        pt = pt if pt.is_file() else None
    elif str(pt).lower() == "none":
        pt = None
    else:
        pt = shipped(pt)
        if not pt.is_file():
            fail(f"{pt}: no such model (give the .pt of the ONNX model, or --pt none)")
    if not weights.is_file():
        fail(f"{weights}: no such model")
    if passes < 1:
        fail(f"--passes {passes}: give at least 1")
    if frames < 1:
        fail(f"--frames {frames}: give at least 1")
    with user_errors("the benchmark needs the detect extra: pip install -e '.[detect]'"):
        from vibrack.apps.bench import bench, bench_frames

        if images is None:
            with user_errors("simulating the bench's frames needs MuJoCo: pip install -e '.[sim]'"):
                images = bench_frames(frames, seed, quiet=as_json)

        try:
            out = bench(
                images, weights, pt, frames, refiner=refiner_path(refiner), passes=passes,
                detect_ahead=detect_ahead, looks=looks_path(looks_detector),
            )  # fmt: skip
        except (FileNotFoundError, RuntimeError) as err:
            fail(str(err))
    if as_json:
        typer.echo(json.dumps(out))
        return

    def each(key: str) -> str:
        return " / ".join(f"{v:.1f}" for v in out[key])

    theirs_threads = (
        f"; Ultralytics {out['ultralytics_threads']} torch threads"
        if "ultralytics_threads" in out
        else ""
    )

    typer.echo("| pipeline | frames/s (median) | each pass |\n|---|---|---|")
    typer.echo(
        f"| vibrack (decode, track-and-crop ONNX {out['pose_model']}"
        f"{' (8-bit)' if out['pose_model_8bit'] else ''}{', refiner' if out['refiner'] else ''}, "
        f"sequence estimator, filter{', the pose model a frame ahead' if out['detect_ahead'] else ''}) | "
        f"{out['ours_fps']:.1f} | {each('ours_fps_passes')} |"
    )
    if "ultralytics_predict_fps" in out:
        typer.echo(
            f"| Ultralytics predict, same weights ({pt.name}, float; decode, detect) | "
            f"{out['ultralytics_predict_fps']:.1f} | {each('ultralytics_predict_fps_passes')} |"
        )
        typer.echo(
            f"\nours at least as fast in {out['ours_ahead_passes']} of {passes} passes "
            "(taken in turn; Ultralytics in a process of its own)"
        )
    typer.echo(
        f"\n{out['frames']} frames, {out['cameras']} camera(s); "
        f"solver alone: {out['solver_ms']:.2f} ms/frame (median {out['solver_median_ms']:.2f} once "
        f"the camera is known, {out['solver_start_up_median_ms']:.1f} over its start-up frames); "
        f"model input {out['model_input_px']} px; "
        f"ONNX Runtime threads: pose model {out['threads']}, each refiner stage "
        f"{out['refiner_threads']}{theirs_threads}; {out['machine']}"
    )


#: Ultralytics' checkpoint of the shipped pose model (what ``bench`` times beside ours)
SHIPPED_PT = "weights/rack_pose.pt"


@app.command()
def demo(
    out: Annotated[Path, typer.Option(help="output folder")] = Path("out/demo"),
    seed: Annotated[int, typer.Option(help="simulator seed")] = 7,
    seconds: Annotated[float, typer.Option(help="simulated seconds (2 frames each)")] = 60.0,
    weights: Annotated[
        Path | None, typer.Option(help="ONNX pose model (default: the shipped weights)")
    ] = None,
    refiner: Annotated[
        str | None, typer.Option(help=REFINER_HELP + " (default: the shipped refiner)")
    ] = None,
    look: Annotated[
        str,
        typer.Option(
            help="'plain' (the look the shipped models know) or 'randomised' (paints, light, "
            "weather, lenses: see docs/simulator.md)"
        ),
    ] = "plain",
    looks_detector: Annotated[str, typer.Option(help=LOOKS_HELP)] = DEFAULT_LOOKS,
) -> None:
    """The main job: simulate a vibration sequence, detect, estimate, report (no server)."""
    from vibrack.apps.demo import run_demo
    from vibrack.detect.runtime import DEFAULT_REFINER as SHIPPED_REFINER
    from vibrack.errors import VibrackError

    refiner_file = SHIPPED_REFINER if refiner is None else refiner_path(refiner)
    try:
        weights = shipped(weights) if weights is not None else None
        if look not in ("plain", "randomised"):
            fail(f"--look {look}: give 'plain' or 'randomised'")
        run_demo(out, seed=seed, seconds=seconds, weights=weights, refiner=refiner_file, look=look,
                 looks=looks_path(looks_detector))  # fmt: skip
    except VibrackError as err:
        fail(str(err))
