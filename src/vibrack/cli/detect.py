"""Commands of the detector: train, import-coco, export, evaluate-detector."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from vibrack.cli.core import (
    DEFAULT_POSE,
    DEFAULT_REFINER,
    REFINER_HELP,
    app,
    fail,
    refiner_path,
    shipped,
    user_errors,
)

#: ``--look-strength`` of the training commands (``LookAugmentation.scaled``)
LookStrength = Annotated[
    float, typer.Option(help="how often each camera-look effect is drawn, 0-1 of the recipe's")
]


@app.command()
def train(
    data: Annotated[
        Path, typer.Option(help="Ultralytics pose data.yaml (e.g. from vibrack simulate)")
    ],
    model: Annotated[
        str, typer.Option(help="yolov8{n,s,m}-pose-lska or yolov8{n,s,m}-pose")
    ] = "yolov8n-pose-lska",
    weights: Annotated[
        Path | None, typer.Option(help="start from these weights (fine-tuning)")
    ] = None,
    epochs: Annotated[int, typer.Option(help="epochs")] = 30,
    imgsz: Annotated[int, typer.Option(help="training image size, pixels")] = 320,
    batch: Annotated[int, typer.Option(help="batch size")] = 16,
    seed: Annotated[int, typer.Option(help="random seed")] = 0,
    device: Annotated[str, typer.Option(help="cpu, or a CUDA device such as 0")] = "cpu",
    project: Annotated[Path, typer.Option(help="runs folder")] = Path("runs/pose"),
    name: Annotated[str, typer.Option(help="run name")] = "train",
    resume: Annotated[
        bool, typer.Option("--resume", help="resume the run whose last.pt is --weights")
    ] = False,
    no_look_augmentation: Annotated[
        bool,
        typer.Option(
            "--no-look-augmentation",
            help="train without the camera-look effects (greyscale, hue, blur, noise, JPEG)",
        ),
    ] = False,
    look_strength: LookStrength = 1.0,
    lr0: Annotated[
        float | None,
        typer.Option(
            help="AdamW at this initial rate (otherwise Ultralytics chooses: AdamW at 0.002 for "
            "runs under 10 000 steps)"
        ),
    ] = None,
) -> None:
    """Train a keypoint model (from YAML, offline, seeded), with the look augmentation
    (``detect/augment.py``) unless told not to."""
    if not data.is_file() and not resume:
        fail(f"{data}: no such data set file (make one with: vibrack simulate --out DIR)")
    if lr0 is not None and not lr0 > 0:
        fail(f"--lr0 {lr0}: give a positive learning rate")
    if not 0.0 <= look_strength <= 1.0:
        fail(f"--look-strength {look_strength}: give a number in [0, 1]")
    try:
        from vibrack.detect.augment import DEFAULT, NONE
        from vibrack.detect.train import train_pose
    except ModuleNotFoundError as err:
        fail(f"training needs the detector extra: pip install -e '.[detect]' ({err})")
    # Ultralytics' optimizer="auto" ignores lr0, so a given rate names the optimizer too
    rate = {} if lr0 is None else {"lr0": lr0, "optimizer": "AdamW"}
    try:
        look = NONE if no_look_augmentation else DEFAULT.scaled(look_strength)
        run = train_pose(
            data,
            model,
            weights,
            project,
            name,
            resume,
            look=look,
            epochs=epochs,
            imgsz=imgsz,
            batch=batch,
            seed=seed,
            device=device,
            **rate,
        )
    except (FileNotFoundError, ValueError) as err:
        fail(str(err))
    typer.echo(f"trained: {run}/weights/best.pt")


@app.command("import-coco")
def import_coco_cmd(
    coco_json: Annotated[
        Path, typer.Argument(help="COCO keypoints file (CVAT, Label Studio export)")
    ],
    images: Annotated[Path, typer.Option(help="folder of the images it names")],
    out: Annotated[Path, typer.Option(help="output YOLO-pose data set folder")],
    val_fraction: Annotated[float, typer.Option(help="share of images for validation")] = 0.2,
) -> None:
    """Import real annotations into a training data set; every bad label is reported."""
    if not coco_json.is_file():
        fail(f"{coco_json}: no such file")
    if not images.is_dir():
        fail(f"{images}: no such image folder")
    from vibrack.datasets.importers import import_coco

    try:
        rep = import_coco(coco_json, images, out, val_fraction)
    except (ValueError, json.JSONDecodeError) as err:
        fail(str(err))
    for line in rep.notes + rep.problems:
        typer.echo(f"  {line}")
    typer.echo(
        f"imported {rep.imported} of {rep.annotations} labels from {rep.images} images into {out}; "
        f"{len(rep.problems)} problems (also in {out}/import_report.txt)"
    )


@app.command("export-model")
def export_model(
    weights: Annotated[
        Path,
        typer.Argument(
            help="an Ultralytics .pt (e.g. runs/pose/train/weights/best.pt), or an .onnx "
            "to rewrite in place"
        ),
    ],
    imgsz: Annotated[int, typer.Option(help="input size of the exported model, pixels")] = 320,
) -> None:
    """Export a trained pose model to ONNX (the run-time detector's format), its box
    decoding rewritten to run faster in ONNX Runtime (``detect/onnx_export.py``)."""
    if not weights.is_file():
        fail(f"{weights}: no such weights file")
    with user_errors("exporting needs the detector extra: pip install -e '.[detect]'"):
        from vibrack.detect.onnx_export import rewrite_dfl_softmax_last, to_onnx

        if weights.suffix == ".onnx":
            done = rewrite_dfl_softmax_last(weights)
            typer.echo(f"{weights}: " + ("rewritten" if done else "nothing to rewrite"))
            return
        path = to_onnx(weights, imgsz)
    typer.echo(f"exported: {path}")


def _calibrating(run):
    """``run(progress)`` with a progress bar that ``progress(done, most)`` advances (a
    quantizer's calibration); returns what ``run`` returns."""
    from rich.progress import Progress

    with Progress() as bar:
        task = bar.add_task("calibrating", total=None)
        return run(lambda i, most: bar.update(task, completed=i, total=most))


@app.command()
def quantize(
    weights: Annotated[
        Path, typer.Argument(help="an exported pose model .onnx (vibrack export-model)")
    ],
    data: Annotated[
        Path, typer.Option(help="a vibrack simulate folder: its labelled frames calibrate")
    ],
    out: Annotated[Path, typer.Option(help="the 8-bit model to write (.onnx)")],
    frames: Annotated[int, typer.Option(help="calibration frames, spread over the folder")] = 64,
) -> None:
    """Write the pose model's 8-bit form (ONNX Runtime static quantization, the detect
    head kept in float; ``detect/quantize.py``); check it with vibrack evaluate-detector."""
    weights = shipped(weights)
    if not weights.is_file():
        fail(f"{weights}: no such model file (export one with vibrack export-model)")
    if frames < 1:
        fail(f"--frames {frames}: give at least one calibration frame")
    with user_errors("quantizing needs the detector extra: pip install -e '.[detect]'"):
        from vibrack.detect.quantize import quantize_pose_model

        done = _calibrating(lambda bar: quantize_pose_model(weights, data, out, frames, bar))
    typer.echo(
        f"wrote {done['out']}: calibrated on {done['calibration_inputs']} inputs from "
        f"{done['frames']} frames, {done['head_nodes_in_float']} head nodes left in float"
    )


@app.command("quantize-refiner")
def quantize_refiner(
    data: Annotated[
        Path, typer.Option(help="a vibrack simulate folder: its labelled frames calibrate")
    ],
    out_dir: Annotated[Path, typer.Option(help="where to write <stage>_int8.onnx")],
    refiner: Annotated[str, typer.Option(help="the float stage files, in order")] = (
        DEFAULT_REFINER
    ),
    pose: Annotated[Path, typer.Option(help="the pose model that finds the racks")] = Path(
        DEFAULT_POSE
    ),
    frames: Annotated[int, typer.Option(help="calibration frames, spread over the folder")] = 64,
) -> None:
    """Write the refiner stages' 8-bit forms (each calibrated on the patches the run-time
    detector gives it, its output layer in float; ``detect/quantize.py``)."""
    if frames < 1:
        fail(f"--frames {frames}: give at least one calibration frame")
    stages, pose = refiner_path(refiner), shipped(pose)
    if not stages:
        fail("--refiner none: give the stage files to quantize")
    with user_errors("quantizing needs the detector extra: pip install -e '.[detect]'"):
        from vibrack.detect.quantize import quantize_refiner_stages

        done = _calibrating(
            lambda bar: quantize_refiner_stages(stages, data, out_dir, pose, frames, bar)
        )
    for d in done:
        typer.echo(
            f"wrote {d['out']}: calibrated on {d['calibration_batches']} patch batches "
            f"from {d['frames']} frames"
        )


@app.command("evaluate-detector")
def evaluate_detector(
    data: Annotated[Path, typer.Option(help="data set folder (with data.yaml) or its data.yaml")],
    weights: Annotated[Path, typer.Option(help=".onnx or .pt weights")] = Path(DEFAULT_POSE),
    imgsz: Annotated[int, typer.Option(help="export size for a .pt")] = 640,
    threads: Annotated[int, typer.Option(help="ONNX Runtime threads")] = 2,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
    track: Annotated[
        bool, typer.Option("--track", help="frames as sequences, through track-and-crop")
    ] = False,
    refiner: Annotated[str, typer.Option(help=REFINER_HELP)] = DEFAULT_REFINER,
    refine_passes: Annotated[int, typer.Option(help="refiner passes (the shipped setting: 1)")] = 1,
) -> None:
    """AP50, AP50-95, AR, keypoint pixel error, parameters, size and latency of a model."""
    weights = shipped(weights)
    if not weights.is_file():
        fail(f"{weights}: no such weights file (train one with vibrack train, or give --weights)")
    with user_errors("the detector needs its extra: pip install -e '.[detect]'"):
        from vibrack.detect.evaluate import evaluate_detector as run_eval

        scores = run_eval(
            data,
            weights,
            imgsz,
            threads,
            quiet=as_json,
            track=track,
            refiner=refiner_path(refiner),
            refine_passes=refine_passes,
        )
    if as_json:
        typer.echo(json.dumps(scores))
        return
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"{weights} on {data} ({scores['images']} images)")
    keys = ("ap50", "ap50_95", "ar", "kpt_err_px", "params_m", "size_mb", "latency_ms")
    for key in keys:
        table.add_column(key, justify="right")
    table.add_row(*(f"{scores[k]:.3f}" for k in keys))
    Console().print(table)


@app.command("train-refiner")
def train_refiner_cmd(
    data: Annotated[Path, typer.Option(help="a simulated data set folder (with data.yaml)")],
    out: Annotated[
        Path | None,
        typer.Option(
            help="the refiner ONNX to write [default: weights/rack_refine.onnx, "
            "weights/rack_refine_fine.onnx for --stage fine, weights/rack_visibility.onnx "
            "for --stage visibility]"
        ),
    ] = None,
    stage: Annotated[
        str,
        typer.Option(
            help="coarse (after the pose model), fine (after the coarse stage) or visibility "
            "(says which refined points are seen; its recipe: 12 epochs, 2 patches a point)"
        ),
    ] = "coarse",
    # literals (refine_train.EPOCHS, SAMPLES_PER_POINT: the shipped recipe, test_refine checks)
    # so that the CLI does not load OpenCV at start-up
    epochs: Annotated[int, typer.Option(help="epochs (fresh random errors each)")] = 24,
    samples_per_point: Annotated[int, typer.Option(help="patches per keypoint per epoch")] = 4,
    seed: Annotated[int, typer.Option(help="random seed")] = 0,
    threads: Annotated[int, typer.Option(help="torch threads")] = 2,
    width: Annotated[
        int, typer.Option(help="channels of the first conv layer (16; the rest are 2-4 x)")
    ] = 16,
    init: Annotated[
        Path | None,
        typer.Option(
            help="fine-tune this stage file (.onnx) instead of starting from random weights"
        ),
    ] = None,
    lr: Annotated[float, typer.Option(help="peak learning rate (fine-tuning: 5e-4)")] = 2e-3,
    no_look_augmentation: Annotated[
        bool,
        typer.Option("--no-look-augmentation", help="train without the camera-look effects"),
    ] = False,
    look_strength: LookStrength = 1.0,
) -> None:
    """Train a keypoint refiner stage (or the visibility stage) and export it to ONNX."""
    outs = {
        "coarse": "weights/rack_refine.onnx",
        "fine": "weights/rack_refine_fine.onnx",
        "visibility": "weights/rack_visibility.onnx",
    }
    if stage not in outs:
        fail(f"--stage {stage}: choose coarse, fine or visibility")
    out = Path(outs[stage]) if out is None else out
    if not (data / "data.yaml").is_file():
        fail(f"{data}: no data.yaml (make a data set with vibrack simulate --out DIR)")
    if width < 1:
        fail(f"--width {width}: give a positive number of channels (16 is the shipped one)")
    if init is not None and not init.is_file():
        fail(f"--init {init}: no such stage file")
    if not 0.0 <= look_strength <= 1.0:
        fail(f"--look-strength {look_strength}: give a number in [0, 1]")
    with user_errors("training needs torch: pip install torch==2.14.1 -e '.[test]'"):
        from vibrack.detect.augment import DEFAULT, NONE
        from vibrack.detect.refine_train import train_refiner
        from vibrack.detect.visibility_train import train_visibility

        look = NONE if no_look_augmentation else DEFAULT.scaled(look_strength)
        if stage == "visibility":
            res = train_visibility(
                data, out, epochs=epochs, seed=seed, threads=threads,
                samples_per_point=samples_per_point, look=look, init=init, lr=lr,
            )  # fmt: skip
        else:
            res = train_refiner(
                data, out, epochs=epochs, seed=seed, threads=threads,
                samples_per_point=samples_per_point, stage=stage, width=width,
                look=look, init=init, lr=lr,
            )  # fmt: skip
    # the training report beside the model: the model card reads it
    report = {
        **res,
        "data": str(data),
        "seed": seed,
        "samples_per_point": samples_per_point,
        "width": width,
        "lr": lr,
    }
    out.with_suffix(".json").write_text(json.dumps(report) + "\n")
    typer.echo(json.dumps(res))
    typer.echo(f"wrote {out} and {out.with_suffix('.json')}")
