"""The Typer app and the user-error helpers every command uses.

A user's mistake (a missing file, a bad option) prints one line starting with
``error:`` and exits with status 2; a bad record inside a batch file becomes a failed
result line and the batch goes on.
"""

from __future__ import annotations

import sys
from contextlib import contextmanager
from pathlib import Path

import typer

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


#: help of every command's --camera option
CAMERA_HELP = "camera YAML (vibrack calibrate-camera): its lens is undone before the geometry"


def camera_option(path: Path | None):
    """The --calibration option as a ``CameraCalibration`` (None when not given); a file that
    cannot be used is a one-line error."""
    if path is None:
        return None
    from vibrack.calibration import CameraCalibration
    from vibrack.errors import VibrackError

    try:
        return CameraCalibration.from_yaml(path)
    except VibrackError as err:
        fail(str(err))


#: help of every command's --solver-config option
SOLVER_HELP = "YAML of the sequence estimator's settings (SolverConfig fields, docs/geometry.md)"


def solver_option(path: Path | None):
    """The --solver-config option as a ``SolverConfig`` (the defaults when not given); a
    file that cannot be used is a one-line error."""
    from vibrack.geometry.solver_config import DEFAULT_SOLVER_CONFIG, load_solver_config

    if path is None:
        return DEFAULT_SOLVER_CONFIG
    try:
        return load_solver_config(path)
    except ValueError as err:
        fail(str(err))


def placement_option(left_of_arm_m: float | None, tolerance_m: float | None = None):
    """The --camera-left-of-arm-m option as a ``CameraPlacement`` (None when not given);
    a value that is not metres is a one-line error."""
    from vibrack.camera import PLACEMENT_TOLERANCE_M, CameraPlacement

    if left_of_arm_m is None:
        return None
    try:
        tol = PLACEMENT_TOLERANCE_M if tolerance_m is None else tolerance_m
        return CameraPlacement(left_of_arm_m, tol)
    except ValueError as err:
        fail(f"--camera-left-of-arm-m / --placement-tolerance-m: {err}")


#: every command's default pose model, as ``vibrack.detect.runtime.DEFAULT_WEIGHTS`` (the
#: float model it was made from, weights/rack_pose.onnx, is one --weights away:
#: docs/detector.md)
DEFAULT_POSE = "weights/rack_pose_int8.onnx"

#: help of every command's --refiner option
REFINER_HELP = (
    "keypoint refiner ONNX stages run in order, comma-separated (coarse,fine,visibility), "
    "or none to run the pose model alone"
)
DEFAULT_REFINER = (
    "weights/rack_refine.onnx,weights/rack_refine_fine.onnx,weights/rack_visibility.onnx"
)


#: every command's all-looks detector, run beside the pose model and chosen per camera
#: where its keypoints fit the rack better (``vibrack.pipeline.detector_choice``)
DEFAULT_LOOKS = "weights/looks"
#: help of every command's --looks-detector option
LOOKS_HELP = (
    "a second detector's folder (weights/looks/README.md), chosen per camera where its "
    "keypoints fit one rigid rack better (IR, other paints, haze), or none for one detector"
)


#: the folder the shipped ``weights/`` sit in (the checkout an editable install runs from)
SHIPPED_ROOT = Path(__file__).resolve().parents[3]


def shipped(path: Path) -> Path:
    """``path`` itself where it exists; a relative path that does not exist here but
    names a shipped file or folder (``weights/rack_pose_int8.onnx``, ``weights/looks``)
    is that one, so the defaults work from any working directory, not only the
    checkout's."""
    path = Path(path)
    if path.exists() or path.is_absolute():
        return path
    candidate = SHIPPED_ROOT / path
    return candidate if candidate.exists() else path


def refiner_path(value: str) -> tuple[Path, ...] | None:
    """The --refiner option: stage files, comma-separated, or None for ``none``; a
    missing file is an error."""
    if value.strip().lower() == "none":
        return None
    paths = tuple(shipped(Path(p.strip())) for p in value.split(",") if p.strip())
    if not paths:
        fail("--refiner: give refiner ONNX files, comma-separated, or none")
    for path in paths:
        if not path.is_file():
            fail(
                f"{path}: no such refiner model "
                "(train one with vibrack train-refiner, or --refiner none)"
            )
    return paths


def looks_path(value: str) -> Path | None:
    """The --looks-detector option: the all-looks detector's folder, or None for
    ``none``; a folder that is not there is an error."""
    if value.strip().lower() == "none":
        return None
    path = shipped(Path(value.strip()))
    if not path.is_dir():
        fail(f"--looks-detector {value}: no such folder (give weights/looks, or none)")
    return path


def read_lines(path: Path):
    if str(path) == "-":
        yield from sys.stdin
        return
    if not path.is_file():
        fail(f"{path}: no such file (give a keypoints .jsonl file, or - for standard input)")
    with path.open(encoding="utf-8", errors="replace") as fh:
        yield from fh


def main() -> None:
    app()


if __name__ == "__main__":
    main()
