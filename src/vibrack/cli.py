"""The ``vibrack`` command line: every command a thin call into the modules.

A user's mistake (a missing file, a bad option) prints one line starting with
``error:`` and exits with status 2; a bad record inside a batch file becomes a failed
result line and the batch goes on.
"""

from __future__ import annotations

import json
import sys
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated

import typer

from vibrack import __version__

app = typer.Typer(
    name="vibrack",
    help="Vibrator rack pose estimation and vibration-quality monitoring.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def fail(message: str) -> None:
    """Print a one-line user error and exit 2."""
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(2)


@contextmanager
def user_errors(missing_extra: str):
    """Turn the project's typed errors, and a missing optional package, into one line."""
    from vibrack.errors import VibrackError

    try:
        yield
    except VibrackError as err:
        fail(str(err))
    except ModuleNotFoundError as err:
        fail(f"{missing_extra} ({err})")


def _read_lines(path: Path):
    if str(path) == "-":
        yield from sys.stdin
        return
    if not path.is_file():
        fail(f"{path}: no such file (give a keypoints .jsonl file, or - for standard input)")
    with path.open(encoding="utf-8", errors="replace") as fh:
        yield from fh


@app.command()
def angle(
    file: Annotated[Path, typer.Argument(help="keypoints file (JSON Lines), or - for stdin")],
    method: Annotated[str, typer.Option(help="robust (default) or paper")] = "robust",
    rack_dims: Annotated[
        tuple[float, float, float] | None,
        typer.Option("--rack-dims", help="rack cuboid L W H in metres (default 1.6 0.6 0.35)"),
    ] = None,
) -> None:
    """Keypoints file -> one angle result per input line, in order, on stdout."""
    from vibrack.errors import InputFormatError
    from vibrack.geometry import METHODS, estimate_angles
    from vibrack.keypoints import parse_keypoints_line
    from vibrack.rack import DEFAULT_RACK, RackDimensions

    if method not in METHODS:
        fail(f"unknown method {method!r}: choose one of {', '.join(METHODS)}")
    dims = DEFAULT_RACK
    if rack_dims is not None:
        try:
            dims = RackDimensions(
                length_m=rack_dims[0], width_m=rack_dims[1], height_m=rack_dims[2]
            )
        except ValueError as err:
            fail(str(err))

    def observations():
        for n, line in enumerate(_read_lines(file), start=1):
            try:
                if not line.strip():
                    raise InputFormatError("invalid_input", "empty line")
                yield parse_keypoints_line(line)
            except InputFormatError as err:
                err.args = (f"line {n}: {err}",)
                yield err

    out = sys.stdout
    for result in estimate_angles(observations(), method=method, dims=dims):
        out.write(json.dumps(result.to_record()) + "\n")
    out.flush()


@app.command()
def calibrate(
    files: Annotated[list[Path], typer.Argument(help="parallel-segment group files (JSON)")],
) -> None:
    """Parallel-segment groups -> f, principal point, directions: one JSON line per file."""
    from vibrack.errors import VibrackError
    from vibrack.geometry import SegmentGroups
    from vibrack.geometry import calibrate as run_calibration

    for path in files:
        rec: dict
        try:
            if not path.is_file():
                raise VibrackError("invalid_input", f"{path}: no such file")
            try:
                data = json.loads(path.read_text(encoding="utf-8"))
            except json.JSONDecodeError as err:
                raise VibrackError("invalid_input", f"{path}: not JSON ({err.msg})") from None
            rec = run_calibration(SegmentGroups.from_record(data)).to_record()
        except VibrackError as err:
            rec = {"status": "failed", "reason": err.reason, "message": str(err)}
        rec = {"file": str(path), **rec}
        typer.echo(json.dumps(rec))


@app.command()
def simulate(
    out: Annotated[Path, typer.Option("--out", help="output folder for the data set")],
    scenario: Annotated[
        Path | None, typer.Option(help="scenario YAML (default: the paper's set-up)")
    ] = None,
    frames: Annotated[int | None, typer.Option(help="frames per sequence")] = None,
    sequences: Annotated[int | None, typer.Option(help="independent episodes")] = None,
    fps: Annotated[float | None, typer.Option(help="frames per second of the cab camera")] = None,
    seed: Annotated[int | None, typer.Option(help="random seed")] = None,
    video: Annotated[bool, typer.Option("--video", help="also write DIR/video.mp4")] = False,
    sheet: Annotated[
        bool, typer.Option("--contact-sheet", help="also write DIR/contact_sheet.png")
    ] = False,
) -> None:
    """Simulate the machine at a pour block: a labelled data set with exact ground truth."""
    from vibrack.sim.scenario import load_scenario

    with user_errors("the simulator needs MuJoCo: pip install -e '.[sim]'"):
        sc = load_scenario(scenario, frames=frames, sequences=sequences, fps=fps, seed=seed)
        from vibrack.sim.dataset import simulate as run_simulation

        summary = run_simulation(sc, out, video=video, sheet=sheet)
    typer.echo(
        f"wrote {summary['frames']} frames ({summary['train']} train, {summary['val']} val, "
        f"{summary['racks']} labelled racks) to {out} at {summary['fps']:.1f} frames/s"
    )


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
) -> None:
    """Train a keypoint model (from YAML, offline, seeded)."""
    if not data.is_file() and not resume:
        fail(f"{data}: no such data set file (make one with: vibrack simulate --out DIR)")
    try:
        from vibrack.detect.train import train_pose
    except ModuleNotFoundError as err:
        fail(f"training needs the detector extra: pip install -e '.[detect]' ({err})")
    try:
        run = train_pose(
            data,
            model,
            weights,
            project,
            name,
            resume,
            epochs=epochs,
            imgsz=imgsz,
            batch=batch,
            seed=seed,
            device=device,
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


@app.command()
def export(
    weights: Annotated[
        Path, typer.Argument(help="an Ultralytics .pt (e.g. runs/pose/train/weights/best.pt)")
    ],
    imgsz: Annotated[int, typer.Option(help="input size of the exported model, pixels")] = 320,
) -> None:
    """Export a trained pose model to ONNX (the run-time detector's format)."""
    if not weights.is_file():
        fail(f"{weights}: no such weights file")
    with user_errors("exporting needs the detector extra: pip install -e '.[detect]'"):
        from vibrack.detect.evaluate import to_onnx

        path = to_onnx(weights, imgsz)
    typer.echo(f"exported: {path}")


@app.command("evaluate-detector")
def evaluate_detector(
    data: Annotated[Path, typer.Option(help="data set folder (with data.yaml) or its data.yaml")],
    weights: Annotated[Path, typer.Option(help=".onnx or .pt weights")] = Path(
        "weights/rack_pose.onnx"
    ),
    imgsz: Annotated[int, typer.Option(help="export size for a .pt")] = 640,
    threads: Annotated[int, typer.Option(help="ONNX Runtime threads")] = 2,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
    track: Annotated[
        bool, typer.Option("--track", help="frames as sequences, through track-and-crop")
    ] = False,
) -> None:
    """AP50, AP50-95, AR, keypoint pixel error, parameters, size and latency of a model."""
    if not weights.is_file():
        fail(f"{weights}: no such weights file (train one with vibrack train, or give --weights)")
    with user_errors("the detector needs its extra: pip install -e '.[detect]'"):
        from vibrack.detect.evaluate import evaluate_detector as run_eval

        scores = run_eval(data, weights, imgsz, threads, quiet=as_json, track=track)
    if as_json:
        typer.echo(json.dumps(scores))
        return
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"{weights} on {data} ({scores['images']} images)")
    for key in ("ap50", "ap50_95", "ar", "kpt_err_px", "params_m", "size_mb", "latency_ms"):
        table.add_column(key, justify="right")
    table.add_row(
        *(
            f"{scores[k]:.3f}"
            for k in ("ap50", "ap50_95", "ar", "kpt_err_px", "params_m", "size_mb", "latency_ms")
        )
    )
    Console().print(table)


