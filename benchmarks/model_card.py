"""Write weights/MODEL_CARD.md from measurements (so every number in it has a command).

    python benchmarks/model_card.py --pt runs/pose/train/weights/best.pt --imgsz 256 \
        --refiner weights/rack_refine.onnx --refiner-report weights/rack_refine.json \
        --fine-refiner weights/rack_refine_fine.onnx \
        --fine-refiner-report weights/rack_refine_fine.json \
        --heldout data/sim_val --train-data data/sim_train --out weights

Copies the pose checkpoint to weights/rack_pose.pt (its training arguments and per-epoch
results travel inside it), exports it to ONNX at ``--imgsz`` (weights/rack_pose.onnx),
evaluates it on the held-out simulated set whole-frame and track-and-crop, each without
the keypoint refiner, with its coarse stage, and with both stages (the default), and
writes the card.  ``--refiner-report`` / ``--fine-refiner-report`` are the reports
``vibrack train-refiner`` writes beside its models (``rack_refine.json``,
``rack_refine_fine.json``).
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import yaml

from vibrack.detect.evaluate import evaluate_detector
from vibrack.detect.onnx_export import to_onnx


def checkpoint_facts(pt: Path) -> tuple[dict, dict]:
    """(train_args, last row of train_results) stored in an Ultralytics checkpoint."""
    import torch

    from vibrack.detect.register import offline_ultralytics, register

    offline_ultralytics()
    register()
    ck = torch.load(str(pt), map_location="cpu", weights_only=False)
    res = ck.get("train_results") or {}
    return ck["train_args"], {k: (v[-1] if isinstance(v, list) else v) for k, v in res.items()}


def scenario_of(root: Path) -> dict:
    path = root / "scenario.yaml"
    return yaml.safe_load(path.read_text()) if path.exists() else {}


def training_row(command: str, facts: dict) -> str:
    """The card's row of one refiner stage from its ``train-refiner`` report (a report
    without ``patch_fraction`` is a coarse stage's, from before stages had one)."""
    patch = facts.get("patch_fraction", 0.32)
    return (
        f"`{command}`: {facts['epochs']} epochs x {facts['train_samples_per_epoch']} patches "
        f"of {patch:g} x the box side, {facts['hours']:.2f} h on the CPU; its own val split: "
        f"{facts['val_err_px_start']:.1f} px -> {facts['val_err_px']:.2f} px in one pass"
    )


