"""Command of the look benchmark: evaluate-looks."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from vibrack.cli.core import (
    DEFAULT_LOOKS,
    DEFAULT_POSE,
    DEFAULT_REFINER,
    LOOKS_HELP,
    REFINER_HELP,
    app,
    fail,
    looks_path,
    refiner_path,
    shipped,
    user_errors,
)


@app.command("evaluate-looks")
def evaluate_looks_cmd(
    out: Annotated[
        Path, typer.Option(help="output folder: looks.md, looks.json, contact_sheet.png")
    ],
    weights: Annotated[
        Path | None, typer.Option(help=f"ONNX pose model (default {DEFAULT_POSE})")
    ] = None,
    refiner: Annotated[str, typer.Option(help=REFINER_HELP)] = DEFAULT_REFINER,
    looks_detector: Annotated[str, typer.Option(help=LOOKS_HELP)] = DEFAULT_LOOKS,
    conditions: Annotated[
        str, typer.Option(help="comma-separated conditions, or 'all' (vibrack.evaluate.looks)")
    ] = "all",
    split: Annotated[
        str, typer.Option(help="'test' (report) or 'val' (make choices on these, never on test)")
    ] = "test",
    frames: Annotated[int, typer.Option(help="frames per run of each condition")] = 60,
    runs: Annotated[int, typer.Option(help="runs (episodes) per condition")] = 1,
    first_episode: Annotated[
        int,
        typer.Option(help="each condition's first episode (fresh ones: past those used so far)"),
    ] = 0,
) -> None:
    """The look benchmark: AP, keypoint px and end-to-end angle errors per picture condition."""
    weights = shipped(weights or Path(DEFAULT_POSE))
    if not weights.is_file():
        fail(f"{weights}: no such model (give --weights)")
    with user_errors(
        "the look benchmark needs the sim and detect extras: pip install -e '.[sim,detect]'"
    ):
        import cv2
        from rich.progress import Progress

        from vibrack.evaluate.looks import (
            CONDITIONS,
            condition_scenario,
            evaluate_looks,
            table_markdown,
            write_results,
        )
        from vibrack.pipeline.detector_choice import site_keypoints
        from vibrack.viz.draw import contact_sheet

        names = (
            list(CONDITIONS)
            if conditions.strip() == "all"
            else [c.strip() for c in conditions.split(",")]
        )
        unknown = [n for n in names if n not in CONDITIONS]
        if unknown:
            fail(f"--conditions {','.join(unknown)}: unknown; choose from {', '.join(CONDITIONS)}")
        if split not in ("test", "val"):
            fail(f"--split {split}: give 'test' or 'val'")
        if first_episode < 0:
            fail(f"--first-episode {first_episode}: give 0 or more")
        kp = site_keypoints(weights, refiner_path(refiner), looks_path(looks_detector))
        examples = {}

        def keep(name, frame):
            examples[name] = frame.image.copy()

        with Progress() as progress:
            total = runs * sum(condition_scenario(n, split, frames).frames for n in names)
            task = progress.add_task("conditions", total=total)
            rows = evaluate_looks(kp, names, split, frames, runs,
                                  progress=lambda: progress.advance(task), on_example=keep,
                                  first_episode=first_episode)  # fmt: skip
        meta = {
            "weights": str(weights),
            "refiner": refiner,
            "looks_detector": looks_detector,
            "split": split,
            "frames": frames,
            "runs": runs,
            "first_episode": first_episode,
        }
        write_results(rows, out, meta)
        if examples:
            sheet = contact_sheet(list(examples.values()), 5, captions=list(examples))
            cv2.imwrite(str(out / "contact_sheet.png"), sheet)
    typer.echo(table_markdown(rows))
    typer.echo(
        json.dumps(
            {"wrote": [str(out / n) for n in ("looks.md", "looks.json", "contact_sheet.png")]}
        )
    )