@app.command()
def estimate(
    source: Annotated[
        str, typer.Argument(help="video file, image folder, rtsp:// / http:// URL or camera index")
    ],
    weights: Annotated[Path, typer.Option(help="ONNX pose model")] = Path("weights/rack_pose.onnx"),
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
) -> None:
    """Video / images / stream -> per-frame and per-second rack angles (JSON lines)."""
    if method not in ("robust", "paper"):
        fail(f"unknown method {method!r}: choose robust or paper")
    if not weights.is_file():
        fail(f"{weights}: no such model (export one with vibrack export, or give --weights)")
    with user_errors("the detector needs its extra: pip install -e '.[detect]'"):
        from vibrack.estimate import estimate_source

        summary = estimate_source(source, weights, fps, method, out, annotate, track=not no_track)
    typer.echo(
        f"{summary['frames']} frames ({summary['ok']} with an angle, {summary['corrupt']} corrupt skipped, "
        f"{summary['reopened']} reopenings), {summary['seconds']} seconds, {summary['fps']:.1f} frames/s",
        err=True,
    )


@app.command()
def evaluate(
    out: Annotated[Path, typer.Option(help="output folder: report.md, PNG plots, summary.json")],
    scenario: Annotated[
        Path | None, typer.Option(help="scenario YAML (default: the paper's set-up)")
    ] = None,
    seed: Annotated[int, typer.Option(help="seed of the validation runs")] = 2024,
    runs: Annotated[int, typer.Option(help="validation runs (the paper has three)")] = 3,
    seconds: Annotated[float, typer.Option(help="simulated seconds per run")] = 60.0,
    weights: Annotated[
        Path | None, typer.Option(help="ONNX pose model (default weights/rack_pose.onnx)")
    ] = None,
    oracle_keypoints: Annotated[
        bool, typer.Option("--oracle-keypoints", help="the ablation: exact keypoints, no detector")
    ] = False,
) -> None:
    """The paper's Tables 1-2 and Figures 12, 17 on simulated runs, through the full pipeline."""
    weights = weights or Path("weights/rack_pose.onnx")
    if not oracle_keypoints and not weights.is_file():
        fail(
            f"{weights}: no such model (give --weights, or --oracle-keypoints for the geometry alone)"
        )
    with user_errors("evaluation needs the sim and detect extras: pip install -e '.[sim,detect]'"):
        from rich.progress import Progress

        from vibrack.evaluate.report import write_report
        from vibrack.evaluate.run import evaluate_runs
        from vibrack.sim.scenario import load_scenario

        sc = load_scenario(scenario, seed=seed)
        sc = sc.model_copy(update={"frames": int(seconds * sc.fps)})
        kp = None
        if not oracle_keypoints:
            from vibrack.detect.onnx_detector import OnnxRackDetector
            from vibrack.detect.tracker import TrackedRackDetector
            from vibrack.pipeline import detector_keypoints

            kp = detector_keypoints(TrackedRackDetector(OnnxRackDetector(weights)))
        with Progress() as progress:
            task = progress.add_task("evaluating", total=runs * sc.frames)
            result = evaluate_runs(sc, runs, kp, progress=lambda: progress.advance(task))
        title = "vibrack evaluation: " + (
            "exact keypoints (ablation)" if oracle_keypoints else f"detector {weights}"
        )
        summary = write_report(result, runs, out, title)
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
                )
            }
        )
    )
    typer.echo(f"wrote {out}/report.md, errors.png, fps.png, summary.json")