def visibility_row(command: str, facts: dict) -> str:
    """The card's row of the visibility stage from its ``train-refiner`` report; it moves
    no point, so the keypoint metrics below are the same with it."""
    return (
        f"`{command}`: {facts['epochs']} epochs x {facts['train_samples_per_epoch']} patches "
        f"of {facts['patch_fraction']:g} x the box side, {facts['hours']:.2f} h on the CPU; "
        f"its own val split at p = 0.5: {100 * facts['val_visible_called_visible']:.1f} % of "
        f"{facts['val_visible_points']} visible points called visible, "
        f"{100 * facts['val_occluded_called_occluded']:.1f} % of "
        f"{facts['val_occluded_points']} occluded ones called occluded (it moves no point: "
        "the keypoint errors below are the same with it)"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pt", type=Path, required=True, help="the pose model's best.pt")
    ap.add_argument(
        "--imgsz", type=int, default=None, help="ONNX input size (default: training size)"
    )
    ap.add_argument("--refiner", type=Path, required=True, help="the keypoint refiner ONNX")
    ap.add_argument(
        "--refiner-report",
        type=Path,
        required=True,
        help="the report train-refiner wrote beside the model",
    )
    ap.add_argument(
        "--refiner-command",
        default="vibrack train-refiner --data TRAIN --epochs 24 --samples-per-point 4 --seed 0",
    )
    ap.add_argument("--fine-refiner", type=Path, required=True, help="the fine stage's ONNX")
    ap.add_argument(
        "--fine-refiner-report",
        type=Path,
        required=True,
        help="the report train-refiner --stage fine wrote beside it",
    )
    ap.add_argument(
        "--fine-refiner-command",
        default="vibrack train-refiner --data TRAIN --stage fine --epochs 24 --samples-per-point 4 --seed 0",
    )
    ap.add_argument(
        "--visibility", type=Path, default=None, help="the visibility stage's ONNX (optional)"
    )
    ap.add_argument(
        "--visibility-report",
        type=Path,
        default=None,
        help="the report train-refiner --stage visibility wrote beside it",
    )
    ap.add_argument(
        "--visibility-command",
        default="vibrack train-refiner --data TRAIN --stage visibility --epochs 12 --samples-per-point 2 --seed 0",
    )
    ap.add_argument(
        "--heldout",
        type=Path,
        nargs="+",
        required=True,
        help="held-out sets (seeds training never saw)",
    )
    ap.add_argument(
        "--train-data", type=Path, required=True, help="the training data set (its scenario)"
    )
    ap.add_argument("--out", type=Path, default=Path("weights"))
    ap.add_argument("--status", default="work in progress: below the issue's targets")
    ap.add_argument(
        "--start", default="from YAML (no pretrained weights)", help="where the run started"
    )
    a = ap.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    args, last = checkpoint_facts(a.pt)
    imgsz = a.imgsz or int(args["imgsz"])
    pt = a.out / "rack_pose.pt"
    if a.pt.resolve() != pt.resolve():
        shutil.copyfile(a.pt, pt)
    onnx = to_onnx(pt, imgsz)
    refiner = a.out / "rack_refine.onnx"
    if a.refiner.resolve() != refiner.resolve():
        shutil.copyfile(a.refiner, refiner)
    fine = a.out / "rack_refine_fine.onnx"
    if a.fine_refiner.resolve() != fine.resolve():
        shutil.copyfile(a.fine_refiner, fine)
    vis_row, vis_file, vis_made = "", "", ""
    if a.visibility is not None:
        if a.visibility_report is None:
            ap.error("--visibility needs --visibility-report (the report beside the model)")
        vis = a.out / "rack_visibility.onnx"
        if a.visibility.resolve() != vis.resolve():
            shutil.copyfile(a.visibility, vis)
        vis_row = (
            "\n| visibility stage | "
            + visibility_row(
                a.visibility_command, json.loads(a.visibility_report.read_text().strip())
            )
            + " |"
        )
        vis_file = f", `rack_visibility.onnx` ({vis.stat().st_size / 1e6:.1f} MB)"
        vis_made = (
            f" --visibility {a.visibility} --visibility-report {a.visibility_report}"
            f' --visibility-command "{a.visibility_command}"'
        )
    ref_facts = json.loads(a.refiner_report.read_text().strip().splitlines()[-1])
    fine_facts = json.loads(a.fine_refiner_report.read_text().strip().splitlines()[-1])
    settings = {"no": None, "coarse": refiner, "coarse + fine": (refiner, fine)}
    rows = {}
    for held in a.heldout:
        for track in (False, True):
            for name, ref in settings.items():
                rows[(held, track, name)] = evaluate_detector(
                    held, onnx, quiet=True, track=track, refiner=ref
                )
    full = rows[(a.heldout[0], False, "no")]
    train_scn = scenario_of(a.train_data)
    held_desc = "; ".join(
        f"seed {scenario_of(h).get('seed')} ({rows[(h, False, 'no')]['images']} frames)"
        for h in a.heldout
    )
    hours = float(last.get("time", float("nan"))) / 3600
    scale = Path(args["model"]).stem[6]
    table = "\n".join(
        f"| {scenario_of(h).get('seed')} | {'track and crop' if t else 'whole frame'} | "
        f"{r} | {s['ap50']:.3f} | {s['ap50_95']:.3f} | {s['ar']:.3f} | "
        f"{s['kpt_err_px']:.2f} | {s['latency_ms']:.1f} |"
        for (h, t, r), s in rows.items()
    )
    stages = "coarse + fine" + (" + visibility" if vis_file else "")
    card = f"""# Model card: rack_pose (LSKA-YOLOv8{scale}-Pose, 10 rack keypoints) + rack_refine ({stages})

Status: **{a.status}**.

| | |
|---|---|
| architecture | `{Path(args["model"]).name}` (vibrack/detect/models), {full["params_m"]:.2f} M parameters; refiner: two stages of a 5-layer CNN on 64-px patches (`detect/refine.py`, `refine_train.py`) |
| files | `rack_pose.pt` (Ultralytics, for fine-tuning), `rack_pose.onnx` ({full["size_mb"]:.1f} MB, input {full["imgsz"]} px), `rack_refine.onnx` ({refiner.stat().st_size / 1e6:.1f} MB), `rack_refine_fine.onnx` ({fine.stat().st_size / 1e6:.1f} MB){vis_file} |
| training data | `vibrack simulate` seed {train_scn.get("seed")}, {train_scn.get("sequences")} sequences x {train_scn.get("frames")} frames, then `datasets/crops.py` (crops around the rack + 30 % whole frames, {args["imgsz"]} px) |
| pose training | {a.start}, {last.get("epoch")} epochs, batch {args["batch"]}, seed {args["seed"]}, {args["device"]}, {hours:.2f} h; flips left-right with flip_idx; trained at {args["imgsz"]} px, exported at {imgsz} px |
| refiner training, coarse | {training_row(a.refiner_command, ref_facts)} |
| refiner training, fine | {training_row(a.fine_refiner_command, fine_facts)} |{vis_row}
| held-out sets | `vibrack simulate` {held_desc}: 640 x 640, camera jitter and light never seen in training |

## Metrics on the held-out sets (`vibrack evaluate-detector --data HELDOUT [--track] [--refiner none | weights/rack_refine.onnx] --json`)

| held-out seed | mode | refiner | AP50 | AP50-95 | AR | keypoint error px (visible) | latency ms (ONNX Runtime, {full["threads"]} threads) |
|---|---|---|---|---|---|---|---|
{table}

OKS with `vibrack.rack.KPT_OKS_SIGMAS`; the keypoint error is over visible (v = 2) points of
racks matched at OKS >= 0.5. Targets (issue "The keypoint detector"): AP50 >= 0.95 and <= 2 px.

Made by `python benchmarks/model_card.py --pt {a.pt} --imgsz {imgsz} --refiner {a.refiner} --refiner-report {a.refiner_report} --fine-refiner {a.fine_refiner} --fine-refiner-report {a.fine_refiner_report} --refiner-command "{a.refiner_command}" --fine-refiner-command "{a.fine_refiner_command}"{vis_made} --heldout {" ".join(str(h) for h in a.heldout)} --train-data {a.train_data} --status "{a.status}" --start "{a.start}"`.
"""
    (a.out / "MODEL_CARD.md").write_text(card)
    print(card)


if __name__ == "__main__":
    from results import recorded

    with recorded("model_card"):
        main()
