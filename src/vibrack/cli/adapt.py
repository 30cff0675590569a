"""Command of site adaptation: adapt (labelled frames of a site's camera -> a detector)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from vibrack.cli.core import DEFAULT_LOOKS, LOOKS_HELP, app, fail, looks_path, shipped, user_errors


@app.command()
def adapt(
    out: Annotated[
        Path, typer.Option(help="run folder: models/, MODEL_CARD.md, adapt.json (to resume)")
    ],
    coco: Annotated[
        Path | None,
        typer.Option(help="COCO keypoints file of the site's frames (CVAT, Label Studio)"),
    ] = None,
    images: Annotated[Path | None, typer.Option(help="folder of the images it names")] = None,
    video: Annotated[
        Path | None,
        typer.Option(
            help="instead of labels: a video (or image folder) of the site's camera, "
            "pseudo-labelled where the solver is sure"
        ),
    ] = None,
    sim: Annotated[
        Path | None,
        typer.Option(help="a vibrack simulate folder whose frames are mixed into training"),
    ] = None,
    sim_per_site: Annotated[
        float, typer.Option(help="simulated training frames per site training frame")
    ] = 1.0,
    epochs: Annotated[int, typer.Option(help="pose model epochs")] = 30,
    refiner_epochs: Annotated[int, typer.Option(help="epochs of each patch stage")] = 4,
    imgsz: Annotated[int, typer.Option(help="training crop side, pixels")] = 320,
    export_imgsz: Annotated[int, typer.Option(help="run-time model input, pixels")] = 256,
    batch: Annotated[int, typer.Option(help="pose model batch size")] = 16,
    val_fraction: Annotated[
        float, typer.Option(help="share of the site's frames held out for the figures")
    ] = 0.2,
    seed: Annotated[int, typer.Option(help="random seed")] = 0,
    base_pose: Annotated[Path, typer.Option(help="the pose model to start from (.pt)")] = Path(
        "weights/rack_pose.pt"
    ),
    looks_detector: Annotated[
        str, typer.Option(help=LOOKS_HELP + "; with --video, beside the base model while labelling")
    ] = DEFAULT_LOOKS,
) -> None:
    """Fine-tune the detector on a site's labelled frames (or its video's pseudo-labels):
    import, train, export, quantize, evaluate, model card, in one resumable run (run it
    again to go on after a stop)."""
    if (coco is None) == (video is None):
        fail("give hand labels (--coco FILE --images DIR) or a video (--video FILE)")
    if coco is not None and not coco.is_file():
        fail(f"{coco}: no such COCO file (export one from CVAT or Label Studio)")
    if coco is not None and (images is None or not images.is_dir()):
        fail(f"{images}: no such image folder (--images: the folder of the images it names)")
    if video is not None and not video.exists():
        fail(f"{video}: no such video or image folder")
    if sim is not None and not (sim / "data.yaml").is_file():
        fail(f"{sim}: not a vibrack simulate folder (no data.yaml)")
    base_pose = shipped(base_pose)
    if not base_pose.is_file():
        fail(f"{base_pose}: no such pose model to start from (--base-pose)")
    looks = looks_path(looks_detector) if video is not None else None
    with user_errors("adapting needs the training extras: pip install torch==2.14.1 -e '.[test]'"):
        from rich.progress import Progress

        from vibrack.detect.adapt import STAGE_FILES, STEPS, AdaptPlan, AdaptRun

        try:
            plan = AdaptPlan(
                coco=None if coco is None else str(coco.resolve()),
                images=None if images is None else str(images.resolve()),
                video=None if video is None else str(video.resolve()),
                sim=None if sim is None else str(sim.resolve()),
                sim_per_site=sim_per_site,
                base_pose=str(base_pose.resolve()),
                base_stages=tuple(str(shipped(Path("weights") / f).resolve()) for f in STAGE_FILES),
                labelling_looks=None if looks is None else str(looks.resolve()),
                epochs=epochs,
                refiner_epochs=refiner_epochs,
                imgsz=imgsz,
                export_imgsz=export_imgsz,
                batch=batch,
                val_fraction=val_fraction,
                seed=seed,
            )
        except ValueError as err:
            fail(str(err))
        run = AdaptRun(plan, out)
        with Progress() as bar:
            task = bar.add_task("adapt", total=len(STEPS))

            def step(k: int, name: str) -> None:
                again = " (done before)" if run.done(name) else ""
                bar.update(task, completed=k, description=f"adapt: {name}{again}")

            state = run.run(step)
            bar.update(task, completed=len(STEPS), description="adapt: done")
    ev = state["done"]["evaluate"]
    for name, s in ev["scores"].items():
        typer.echo(
            f"  {name:14s} AP50 {s['ap50']:.3f}  keypoint error {s['kpt_err_px']:.2f} px "
            f"({s['images']} held-out site frames)"
        )
    typer.echo(
        f"wrote {out}/models/ (default pose model {Path(ev['default_pose']).name}); "
        f"card {state['done']['card']['card']}"
    )
