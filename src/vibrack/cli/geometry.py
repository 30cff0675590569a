"""Commands of the geometry: angle, calibrate, calibrate-camera."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer

from vibrack.cli.core import (
    CAMERA_HELP,
    SOLVER_HELP,
    app,
    camera_option,
    fail,
    read_lines,
    solver_option,
)


@app.command()
def angle(
    file: Annotated[Path, typer.Argument(help="keypoints file (JSON Lines), or - for stdin")],
    method: Annotated[str, typer.Option(help="robust (default) or paper")] = "robust",
    rack_dims: Annotated[
        tuple[float, float, float] | None,
        typer.Option("--rack-dims", help="rack cuboid L W H in metres (default 1.6 0.6 0.35)"),
    ] = None,
    calibration: Annotated[Path | None, typer.Option(help=CAMERA_HELP)] = None,
    solver_config: Annotated[Path | None, typer.Option(help=SOLVER_HELP)] = None,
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
        for n, line in enumerate(read_lines(file), start=1):
            try:
                if not line.strip():
                    raise InputFormatError("invalid_input", "empty line")
                yield parse_keypoints_line(line)
            except InputFormatError as err:
                err.args = (f"line {n}: {err}",)
                yield err

    out = sys.stdout
    lens = camera_option(calibration)
    config = solver_option(solver_config)
    for result in estimate_angles(
        observations(), method=method, dims=dims, calibration=lens, config=config
    ):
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


@app.command("calibrate-camera")
def calibrate_camera(
    images: Annotated[Path, typer.Argument(help="folder of board photos from the camera")],
    out: Annotated[Path, typer.Option(help="camera YAML to write")] = Path("camera.yaml"),
    board: Annotated[str, typer.Option(help="inner corners per row x per column")] = "9x6",
    square_mm: Annotated[float, typer.Option(help="side of one square, millimetres")] = 25.0,
    fisheye: Annotated[
        bool, typer.Option(help="fit OpenCV's fisheye lens model (lenses wider than ~100 deg)")
    ] = False,
    charuco: Annotated[
        bool,
        typer.Option(help="a ChArUco board (markers in the white squares): partial views count"),
    ] = False,
    marker_mm: Annotated[
        float | None, typer.Option(help="ChArUco: side of one marker, millimetres")
    ] = None,
    aruco_dict: Annotated[
        str, typer.Option(help="ChArUco: the markers' OpenCV dictionary")
    ] = "DICT_5X5_100",
) -> None:
    """Board photos (chessboard or ChArUco) -> the camera's K and lens (OpenCV), for
    --calibration elsewhere."""
    from vibrack.errors import VibrackError
    from vibrack.geometry.chessboard import CharucoBoard, calibrate_from_folder

    try:
        cols, rows = (int(v) for v in board.lower().split("x"))
    except ValueError:
        fail(f"--board {board!r}: give inner corners as COLSxROWS, e.g. 9x6")
    if charuco and marker_mm is None:
        fail("--charuco needs --marker-mm: the side of one marker as printed")
    markers = CharucoBoard(marker_mm / 1000.0, aruco_dict) if charuco else None
    try:
        cal, used, skipped = calibrate_from_folder(
            images, (cols, rows), square_mm / 1000.0, fisheye, markers
        )
    except VibrackError as err:
        fail(str(err))
    cal.to_yaml(out)
    for name, why in skipped:
        typer.echo(f"skipped {name}: {why}", err=True)
    typer.echo(
        json.dumps(
            {
                "out": str(out),
                "images_used": used,
                "skipped": len(skipped),
                "rms_px": round(cal.rms_px, 3),
                "focal_px": round(float(cal.K[0, 0]), 2),
                "lens_model": cal.lens.model,
                "distortion": [round(v, 5) for v in cal.lens.coefficients.tolist()],
            }
        )  # fmt: skip
    )