@app.command("bench")
def bench_cmd(
    images: Annotated[
        Path, typer.Option(help="folder of frames (e.g. a simulated data set's images)")
    ],
    weights: Annotated[Path, typer.Option(help="ONNX pose model")] = Path("weights/rack_pose.onnx"),
    pt: Annotated[
        Path | None,
        typer.Option(help="the same model's .pt, to time Ultralytics' predict beside ours"),
    ] = None,
    frames: Annotated[int, typer.Option(help="frames to time")] = 200,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
) -> None:
    """End-to-end frames/s (decode -> detect -> solve) vs Ultralytics' predict; solver cost."""
    if not weights.is_file():
        fail(f"{weights}: no such model")
    with user_errors("the benchmark needs the detect extra: pip install -e '.[detect]'"):
        from vibrack.bench import bench

        try:
            out = bench(images, weights, pt, frames)
        except FileNotFoundError as err:
            fail(str(err))
    if as_json:
        typer.echo(json.dumps(out))
        return
    typer.echo("| pipeline | frames/s |\n|---|---|")
    typer.echo(
        f"| vibrack (decode, track-and-crop ONNX, fused solver, filter) | {out['ours_fps']:.1f} |"
    )
    if "ultralytics_predict_fps" in out:
        typer.echo(
            f"| Ultralytics predict, same weights (decode, detect) | {out['ultralytics_predict_fps']:.1f} |"
        )
    typer.echo(
        f"\nsolver alone: {out['solver_ms']:.2f} ms/frame; model input {out['model_input_px']} px, "
        f"{out['threads']} threads; {out['machine']}"
    )


