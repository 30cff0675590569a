"""Command of the simulator: simulate."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from vibrack.cli.core import app, user_errors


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

        summary = run_simulation(sc, out, video=video)
    if sheet:
        import cv2

        from vibrack.viz.draw import dataset_contact_sheet

        cv2.imwrite(str(Path(out) / "contact_sheet.png"), dataset_contact_sheet(out))
    typer.echo(
        f"wrote {summary['frames']} frames ({summary['train']} train, {summary['val']} val, "
        f"{summary['racks']} labelled racks) to {out} at {summary['fps']:.1f} frames/s"
    )
