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
    look: Annotated[
        str | None,
        typer.Option(
            help="'randomised' (paints, light, weather, lenses, camera effects; the default "
            "unless the scenario sets a look) or 'plain' (orange racks, one sun, a pinhole)"
        ),
    ] = None,
    photos: Annotated[
        Path | None,
        typer.Option(help="folder of real photographs for backgrounds (e.g. York Urban's images)"),
    ] = None,
) -> None:
    """Simulate the machine at a pour block: a labelled data set with exact ground truth."""
    from vibrack.sim.scenario import load_scenario

    with user_errors("the simulator needs MuJoCo: pip install -e '.[sim]'"):
        if look is None and not _sets_look(scenario):
            look = "randomised"
        sc = load_scenario(
            scenario, look, photos, frames=frames, sequences=sequences, fps=fps, seed=seed
        )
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


def _sets_look(scenario: Path | None) -> bool:
    """Whether a scenario file chooses its own look (then --look only overrides it)."""
    import yaml

    if scenario is None:
        return False
    try:
        data = yaml.safe_load(Path(scenario).read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError):
        return False  # load_scenario reports it
    return isinstance(data, dict) and "look" in data