@app.command()
def demo(
    out: Annotated[Path, typer.Option(help="output folder")] = Path("out/demo"),
    seed: Annotated[int, typer.Option(help="random seed")] = 7,
    frames: Annotated[int, typer.Option(help="frames of the cab sequence (2 fps)")] = 240,
    noise_px: Annotated[float, typer.Option(help="keypoint noise, pixels")] = 2.0,
) -> None:
    """The main job on embedded defaults (see the README for what it does today)."""
    from vibrack.demo import run_demo

    run_demo(out, seed=seed, n_frames=frames, noise_px=noise_px)


vehicles_app = typer.Typer(help="Vehicle tokens for the monitoring server.", no_args_is_help=True)
app.add_typer(vehicles_app, name="vehicles")

DB_OPTION = typer.Option(
    help="SQLAlchemy URL of the server's store (default: SQLite file vibrack.db)"
)


@vehicles_app.command("add")
def vehicles_add(
    name: Annotated[str, typer.Argument(help="vehicle name (letters, digits, _ . -)")],
    db: Annotated[str, DB_OPTION] = "sqlite:///vibrack.db",
) -> None:
    """Register a vehicle and print its token once (only a hash is stored)."""
    import re

    if not re.fullmatch(r"[A-Za-z0-9_.\-]{1,64}", name):
        fail(f"{name!r}: a vehicle name is 1-64 letters, digits, '_', '.' or '-'")
    with user_errors("the server needs its extra: pip install -e '.[server]'"):
        from sqlalchemy.exc import IntegrityError

        from vibrack.server.store import Store

        try:
            token = Store(db).add_vehicle(name)
        except IntegrityError:
            fail(f"vehicle {name!r} exists already: choose another name")
    typer.echo(token)


@vehicles_app.command("revoke")
def vehicles_revoke(
    name: Annotated[str, typer.Argument(help="vehicle name")],
    db: Annotated[str, DB_OPTION] = "sqlite:///vibrack.db",
) -> None:
    """Revoke a vehicle's token: its messages are refused (401) from now on."""
    with user_errors("the server needs its extra: pip install -e '.[server]'"):
        from vibrack.server.store import Store

        if not Store(db).revoke(name):
            fail(f"no vehicle {name!r}")
    typer.echo(f"revoked {name}")


@app.command()
def serve(
    db: Annotated[str, DB_OPTION] = "sqlite:///vibrack.db",
    host: Annotated[str, typer.Option(help="address to listen on")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="port")] = 8000,
    mqtt: Annotated[
        str | None, typer.Option(help="broker HOST:PORT to ingest from (e.g. 127.0.0.1:1883)")
    ] = None,
    mqtt_group: Annotated[
        str | None, typer.Option(help="shared-subscription group, for several ingest workers")
    ] = None,
) -> None:
    """The monitoring server: HTTP ingest + API (and MQTT ingest with --mqtt)."""
    with user_errors("the server needs its extra: pip install -e '.[server]'"):
        import uvicorn

        from vibrack.server.app import create_app
        from vibrack.server.store import Store

        broker = None
        if mqtt:
            h, _, p = mqtt.rpartition(":")
            if not h or not p.isdigit():
                fail(f"--mqtt {mqtt!r}: give HOST:PORT")
            broker = (h, int(p))
        uvicorn.run(
            create_app(Store(db), broker, mqtt_group), host=host, port=port, log_level="info"
        )


@app.command()
def terminal(
    machine: Annotated[
        str, typer.Option(help="this machine's name (as registered with vibrack vehicles add)")
    ],
    token: Annotated[str, typer.Option(help="the machine's token", envvar="VIBRACK_TOKEN")],
    block: Annotated[str, typer.Option(help="the pour block being worked")],
    server: Annotated[
        str | None, typer.Option(help="HTTP server URL, e.g. http://127.0.0.1:8000")
    ] = None,
    mqtt: Annotated[
        str | None, typer.Option(help="MQTT broker HOST:PORT (preferred over --server)")
    ] = None,
    weights: Annotated[Path | None, typer.Option(help="ONNX pose model for the camera")] = None,
    oracle: Annotated[
        bool, typer.Option("--oracle", help="simulator only: exact keypoints instead of a model")
    ] = False,
    seconds: Annotated[float, typer.Option(help="simulated seconds to run")] = 120.0,
    seed: Annotated[int, typer.Option(help="simulator seed")] = 0,
    outbox: Annotated[Path, typer.Option(help="the durable outbox file")] = Path("outbox.db"),
) -> None:
    """The vehicle terminal on a simulated machine: camera + sensors -> insertions -> server."""
    if (server is None) == (mqtt is None):
        fail("give one transport: --mqtt HOST:PORT or --server URL")
    if not oracle and (weights is None or not weights.is_file()):
        fail("give --weights MODEL.onnx for the camera (or --oracle on the simulator)")
    with user_errors(
        "the terminal needs the sim, detect and server extras: pip install -e '.[test]'"
    ):
        import time

        from vibrack.pipeline import AnglePipeline, detector_keypoints, oracle_keypoints
        from vibrack.sim.scenario import Scenario
        from vibrack.sources import SimulatorSource
        from vibrack.terminal.outbox import Outbox
        from vibrack.terminal.rods import MachineGeometry
        from vibrack.terminal.run import TerminalConfig, TerminalLoop

        sc = Scenario(seed=seed, frames=int(seconds * 2.0))
        if oracle:
            keypoints = oracle_keypoints
        else:
            from vibrack.detect.onnx_detector import OnnxRackDetector
            from vibrack.detect.tracker import TrackedRackDetector

            keypoints = detector_keypoints(TrackedRackDetector(OnnxRackDetector(weights)))
        box = Outbox(outbox, machine)
        if mqtt:
            from vibrack.terminal.transport import MqttSender

            h, _, p = mqtt.rpartition(":")
            sender = MqttSender(box, token, h, int(p))
            sender.start()
        else:
            from vibrack.terminal.transport import HttpSender

            sender = HttpSender(box, token, server)
        loop = TerminalLoop(
            TerminalConfig(machine, block, MachineGeometry(), sc.block.layer_m + 0.05),
            AnglePipeline(keypoints, sequence=machine),
            box,
        )
        last_flush = 0.0
        for frame in SimulatorSource(sc):
            loop.step(frame, frame.meta["sim"].sensors)
            if frame.t_s - last_flush >= 1.0:
                sender.flush()
                last_flush = frame.t_s
        deadline = time.time() + 10
        while box.counts()["pending"] and time.time() < deadline:
            sender.flush()
            time.sleep(0.2)
        if mqtt:
            sender.stop()
    c = box.counts()
    typer.echo(
        f"{machine}: {loop.stats['insertions']} insertions, {loop.stats['telemetry']} telemetry; "
        f"{c['acked']} acknowledged, {c['pending']} still in the outbox ({outbox})"
    )


blocks_app = typer.Typer(help="Pour blocks on the monitoring server.", no_args_is_help=True)
app.add_typer(blocks_app, name="blocks")


@blocks_app.command("add")
def blocks_add(
    block_id: Annotated[str, typer.Argument(help="block id, e.g. B7-L12")],
    outline: Annotated[str, typer.Option(help="corners in plan metres: 'x,y;x,y;x,y;...'")],
    name: Annotated[str, typer.Option(help="a readable name")] = "",
    layer: Annotated[int, typer.Option(help="layer number")] = 1,
    cell_m: Annotated[float, typer.Option(help="coverage raster cell, metres")] = 0.05,
    origin: Annotated[
        str | None, typer.Option(help="WGS-84 'lon,lat' of plan (0, 0), for GeoJSON")
    ] = None,
    db: Annotated[str, DB_OPTION] = "sqlite:///vibrack.db",
) -> None:
    """Add a pour block (its outline in the site's plan grid)."""
    try:
        corners = [tuple(float(v) for v in p.split(",")) for p in outline.split(";") if p.strip()]
        if len(corners) < 3 or any(len(c) != 2 for c in corners):
            raise ValueError
        lonlat = tuple(float(v) for v in origin.split(",")) if origin else None
        if lonlat is not None and len(lonlat) != 2:
            raise ValueError
    except ValueError:
        fail("--outline needs at least 3 'x,y' corners separated by ';' (and --origin 'lon,lat')")
    with user_errors("the server needs its extra: pip install -e '.[server]'"):
        from vibrack.server.store import Store

        Store(db).add_block(
            block_id, name or block_id, corners, layer=layer, cell_m=cell_m, origin_lonlat=lonlat
        )
    typer.echo(f"added block {block_id} ({len(corners)} corners)")


@app.command()
def version() -> None:
    """Print the version."""
    typer.echo(__version__)


def main() -> None:
    app()


if __name__ == "__main__":
    main()
